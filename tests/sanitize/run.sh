#!/usr/bin/env bash
# The test suites under AddressSanitizer + UndefinedBehaviorSanitizer (preset "asan":
# GCC, -O1, assertions on). Any sanitizer report fails the test that triggered it.
#   tests/sanitize/run.sh [all]
# Without an argument (what `make test` runs): the suites of the libraries that parse
# untrusted bytes, the vehicle log reader (ingest_test) and the server core (request
# targets and tile paths, tokens and tickets, metrics, WebSocket subscriptions:
# server_core_test), the same libraries the fuzzers cover. A sanitizer build of
# everything takes about an hour on 2 cores (OpenVDB's mesher alone takes 6 minutes to
# compile instrumented), which CI's budget does not allow. With `all`: every suite
# (BENCHMARKS.md has the last such run).
set -euo pipefail
cd "$(dirname "$0")/../.."
targets=(ingest_test server_core_test)
if [ "${1:-}" = all ]; then targets=(all); fi
cmake --preset asan -DSTRATA_WERROR=ON >/dev/null
cmake --build --preset asan --target "${targets[@]}"
# halt_on_error: the first report ends the process, so the test fails with it.
# detect_leaks: leaks fail too (suppressions for third-party singletons in lsan.supp).
export ASAN_OPTIONS=halt_on_error=1:detect_leaks=1:abort_on_error=0:strict_string_checks=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
export LSAN_OPTIONS=suppressions=$PWD/tests/sanitize/lsan.supp:print_suppressions=0
if [ "${targets[0]}" = all ]; then
  ctest --preset asan -j2
else
  # Log.TruncatedAtEveryByte* opens the reader once per byte of a log: 142 s under the
  # sanitizers (the log_reader fuzz target, built with ASan + UBSan, covers truncation).
  for t in "${targets[@]}"; do
    echo "asan: $t"
    build/asan/tests/"$t" --gtest_brief=1 --gtest_filter=-Log.TruncatedAtEveryByte*
  done
fi
