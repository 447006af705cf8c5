#!/usr/bin/env bash
# Runs every libFuzzer target for SECONDS each (default 30) from its seed corpus.
#   tests/fuzz/run.sh [SECONDS]
# Targets: every fuzz_* of tests/fuzz/CMakeLists.txt (log_reader, request_target,
# subscribe, tile_coords, dem_row), each with its seeds in tests/fuzz/corpus/<name>/.
# Builds the "fuzz" preset (clang-14, only the libraries under test) first.
# New inputs go to a scratch corpus; crashes are written to build/fuzz/artifacts/ and
# make this script fail: add each one to the seed corpus and a regression test.
set -euo pipefail
cd "$(dirname "$0")/../.."
seconds=${1:-30}
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz
mkdir -p build/fuzz/artifacts
status=0
for target in build/fuzz/tests/fuzz/fuzz_*; do
  name=$(basename "$target"); name=${name#fuzz_}
  seeds=tests/fuzz/corpus/$name
  scratch=build/fuzz/corpus/$name
  mkdir -p "$scratch"
  echo "fuzz: $name for ${seconds}s"
  if ! "$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix=build/fuzz/artifacts/"$name"- "$scratch" "$seeds" \
      >build/fuzz/"$name".log 2>&1; then
    echo "fuzz: $name FAILED; see build/fuzz/$name.log and build/fuzz/artifacts/"
    tail -40 build/fuzz/"$name".log
    status=1
  else
    grep -E "stat::number_of_executed_units|cov:" build/fuzz/"$name".log | tail -2
  fi
done
exit $status
