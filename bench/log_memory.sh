#!/usr/bin/env bash
# Peak memory of a streaming read (`strata log info`) for logs of ~100 MB and ~1 GB.
# Memory should not depend on the size.   bench/log_memory.sh [BUILD_DIR]
set -euo pipefail
build=${1:-build/release}
strata=$build/apps/strata
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
for seconds in 1400 14000; do
  "$strata" log sample --seconds $seconds --out "$dir/log.slog" 2>/dev/null
  size=$(stat -c %s "$dir/log.slog")
  /usr/bin/time -f "%M %e" -o "$dir/time" "$strata" log info --sha256 "$dir/log.slog" >/dev/null
  read -r rss_kb secs <"$dir/time"
  awk -v b="$size" -v k="$rss_kb" -v s="$secs" \
    'BEGIN { printf "log %.0f MB: peak RSS %.1f MiB, %.2f s, %.0f MB/s\n", b / 1e6, k / 1024, s, b / 1e6 / s }'
  rm -f "$dir/log.slog"
done
