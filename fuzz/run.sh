#!/usr/bin/env bash
# Run both fuzz targets for SECONDS each (default 300) from the seeded corpora, and
# print each run's last status line (inputs executed, coverage) and any crash found.
#   fuzz/run.sh 600
# Needs cargo-fuzz (installed here if missing). RUSTC_BOOTSTRAP=1 lets the stable
# toolchain accept the sanitizer flags that cargo fuzz passes.
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-300}
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz
./seed.sh
status=0
for target in config checkpoint; do
  log=$(mktemp)
  if RUSTC_BOOTSTRAP=1 cargo fuzz run "$target" "corpus/$target" -- \
      -max_total_time="$secs" -rss_limit_mb=4096 >"$log" 2>&1; then
    echo "$target: $(grep -E '^#[0-9]+' "$log" | tail -1)"
  else
    status=1
    echo "$target: FAILED (artifacts in fuzz/artifacts/$target)"
    tail -40 "$log"
  fi
  rm -f "$log"
done
exit $status
