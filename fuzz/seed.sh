#!/usr/bin/env bash
# Seed the fuzz corpora from the seeds kept in fuzz/seeds/ (configurations with every
# measurement, a real checkpoint raw and as its payload, and a resume input: the
# payload, thermo.csv and trajectory of a real run, each behind its u32 length), and
# from every example and fixture configuration. `fuzz/seed.sh --renew` remakes the
# checkpoint seeds from a fresh run first.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p fuzz/corpus/config fuzz/corpus/checkpoint
cp examples/*.toml crates/fpmd-io/tests/fixtures/good/*.toml crates/fpmd-io/tests/fixtures/bad/*.toml fuzz/seeds/config/* fuzz/corpus/config/
if [ "${1:-}" != "--renew" ]; then
  cp fuzz/seeds/checkpoint/* fuzz/corpus/checkpoint/
  exit 0
fi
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
trajectory_every = 5
TOML
target/release/fpmd run "$dir/c.toml" --output "$dir/out"
mkdir -p fuzz/seeds/checkpoint
cp "$dir/out/checkpoint" fuzz/seeds/checkpoint/sealed
tail -c +29 "$dir/out/checkpoint" > fuzz/seeds/checkpoint/payload
python3 - "$dir/out" fuzz/seeds/checkpoint/resume <<'PY'
import struct, sys
out, dest = sys.argv[1], sys.argv[2]
payload = open(f"{out}/checkpoint", "rb").read()[28:]
thermo = open(f"{out}/thermo.csv", "rb").read()
traj = open(f"{out}/trajectory.xyz", "rb").read()
with open(dest, "wb") as f:
    f.write(struct.pack("<I", len(payload)) + payload + struct.pack("<I", len(thermo)) + thermo + traj)
PY
rm -rf "$dir"
cp fuzz/seeds/checkpoint/* fuzz/corpus/checkpoint/
