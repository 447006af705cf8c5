#!/usr/bin/env bash
# Tile throughput of `strata serve` against nginx serving the same tiles as static files
# (exported with `strata export tiles`), side by side in one run (issue 7 targets):
# wrk, 64 connections, on one hot DEM tile and on a random mix over the whole pyramid.
#   bench/serve.sh STORE [BUILD_DIR] [SECONDS]
# STORE: a store with DEM tile rows, e.g. from `strata ingest` of the bejanca survey.
set -euo pipefail
store=${1:?usage: bench/serve.sh STORE [BUILD_DIR] [SECONDS]}
build=${2:-build/release}
secs=${3:-10}
S="$build/apps/strata"
command -v wrk >/dev/null || { echo "needs wrk (apt-get install wrk)"; exit 2; }
command -v nginx >/dev/null || [ -x /usr/sbin/nginx ] || { echo "needs nginx (apt-get install nginx-light)"; exit 2; }
NGINX=$(command -v nginx || echo /usr/sbin/nginx)
dir=$(mktemp -d)
chmod 755 "$dir"  # nginx workers run as www-data
cleanup() {
  [ -f "$dir/nginx.pid" ] && kill "$(cat "$dir/nginx.pid")" 2>/dev/null || true
  [ -n "${spid:-}" ] && kill "$spid" 2>/dev/null || true
  rm -rf "$dir"
}
trap cleanup EXIT

"$S" export tiles --store "$store" --out "$dir/tiles" >/dev/null
# Every exported tile as a request path; the hot tile is the largest native-zoom one.
(cd "$dir/tiles" && find . -name '*.png' | sed 's|^\./|/tiles/dem/|') > "$dir/paths"
hot=$(cd "$dir/tiles" && ls -S $(find . -name '*.png' | sort -t/ -k2,2n | tail -50) | head -1 | sed 's|^\./|/tiles/dem/|')
echo "tiles: $(wc -l < "$dir/paths"), $(du -sh "$dir/tiles" | cut -f1); hot tile $hot ($(stat -c %s "$dir/tiles/${hot#/tiles/dem/}") bytes)"
cat > "$dir/mix.lua" <<LUA
local paths = {}
for line in io.lines("$dir/paths") do paths[#paths + 1] = line end
math.randomseed(7)
request = function() return wrk.format("GET", paths[math.random(#paths)]) end
LUA

run() {  # run NAME URL_BASE
  local name=$1 base=$2
  for what in hot mix; do
    if [ $what = hot ]; then
      out=$(wrk -t2 -c64 -d"${secs}s" --latency "$base$hot")
    else
      out=$(wrk -t2 -c64 -d"${secs}s" --latency -s "$dir/mix.lua" "$base")
    fi
    rps=$(echo "$out" | awk '/Requests\/sec/ {print $2}')
    p99=$(echo "$out" | awk '$1 == "99%" {print $2}')
    p50=$(echo "$out" | awk '$1 == "50%" {print $2}')
    non2xx=$(echo "$out" | awk '/Non-2xx/ {print $5}')
    printf "%-7s %-4s %10s req/s  p50 %8s  p99 %8s  non-2xx %s\n" "$name" "$what" "$rps" "$p50" "$p99" "${non2xx:-0}"
    echo "$name $what $rps" >> "$dir/results"
  done
}

sed -e "s|@DIR@|$dir|g" -e "s|@PORT@|18481|g" -e "s|@TILES@|$dir/tiles|g" bench/nginx.conf > "$dir/nginx.conf"
"$NGINX" -c "$dir/nginx.conf" -p "$dir"
sleep 0.5
run nginx http://127.0.0.1:18481
kill "$(cat "$dir/nginx.pid")"; rm -f "$dir/nginx.pid"
sleep 0.5

"$S" serve --store "$store" --bind 127.0.0.1:18482 --threads 2 > "$dir/serve.log" 2>&1 &
spid=$!
for _ in $(seq 50); do curl -sf http://127.0.0.1:18482/healthz >/dev/null && break; sleep 0.1; done
# Warm the cache once over every tile (the first request of a tile encodes it).
while read -r p; do curl -s -o /dev/null "http://127.0.0.1:18482$p"; done < "$dir/paths"
run strata http://127.0.0.1:18482
kill "$spid"; wait "$spid" 2>/dev/null || true; spid=
python3 - "$dir/results" <<'PY'
import sys
r = {}
for line in open(sys.argv[1]):
    n, w, v = line.split(); r[(n, w)] = float(v)
for w in ("hot", "mix"):
    print("strata / nginx, %s: %.2fx" % (w, r[("strata", w)] / r[("nginx", w)]))
PY
