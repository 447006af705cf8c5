#!/usr/bin/env bash
# Soak test of `strata serve`: mixed read load while logs are POSTed to /api/v1/ingest
# continuously, for MINUTES minutes (issue 10). `make test` runs it for 2 minutes with
# SOAK_CHECK=1 (fails on any error or on memory growth after the first minute).
#   bench/soak.sh MINUTES [BUILD_DIR]     (MINUTES may be fractional: 0.5)
# 1. Simulates the `small` site (seed 1) and ingests it (truth poses, a version every 20 s),
#    then K=4 short second surveys of the same site (--base, seeds 2..5, 90 s of data each)
#    to POST: the first round adds versions, later rounds are idempotent re-ingests (200,
#    already_ingested), so ingest never stops.
# 2. Starts `strata serve` on a free 127.0.0.1 port with an ingest token
#    (`strata token add --role ingest`).
# 3. Read load over TileJSON (dem, mesh), DEM tiles at several zooms in png (terrarium and
#    mapbox), f32 and tif, latest and pinned, mesh tiles, diff tiles, /api/v1/versions[/N
#    [/changes]] and /api/v1/diff: wrk (2 connections, 1 thread, a Lua mix) if installed,
#    else 2 curl workers on keep-alive connections. Meanwhile one client POSTs the logs
#    one after another, and the server's VmRSS is sampled every 5 s.
# 4. Prints a JSON summary: RSS (first, max, last, growth after the first minute), errors
#    (non-2xx/304 answers, failed ingests), latency percentiles, requests and ingests.
set -euo pipefail
minutes=${1:?usage: bench/soak.sh MINUTES [BUILD_DIR]}
build=${2:-build/release}
S="$build/apps/strata"
[ -x "$S" ] || { echo "no $S (build the strata target)"; exit 2; }
secs=$(python3 -c "print(max(10, int(float('$minutes') * 60)))")
dir=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  [ -n "${spid:-}" ] && kill "$spid" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$dir"
}
trap cleanup EXIT

echo "soak: simulating and ingesting the small site in $dir" >&2
"$S" simulate --scenario small --seed 1 --out "$dir/sim1" >/dev/null
"$S" ingest "$dir/sim1/survey.slog" --store "$dir/store" \
  --poses "$dir/sim1/truth/trajectory.tum" --version-every 20 >/dev/null
logs=()
for seed in 2 3 4 5; do
  "$S" simulate --scenario small --base "$dir/sim1" --seed "$seed" --duration 90 \
    --out "$dir/sim$seed" >/dev/null
  logs+=("$dir/sim$seed/survey.slog")
done
token=$("$S" token add --file "$dir/tokens.json" --name soak --role ingest 2>/dev/null)

"$S" serve --store "$dir/store" --bind 127.0.0.1:0 --threads 2 --auth "$dir/tokens.json" \
  >"$dir/serve.log" 2>&1 &
spid=$!
for _ in $(seq 100); do grep -q "serving" "$dir/serve.log" && break; sleep 0.1; done
base=$(grep -o 'http://127.0.0.1:[0-9]*' "$dir/serve.log" | head -1)
[ -n "$base" ] || { cat "$dir/serve.log"; exit 1; }
echo "soak: serving on $base (pid $spid) for ${secs}s" >&2

# The request mix: tiles version 1 wrote (several zooms), both layers, the JSON routes.
curl -sf "$base/api/v1/versions/1/changes" >"$dir/changes.json"
latest=$(curl -sf "$base/api/v1/versions?limit=1" | python3 -c "import json,sys; print(json.load(sys.stdin)['latest'])")
python3 - "$dir/changes.json" "$latest" >"$dir/paths" <<'PY'
import json, sys
ch = json.load(open(sys.argv[1]))["changed"]
latest = int(sys.argv[2])
dem = sorted(ch.get("dem", []))
zooms = sorted({t[0] for t in dem})
paths = ["/tiles/dem.json", "/tiles/mesh.json", "/api/v1/versions", "/api/v1/versions/1",
         "/api/v1/versions/1/changes", "/api/v1/diff?from=1&to=%d" % latest, "/healthz"]
for z in zooms[-4:] + zooms[:1]:  # the native zoom and three above it, and the top
    for t in [t for t in dem if t[0] == z][:3]:
        s = "%d/%d/%d" % tuple(t)
        paths += ["/tiles/dem/%s.png" % s, "/tiles/dem/%s.png?encoding=mapbox" % s,
                  "/tiles/dem/%s.f32" % s, "/tiles/dem/%s.tif?v=1" % s,
                  "/tiles/dem/%s.png?v=%d" % (s, latest),
                  "/tiles/diff/%s.png?from=1&to=%d" % (s, latest)]
for t in sorted(ch.get("mesh", []))[-6:]:
    paths.append("/tiles/mesh/%d/%d/%d.glb" % tuple(t))
print("\n".join(paths))
PY
echo "soak: $(wc -l <"$dir/paths") paths in the mix, ${#logs[@]} logs to POST" >&2

# VmRSS every 5 s: seconds since start, kB.
t0=$(date +%s.%N)
(while kill -0 "$spid" 2>/dev/null; do
   echo "$(python3 -c "import time; print('%.1f' % (time.time() - $t0))") $(awk '/VmRSS/ {print $2}' /proc/$spid/status)"
   sleep 5
 done) >"$dir/rss" &
pids+=($!)

# Ingest: POST the logs round-robin until the end: "status seconds" per POST.
(end=$(( $(date +%s) + secs )); i=0
 while [ "$(date +%s)" -lt "$end" ]; do
   log=${logs[$((i % ${#logs[@]}))]}; i=$((i + 1))
   curl -s -o "$dir/ingest.last" -w '%{http_code} %{time_total}\n' --max-time 600 \
     -H "Authorization: Bearer $token" -H "Content-Type: application/octet-stream" \
     --data-binary @"$log" "$base/api/v1/ingest" || echo "000 0"
 done) >"$dir/ingest" &
ipid=$!
pids+=($ipid)

# Read load.
if command -v wrk >/dev/null; then
  cat >"$dir/mix.lua" <<LUA
local paths = {}
for line in io.lines("$dir/paths") do paths[#paths + 1] = line end
local i = 0
request = function()
  i = i % #paths + 1
  return wrk.format("GET", paths[i])
end
LUA
  wrk -t1 -c2 -d"${secs}s" --timeout 30s --latency -s "$dir/mix.lua" "$base" >"$dir/wrk.out"
  loader=wrk
else
  # Each worker: one curl on a keep-alive connection per pass over the mix.
  awk -v b="$base" '{print "url = \"" b $0 "\"\noutput = /dev/null"}' "$dir/paths" >"$dir/curl.cfg"
  end=$(( $(date +%s) + secs ))
  for w in 1 2; do
    (while [ "$(date +%s)" -lt "$end" ]; do
       curl -s -K "$dir/curl.cfg" -w '%{http_code} %{time_total}\n' || true
     done) >"$dir/reads.$w" &
    pids+=($!)
  done
  sleep "$secs"
  loader=curl
fi
wait "$ipid" || true
sleep 1
kill -0 "$spid" 2>/dev/null || { echo "soak: the server died"; cat "$dir/serve.log"; exit 1; }

python3 - "$dir" "$loader" "$secs" <<'PY'
import glob, json, re, sys
d, loader, secs = sys.argv[1], sys.argv[2], int(sys.argv[3])
rss = [tuple(map(float, l.split())) for l in open(d + "/rss") if len(l.split()) == 2]
mb = lambda kb: round(kb / 1024, 1)
after_1min = [r for t, r in rss if t >= 60] or [rss[-1][1]]
out = {"seconds": secs, "loader": loader,
       "rss_mb": {"first": mb(rss[0][1]), "max": mb(max(r for _, r in rss)),
                  "last": mb(rss[-1][1]),
                  "growth_after_first_minute": mb(rss[-1][1] - after_1min[0]),
                  "samples": [[t, mb(r)] for t, r in rss]}}
if loader == "wrk":
    w = open(d + "/wrk.out").read()
    unit = {"us": 1e-3, "ms": 1.0, "s": 1e3}
    pct = {}
    for p, v, u in re.findall(r"^\s+(\d+)%\s+([\d.]+)(us|ms|s)\s*$", w, re.M):
        pct["p" + p] = round(float(v) * unit[u], 2)
    reqs = int(re.search(r"(\d+) requests in", w).group(1))
    non2xx = int((re.search(r"Non-2xx or 3xx responses: (\d+)", w) or [0, 0])[1])
    sock = sum(int(x) for x in re.findall(r"(?:connect|read|write|timeout) (\d+)", w))
    out["reads"] = {"requests": reqs, "per_s": round(reqs / secs, 1), "errors": non2xx + sock,
                    "latency_ms": pct}
else:
    lat, errors, reqs = [], 0, 0
    for f in glob.glob(d + "/reads.*"):
        for l in open(f):
            code, t = l.split()
            reqs += 1
            if not (code.startswith("2") or code == "304"): errors += 1
            lat.append(float(t) * 1e3)
    lat.sort()
    q = lambda p: round(lat[min(len(lat) - 1, int(p / 100 * len(lat)))], 2) if lat else None
    out["reads"] = {"requests": reqs, "per_s": round(reqs / secs, 1), "errors": errors,
                    "latency_ms": {"p50": q(50), "p90": q(90), "p99": q(99), "max": q(100)}}
ing = [l.split() for l in open(d + "/ingest")]
ok = [l for l in ing if l[0] in ("200", "201")]
out["ingest"] = {"posts": len(ing), "new": sum(l[0] == "201" for l in ing),
                 "idempotent": sum(l[0] == "200" for l in ing), "failed": len(ing) - len(ok),
                 "seconds_max": max([float(l[1]) for l in ok] or [0])}
out["errors"] = out["reads"]["errors"] + out["ingest"]["failed"]
print(json.dumps(out))
open(d + "/summary.json", "w").write(json.dumps(out))
PY
latest=$(curl -sf "$base/api/v1/versions?limit=1" | python3 -c "import json,sys; print(json.load(sys.stdin)['latest'])")
echo "soak: the store has $latest versions at the end" >&2
# SOAK_CHECK=1 (CI): fail on any error, and on memory growth after the first minute
# beyond 64 MB (caches are full by then; runs of 2 minutes or more).
if [ "${SOAK_CHECK:-0}" = 1 ]; then
  python3 - "$dir/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
growth = s["rss_mb"]["growth_after_first_minute"]
bad = []
if s["errors"]: bad.append(f"{s['errors']} errors")
if growth is not None and growth > 64: bad.append(f"{growth} MB of growth after the first minute")
if bad:
    print("soak: FAILED: " + ", ".join(bad)); sys.exit(1)
print("soak: ok (no errors, no growth beyond the caches)")
PY
fi
