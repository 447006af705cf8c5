#!/usr/bin/env bash
# Hot tiles and /healthz of `strata serve` under a flood of a slow route (issue 36's
# must-hold: "under a flood of 70 clients on any slow route, encoded or not, hot tiles keep
# p99 < 20 ms and /healthz < 50 ms").
#   bench/flood.sh STORE [BUILD_DIR] [SECONDS]
# STORE: a store with DEM tile rows and versions, e.g. from `strata ingest` of the bejanca
# survey (opened read-only by serve). For each slow route (diff, its percent-encoded
# spelling, a diff tile at the hot tile, verify, its encoded spelling) 70 clients loop on
# it (wrk -c70, in the background; beyond the server's 64 slow requests it answers 503,
# which is expected) while the hot tile is measured (wrk -t1 -c16 --latency, SECONDS) and
# /healthz is probed (curl, a new connection every ~50 ms, as a load balancer would).
# Before the next route the script waits for the server's pool to drain (the slow work
# queued by the flood goes on after its clients are gone), at most FLOOD_DRAIN seconds
# (env, default 300). The server's RSS is read from /proc before and after.
# PASS: hot tile p99 < 20 ms with no non-2xx, and every /healthz probe 200 within 50 ms.
# Exit 0 once the table is printed (a measurement, not a test); 2 for bad usage / no wrk.
set -euo pipefail
usage="usage: bench/flood.sh STORE [BUILD_DIR] [SECONDS]"
[ $# -ge 1 ] && [ $# -le 3 ] || { echo "$usage" >&2; exit 2; }
store=$1
build=${2:-build/release}
secs=${3:-10}
drain_max=${FLOOD_DRAIN:-300}
[[ $secs =~ ^[1-9][0-9]*$ ]] || { echo "$usage (SECONDS: a positive integer)" >&2; exit 2; }
[[ $drain_max =~ ^[0-9]+$ ]] || { echo "FLOOD_DRAIN: whole seconds" >&2; exit 2; }
[ -d "$store" ] || { echo "no store directory $store" >&2; exit 2; }
S="$build/apps/strata"
[ -x "$S" ] || { echo "no strata binary at $S" >&2; exit 2; }
command -v wrk >/dev/null || { echo "needs wrk (apt-get install wrk)" >&2; exit 2; }
command -v curl >/dev/null || { echo "needs curl" >&2; exit 2; }
command -v python3 >/dev/null || { echo "needs python3" >&2; exit 2; }
dir=$(mktemp -d)
cleanup() {
  [ -n "${fpid:-}" ] && kill "$fpid" 2>/dev/null || true
  [ -n "${wpid:-}" ] && kill "$wpid" 2>/dev/null || true
  if [ -n "${spid:-}" ]; then
    kill "$spid" 2>/dev/null || true
    # A graceful stop may wait for queued slow work; give it a few seconds.
    for _ in $(seq 50); do kill -0 "$spid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$spid" 2>/dev/null || true
    wait "$spid" 2>/dev/null || true
  fi
  rm -rf "$dir"
}
trap cleanup EXIT

"$S" export tiles --store "$store" --out "$dir/tiles" >/dev/null
# The hot tile is the largest native-zoom one, as in bench/serve.sh.
hot=$(cd "$dir/tiles" && ls -S $(find . -name '*.png' | sort -t/ -k2,2n | tail -50) | head -1 | sed 's|^\./|/tiles/dem/|')
[ -n "$hot" ] || { echo "no DEM tiles in $store" >&2; exit 1; }
hot_bytes=$(stat -c %s "$dir/tiles/${hot#/tiles/dem/}")
rm -rf "$dir/tiles"

"$S" serve --store "$store" --bind 127.0.0.1:0 --threads 2 > "$dir/serve.log" 2>&1 &
spid=$!
port=
for _ in $(seq 100); do
  port=$(grep -oE 'http://127\.0\.0\.1:[0-9]+' "$dir/serve.log" | head -1 | sed 's|.*:||' || true)
  [ -n "$port" ] && curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break
  kill -0 "$spid" 2>/dev/null || break
  port=; sleep 0.1
done
[ -n "$port" ] || { echo "strata serve did not come up:" >&2; cat "$dir/serve.log" >&2; exit 1; }
base=http://127.0.0.1:$port

# The first and the last version (oldest first; `latest` is the newest id).
read -r va vb < <(curl -sf "$base/api/v1/versions?limit=1" | python3 -c '
import json, sys
j = json.load(sys.stdin)
print(j["versions"][0]["id"] if j["versions"] else 0, j["latest"])')
[ "$va" -gt 0 ] || { echo "the store has no versions" >&2; exit 1; }
zxy=${hot#/tiles/dem/}; zxy=${zxy%.png}

routes=(
  "diff|/api/v1/diff?from=$va&to=$vb"
  "d%69ff|/api/v1/d%69ff?from=$va&to=$vb"
  "diff-tile|/tiles/diff/$zxy.png?from=$va&to=$vb"
  "verify|/api/v1/verify"
  "%76erify|/api/v1/%76erify"
)

rss_mb() { awk '/^VmRSS/ {printf "%.0f", $2 / 1024}' "/proc/$spid/status" 2>/dev/null || echo "?"; }
hwm_mb() { awk '/^VmHWM/ {printf "%.0f", $2 / 1024}' "/proc/$spid/status" 2>/dev/null || echo "?"; }
metric() {  # NAME: the value of a /metrics series, or empty
  curl -s --max-time 2 "$base/metrics" | awk -v n="$1" '$1 == n {print $2; exit}' || true
}
# wrk's times (e.g. 812.00us, 1.23ms, 2.01s, 1.50m) in ms.
to_ms() {
  awk '{ v = $1
         if (v ~ /us$/) { sub(/us$/, "", v); printf "%.2f\n", v / 1000 }
         else if (v ~ /ms$/) { sub(/ms$/, "", v); printf "%.2f\n", v }
         else if (v ~ /s$/) { sub(/s$/, "", v); printf "%.2f\n", v * 1000 }
         else if (v ~ /m$/) { sub(/m$/, "", v); printf "%.2f\n", v * 60000 }
         else if (v ~ /h$/) { sub(/h$/, "", v); printf "%.2f\n", v * 3600000 }
         else print "?" }'
}
wrk_pct() {  # FILE PCT: the PCT% latency of wrk --latency, in ms
  local v
  v=$(awk -v p="$2%" '$1 == p {print $2; exit}' "$1")
  if [ -n "$v" ]; then echo "$v" | to_ms; else echo "?"; fi
}
wrk_rps() { awk '/^Requests\/sec:/ {printf "%.0f", $2; f = 1} END {if (!f) print "?"}' "$1"; }
wrk_non2xx() { awk '/Non-2xx or 3xx responses:/ {print $NF; f = 1} END {if (!f) print 0}' "$1"; }
wrk_timeouts() { awk '/Socket errors:/ {print $NF; f = 1} END {if (!f) print 0}' "$1"; }
# Probe lines "CODE SECONDS": "p50 p99 max n bad" in ms (nearest rank), bad = not 200.
probe_stats() {
  awk '{ n++; t[n] = $2 * 1000; if ($1 != "200") bad++ }
       END { if (!n) { print "? ? ? 0 0"; exit }
             for (i = 2; i <= n; i++) { x = t[i]; j = i - 1
               while (j > 0 && t[j] > x) { t[j + 1] = t[j]; j-- } t[j + 1] = x }
             r50 = int(0.50 * n + 0.999999); r99 = int(0.99 * n + 0.999999)
             printf "%.2f %.2f %.2f %d %d\n", t[r50], t[r99], t[n], n, bad + 0 }' "$1"
}

measure() {  # TAG: hot tile (wrk) and /healthz probes (curl) for SECONDS, side by side
  wrk -t1 -c16 -d"${secs}s" --latency "$base$hot" > "$dir/hot.$1" 2>&1 &
  wpid=$!
  : > "$dir/hz.$1"
  while kill -0 "$wpid" 2>/dev/null; do
    curl -s -o /dev/null --max-time 2 -w '%{http_code} %{time_total}\n' "$base/healthz" \
      >> "$dir/hz.$1" || true
    sleep 0.05
  done
  wait "$wpid" || true
  wpid=
}

drain() {  # wait for the slow pool to empty (at most FLOOD_DRAIN s); prints "SECONDS LEFT"
  local t0 n
  t0=$(date +%s.%N)
  while :; do
    n=$(metric strata_slow_requests)
    [ "${n:-1}" = 0 ] && break
    awk -v a="$t0" -v b="$(date +%s.%N)" -v m="$drain_max" 'BEGIN {exit !(b - a >= m)}' && break
    sleep 0.5
  done
  awk -v a="$t0" -v b="$(date +%s.%N)" -v n="${n:-?}" 'BEGIN {printf "%.1f %s\n", b - a, n}'
}

row() {  # LABEL TAG FLOOD_FILE|- POOL DRAIN LEFT RSS
  local label=$1 tag=$2 ff=$3 pool=$4 dsec=$5 left=$6 rss=$7
  local frps=- fbad=- ftmo=-
  if [ "$ff" != - ]; then frps=$(wrk_rps "$ff"); fbad=$(wrk_non2xx "$ff"); ftmo=$(wrk_timeouts "$ff"); fi
  local hf="$dir/hot.$tag" hrps p50 p99 hbad
  hrps=$(wrk_rps "$hf"); p50=$(wrk_pct "$hf" 50); p99=$(wrk_pct "$hf" 99); hbad=$(wrk_non2xx "$hf")
  local z50 z99 zmax zn zbad
  read -r z50 z99 zmax zn zbad < <(probe_stats "$dir/hz.$tag")
  local why=""
  awk -v v="$p99" 'BEGIN {exit !(v != "?" && v + 0 < 20)}' || why+="p99,"
  [ "$hbad" = 0 ] || why+="tile-non2xx,"
  awk -v v="$zmax" -v n="$zn" 'BEGIN {exit !(n > 0 && v + 0 < 50)}' || why+="healthz,"
  [ "$zbad" = 0 ] || why+="healthz-non200,"
  local verdict=PASS
  [ -z "$why" ] || verdict="FAIL(${why%,})"
  [ "$verdict" = PASS ] || fails=$((fails + 1))
  printf "%-10s %8s %7s %5s %7s | %7s %7s %7s %5s | %7s %7s %7s %4s | %6s %4s %6s | %s\n" \
    "$label" "$frps" "$fbad" "$ftmo" "$pool" "$hrps" "$p50" "$p99" "$hbad" \
    "$z50" "$z99" "$zmax" "$zn" "$dsec" "$left" "$rss" "$verdict" >> "$dir/table"
}

# Warm: the first request of a tile encodes it.
curl -s -o /dev/null "$base$hot"
rss0=$(rss_mb)
fails=0
: > "$dir/table"

measure base
row baseline base - - - - "$(rss_mb)"

for r in "${routes[@]}"; do
  label=${r%%|*}; path=${r#*|}
  tot0=$(metric strata_slow_requests_total)
  wrk -t1 -c70 -d"$((secs + 2))s" "$base$path" > "$dir/flood.$label" 2>&1 &
  fpid=$!
  sleep 1
  measure "$label"
  wait "$fpid" || true
  fpid=
  tot1=$(metric strata_slow_requests_total)
  pool=$(( ${tot1:-0} - ${tot0:-0} ))
  read -r dsec left < <(drain)
  # '*': the pool was still busy with the previous route's queued work when this flood began.
  [ "${prev_left:-0}" = 0 ] || label="$label*"
  row "$label" "${r%%|*}" "$dir/flood.${r%%|*}" "$pool" "$dsec" "$left" "$(rss_mb)"
  prev_left=$left
done
rss1=$(rss_mb)
hwm=$(hwm_mb)

echo "strata serve --threads 2, store $store (versions $va..$vb), $(nproc) cores"
echo "hot tile $hot ($hot_bytes bytes); flood: wrk -t1 -c70 -d$((secs + 2))s, measured from 1 s in for ${secs} s"
for r in "${routes[@]}"; do printf "  %-10s %s\n" "${r%%|*}" "${r#*|}"; done
echo
printf "%-10s %8s %7s %5s %7s | %7s %7s %7s %5s | %7s %7s %7s %4s | %6s %4s %6s | %s\n" \
  "" "flood" "flood" "flood" "pool" "tile" "tile" "tile" "tile" "healthz" "healthz" "healthz" "" \
  "drain" "left" "RSS" ""
printf "%-10s %8s %7s %5s %7s | %7s %7s %7s %5s | %7s %7s %7s %4s | %6s %4s %6s | %s\n" \
  "route" "req/s" "non2xx" "tmo" "taken" "req/s" "p50 ms" "p99 ms" "non2x" \
  "p50 ms" "p99 ms" "max ms" "n" "s" "" "MB" "p99 < 20 ms, healthz < 50 ms"
cat "$dir/table"
echo
echo "flood non2xx: 503s beyond the 64 slow requests (expected); tmo: wrk's 2 s timeouts;"
echo "pool taken: strata_slow_requests_total during the flood; drain: wait after it for"
echo "strata_slow_requests to reach 0 (left: still queued after FLOOD_DRAIN=${drain_max} s;"
echo "a route marked * began with the pool still busy, so fewer of its requests were taken)."
echo "RSS: ${rss0} MB before, ${rss1} MB after, peak (VmHWM) ${hwm} MB"
echo "$fails of $(( ${#routes[@]} + 1 )) rows FAIL"
exit 0
