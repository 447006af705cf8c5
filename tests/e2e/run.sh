#!/usr/bin/env bash
# End-to-end browser tests of the web app (clients/web/tests/e2e.mjs: Playwright-core
# driving Debian's /usr/bin/chromium headless) against a real `strata serve` on the
# simulated `small` site. Screenshots: build/e2e/ (the CI artifacts).
#   tests/e2e/run.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:-build/release}
S="$build/apps/strata"
[ -f clients/web/dist/index.html ] || { echo "e2e: clients/web/dist missing (make build)"; exit 1; }
dir=$(mktemp -d)
pid=
cleanup() {
  [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null
  rm -rf "$dir"
}
trap cleanup EXIT
"$S" simulate --scenario small --out "$dir/sim" >/dev/null
"$S" ingest "$dir/sim/survey.slog" --store "$dir/store" --poses "$dir/sim/truth/trajectory.tum" \
  --version-every 45 >/dev/null
# A second survey of the site, which e2e.mjs POSTs to the running server (live refresh).
"$S" simulate --scenario small --base "$dir/sim" --seed 2 --out "$dir/sim2" >/dev/null
# An ingest token; reads stay open (the file's "read": "open").
token=$("$S" token add --file "$dir/tokens.json" --name e2e --role ingest 2>"$dir/token.err") ||
  { cat "$dir/token.err"; exit 1; }
# Port 0: the kernel picks a free one, which serve prints in its first line.
"$S" serve --store "$dir/store" --bind "127.0.0.1:0" --web clients/web/dist --auth "$dir/tokens.json" \
  >"$dir/serve.log" 2>&1 &
pid=$!
port=
for _ in $(seq 600); do
  kill -0 "$pid" 2>/dev/null || { echo "e2e: strata serve exited:"; cat "$dir/serve.log"; exit 1; }
  port=$(grep -o -m1 'http://127\.0\.0\.1:[0-9]*/' "$dir/serve.log" | sed 's|.*:\([0-9]*\)/|\1|') || true
  [ -n "$port" ] && curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break
  port=
  sleep 0.1
done
[ -n "$port" ] || { echo "e2e: strata serve did not start in 60 s:"; cat "$dir/serve.log"; exit 1; }
mkdir -p build/e2e
STRATA_URL="http://127.0.0.1:$port" STRATA_ARTIFACTS=build/e2e STRATA_INGEST_TOKEN="$token" \
  STRATA_INGEST_LOG="$dir/sim2/survey.slog" node clients/web/tests/e2e.mjs
