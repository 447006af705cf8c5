#!/usr/bin/env bash
# Peak resident memory of a command, sampled from /proc/PID/status every 0.1 s (what
# BENCHMARKS.md's ingest memory figures use; /usr/bin/time -v reports VmHWM alone).
#   bench/peak_rss.sh strata ingest LOG --store S --poses P --version-every 300
# Prints the sample with the highest VmRSS: seconds since start, VmRSS, RssAnon and
# RssFile (the mapped libraries), in KiB.
set -euo pipefail
[ $# -gt 0 ] || { echo "usage: $0 COMMAND [ARGS...]" >&2; exit 2; }
"$@" >/dev/null &
pid=$!
t0=$(date +%s.%N)
best="" best_rss=0
while kill -0 "$pid" 2>/dev/null; do
  if read -r rss anon file < <(awk '/^VmRSS/{r=$2} /^RssAnon/{a=$2} /^RssFile/{f=$2}
                                   END {if (r) print r, a, f}' "/proc/$pid/status" 2>/dev/null) &&
     [ -n "${rss:-}" ] && [ "$rss" -gt "$best_rss" ]; then
    best_rss=$rss
    best="$(awk -v a="$(date +%s.%N)" -v b="$t0" 'BEGIN {printf "%.1f", a - b}') s: VmRSS $rss KiB, RssAnon $anon KiB, RssFile $file KiB"
  fi
  sleep 0.1
done
wait "$pid" || { echo "$1 failed" >&2; exit 1; }
echo "peak: $best"
