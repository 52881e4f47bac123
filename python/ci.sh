#!/usr/bin/env bash
# CI of the Python package, from a fresh machine with the Rust toolchain and python3 (>= 3.9):
#
#   1. format and lint checks of the binding crate (skipped where rustfmt/clippy are missing);
#   2. a fresh virtual environment with maturin, numpy, pytest and matplotlib (the
#      examples' plots) from PyPI, and gsd, ase and MDAnalysis for the tests of fpmd's
#      files;
#   3. the abi3 wheel built with maturin and installed into it;
#   4. the `fpmd` command built (cargo build --release -p fpmd) and copied to a private
#      place, for the tests that compare Python runs with command-line runs;
#   5. pytest on python/tests.
#
# Usage: bash python/ci.sh [PYTEST ARGS...]. Exits non-zero if any step fails, and also
# if pytest collects no test (its exit code 5), unless FPMD_ALLOW_NO_TESTS=1.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"
export CARGO_TERM_COLOR=never
python="${PYTHON:-python3}"
venv="$here/target/ci-venv"
start=$SECONDS
phase() { echo "== [$((SECONDS - start)) s] $*"; }

phase "format and lints (python/Cargo.toml)"
if cargo fmt --version >/dev/null 2>&1; then
  cargo fmt --manifest-path "$here/Cargo.toml" -- --check
else
  echo "warning: rustfmt is not installed; skipping the format check"
fi
if cargo clippy --version >/dev/null 2>&1; then
  cargo clippy --manifest-path "$here/Cargo.toml" --release -- -D warnings
else
  echo "warning: clippy is not installed; skipping lints"
fi

phase "virtual environment $venv"
"$python" -m venv --clear "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "maturin>=1.9.4,<2" numpy pytest matplotlib
# The readers of fpmd's files, for tests/test_files.py (about 30 s more; skipped
# with FPMD_SKIP_FILE_TOOLS=1, where those tests skip themselves).
if [ "${FPMD_SKIP_FILE_TOOLS:-0}" != 1 ]; then
  "$venv/bin/python" -m pip install --quiet gsd ase MDAnalysis
fi

phase "build and install the wheel"
rm -rf "$here/target/wheels"
"$venv/bin/maturin" build --release --manifest-path "$here/Cargo.toml" --out "$here/target/wheels" \
  --interpreter "$venv/bin/python"
wheel="$(ls "$here"/target/wheels/fpmd-*.whl)"
case "$wheel" in
  *-abi3-*) echo "wheel: $(basename "$wheel")" ;;
  *) echo "error: $(basename "$wheel") is not an abi3 wheel" >&2; exit 1 ;;
esac
"$venv/bin/python" -m pip install --quiet --force-reinstall --no-deps "$wheel"

phase "the fpmd command"
cargo build --release -p fpmd --manifest-path "$repo/Cargo.toml"
mkdir -p "$here/target/cli"
cp "${CARGO_TARGET_DIR:-$repo/target}/release/fpmd" "$here/target/cli/fpmd.tmp"
mv "$here/target/cli/fpmd.tmp" "$here/target/cli/fpmd"
export FPMD_BIN="$here/target/cli/fpmd"

phase "pytest"
# From the repository root, so that the source folder python/fpmd (without the native
# module) cannot shadow the installed package.
cd "$repo"
set +e
"$venv/bin/python" -c "import fpmd, sys; print('fpmd', fpmd.__version__, 'from', fpmd.__file__, 'on Python', sys.version.split()[0])" &&
  "$venv/bin/pytest" "$here/tests" -q -p no:cacheprovider "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "pytest collected no tests (exit code 5)"
  if [ "${FPMD_ALLOW_NO_TESTS:-0}" = 1 ]; then rc=0; else rc=1; fi
fi
phase "done (exit $rc)"
exit "$rc"
