#!/usr/bin/env bash
# WebSocket push latency of `strata serve` under tile load, for versions committed by
# another process, and the server's memory per idle subscriber (bench/ws_bench.cpp):
#   bench/push.sh [BUILD_DIR]
# BUILD_DIR (default build/release) holds apps/strata and bench/ws_bench; STRATA=... and
# WS_BENCH=... override either; SUBS (1000), LOAD (32 connections), PORT (18600), KEEP=1
# (keep the temporary directory).
# Simulates two small surveys (seeds 1 and 2), ingests the first into a new store, serves it
# with 2 threads, connects the subscribers (and the tile load), then ingests the second
# survey from a separate `strata ingest --version-every 20` until the bench has seen 3
# versions. A read-only SQLite probe notes when each version becomes visible in the store,
# which splits the latency (commit_time_s -> received) into the ingest's own commit
# and the server's part
# (its 10 ms poll, then the push to every subscriber).
set -euo pipefail
build=${1:-build/release}
S=${STRATA:-$build/apps/strata}
B=${WS_BENCH:-$build/bench/ws_bench}
subs=${SUBS:-1000}
load=${LOAD:-32}
port=${PORT:-18600}
[ -x "$S" ] || { echo "no $S (build the strata target)"; exit 2; }
[ -x "$B" ] || { echo "no $B (build the ws_bench target, or set WS_BENCH)"; exit 2; }
command -v curl >/dev/null || { echo "needs curl"; exit 2; }
command -v python3 >/dev/null || { echo "needs python3"; exit 2; }

# Each subscriber is a descriptor in the server and in the bench.
ulimit -n 65536 2>/dev/null || ulimit -n "$(ulimit -Hn)"
echo "ulimit -n: $(ulimit -n) (hard $(ulimit -Hn)); server and bench inherit it"

dir=$(mktemp -d)
spid= bpid= ipid= ppid_=
cleanup() {
  for p in $bpid $ipid $ppid_ $spid; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  if [ "${KEEP:-0}" = 1 ]; then echo "kept $dir"; else rm -rf "$dir"; fi
}
trap cleanup EXIT

"$S" simulate --scenario small --out "$dir/sim" >/dev/null
"$S" simulate --scenario small --seed 2 --out "$dir/sim2" >/dev/null
"$S" ingest "$dir/sim/survey.slog" --store "$dir/store" | grep committed | sed 's/^/store: /'

"$S" serve --store "$dir/store" --bind "127.0.0.1:$port" --threads 2 > "$dir/serve.log" 2>&1 &
spid=$!
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done
curl -sf "http://127.0.0.1:$port/healthz" >/dev/null || { cat "$dir/serve.log"; exit 1; }
echo "server: pid $spid on 127.0.0.1:$port, 2 threads, fd limit $(awk '/open files/ {print $4}' /proc/$spid/limits)"

# The probe: when each version's row becomes visible to a reader of the store (every 2 ms).
python3 - "$dir/store/store.sqlite" > "$dir/visible" <<'PY' &
import sqlite3, sys, time
db = sqlite3.connect("file:%s?mode=ro" % sys.argv[1], uri=True)
last = db.execute("SELECT COALESCE(MAX(id), 0) FROM versions").fetchone()[0]
while True:
    rows = db.execute("SELECT id, commit_time FROM versions WHERE id > ? ORDER BY id", (last,)).fetchall()
    now = time.time()
    for i, c in rows:
        print(i, repr(c), repr(now), flush=True)
        last = i
    time.sleep(0.002)
PY
ppid_=$!

"$B" --url "http://127.0.0.1:$port" --subscribers "$subs" --server-pid "$spid" \
  --load-connections "$load" --versions 3 --seconds 180 --ready-file "$dir/ready" \
  > "$dir/bench.json" 2> "$dir/bench.err" &
bpid=$!
for _ in $(seq 600); do [ -f "$dir/ready" ] || ! kill -0 "$bpid" 2>/dev/null && break; sleep 0.1; done
[ -f "$dir/ready" ] || { echo "ws_bench did not get ready:"; cat "$dir/bench.err"; exit 1; }

# Versions from another process while the bench measures.
"$S" ingest "$dir/sim2/survey.slog" --store "$dir/store" --version-every 20 > "$dir/ingest2.log" 2>&1 &
ipid=$!
ingest_done= interrupted=
while kill -0 "$bpid" 2>/dev/null; do
  if [ -z "$ingest_done" ] && ! kill -0 "$ipid" 2>/dev/null; then ingest_done=$(date +%s); fi
  # Fewer versions than asked for: stop the bench 10 s after the ingest.
  if [ -n "$ingest_done" ] && [ -z "$interrupted" ] && [ $(($(date +%s) - ingest_done)) -ge 10 ]; then
    kill -INT "$bpid"
    interrupted=1
  fi
  sleep 0.2
done
brc=0
wait "$bpid" || brc=$?
bpid=
sed 's/^/  /' "$dir/bench.err"
[ "$brc" = 0 ] || echo "ws_bench exited with $brc"
wait "$ipid" || echo "ingest exited with $?"
ipid=
sed -n 's/^/ingest 2: /p' "$dir/ingest2.log" | grep -E "committed|rror" || true
kill "$ppid_" 2>/dev/null || true
wait "$ppid_" 2>/dev/null || true
ppid_=
echo "server memory after the bench: $(awk '/VmRSS|VmHWM/ {printf "%s %s kB  ", $1, $2}' /proc/$spid/status)"
kill "$spid"
wait "$spid" 2>/dev/null || true
spid=
grep -iE "error|warn" "$dir/serve.log" | head -5 | sed 's/^/server log: /' || true

python3 - "$dir/bench.json" "$dir/visible" <<'PY'
import json, sys
b = json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])
visible = {}
for line in open(sys.argv[2]):
    i, c, v = line.split()
    visible[int(i)] = (float(c), float(v))
s, srv, load, push = b["subscribers"], b.get("server", {}), b["load"], b["push"]
print("subscribers: %d of %d connected in %.2f s (handshake p50 %s ms, max %s ms), errors %s"
      % (s["connected"], s["requested"], s["connect_s"], s["handshake_ms"]["p50"],
         s["handshake_ms"]["max"], s["connect_errors"] or "none"))
if srv:
    print("server VmRSS: %d kB before, %d kB with the subscribers: %.1f kB per idle subscriber;"
          " %d kB at the end (HWM %d kB)" % (srv["rss_kb_before"], srv["rss_kb_connected"],
          srv["rss_kb_per_subscriber"], srv["rss_kb_end"], srv["hwm_kb_end"]))
    print("server CPU: %.2f s while connecting, %.2f s while measuring (%.1f s, bench %.2f s)"
          % (srv["cpu_s_connect"], srv["cpu_s_measure"], b["run"]["measure_s"],
             b["run"]["client_cpu_s_measure"]))
print("tile load: %d connections, %d requests, %.0f req/s, status %s, errors %s, latency p50 %s"
      " p99 %s max %s ms" % (load["connections"], load["requests"], load["requests_per_s"],
      load["status"], load["errors"] or "none", load["latency_ms"]["p50"],
      load["latency_ms"]["p99"], load["latency_ms"]["max"]))
print("push latency, commit_time_s -> received by a subscriber (ms); 'commit' = commit_time_s ->"
      " visible in the store (the ingest's\nproducts and transaction), 'server' = visible ->"
      " received (poll + fan-out):")
print("%8s %9s %8s %8s %8s %8s | %8s | %8s %8s %8s" % ("version", "received", "bytes", "p50",
      "p95", "max", "commit", "server50", "server95", "servmax"))
for v in push["per_version"]:
    lat = v["latency_ms"] or {}
    c = visible.get(v["id"])
    commit = (c[1] - c[0]) * 1e3 if c else None
    f = lambda x: "%8.1f" % x if x is not None else "%8s" % "-"
    sv = lambda k: f(lat[k] - commit) if commit is not None and lat.get(k) is not None else f(None)
    print("%8d %4d/%-4d %8d %s %s %s | %s | %s %s %s" % (v["id"], v["received"], s["connected"],
          v["bytes"], f(lat.get("p50")), f(lat.get("p95")), f(lat.get("max")), f(commit),
          sv("p50"), sv("p95"), sv("max")))
a = push["latency_ms"]
print("all versions: p50 %s, p95 %s, max %s ms over %d receipts; resyncs %d, duplicates %d,"
      " out of order %d, other layers' tiles %d, error messages %d" % (a["p50"], a["p95"],
      a["max"], a["n"], push["resyncs"], push["duplicates"], push["out_of_order"],
      push["filter_violations"], push["error_messages"]))
cl = b["close"]
print("close: %d clean, %d closed by the server, %d left open %s; stop: %s"
      % (cl["clean"], cl["by_server"], cl["still_open"], cl["reasons"] or "", b["run"]["stop"]))
PY
echo "summary: $(tail -1 "$dir/bench.json")"
