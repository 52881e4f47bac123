#!/usr/bin/env bash
# Seed the fuzz corpora: every example and fixture configuration, and the state of a
# small real checkpoint (its payload, which the checkpoint target seals itself).
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p fuzz/corpus/config fuzz/corpus/checkpoint
cp examples/*.toml crates/fpmd-io/tests/fixtures/good/*.toml crates/fpmd-io/tests/fixtures/bad/*.toml fuzz/corpus/config/
cargo build --release -p fpmd
dir=$(mktemp -d)
cat > "$dir/c.toml" <<'TOML'
version = 1
[system]
dimension = 2
box = [4.0, 4.0]
particles = 12
kT = 1.0
seed = 1
[[types]]
name = "a"
mass = 1.0
inertia = 0.1
[[pairs]]
types = ["a", "a"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
steps = 10
thermo_every = 5
TOML
target/release/fpmd run "$dir/c.toml" --output "$dir/out"
cp "$dir/out/checkpoint" fuzz/corpus/checkpoint/sealed
tail -c +29 "$dir/out/checkpoint" > fuzz/corpus/checkpoint/payload
rm -rf "$dir"
