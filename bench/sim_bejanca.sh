#!/usr/bin/env bash
# Wall time and peak memory of `strata simulate --scenario bejanca` (target: < 30 s).
#   bench/sim_bejanca.sh [BUILD_DIR] [RUNS]
set -euo pipefail
build=${1:-build/release}
runs=${2:-3}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
for i in $(seq "$runs"); do
  /usr/bin/time -f "%e s wall, %U s user, %M kB peak RSS" -o "$dir/time" \
    "$build/apps/strata" simulate --scenario bejanca --out "$dir/out" >/dev/null
  echo "run $i: $(cat "$dir/time")"
done
du -sh "$dir/out/survey.slog" "$dir/out/truth"
