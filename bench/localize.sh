#!/usr/bin/env bash
# Localization accuracy and speed on the simulator's pinned defaults (issue 4 targets),
# all with --align none against the simulator's truth:
#   hrov: fused APE vs the raw USBL fixes' error, depth error;
#   hrov with a 60 s USBL outage: forward-filter (dead reckoning) error inside it;
#   bejanca: APE outside the 90 s GNSS outage, drift inside it; run time.
#   bench/localize.sh [BUILD_DIR]
set -euo pipefail
build=${1:-build/release}
S="$build/apps/strata"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
ape() {  # ape REF EST [eval options...] -> "rmse max"
  local ref=$1 est=$2
  shift 2
  "$S" eval ape --ref "$ref" --est "$est" --align none --json "$@" |
    python3 -c 'import json,sys; j=json.load(sys.stdin); print("rmse %.4f m, max %.4f m (n %d)" % (j["rmse"], j["max"], j["matched"]))'
}
window() {  # window SITE_JSON KEY -> "t0 t1"
  python3 -c 'import json,sys; s=json.load(open(sys.argv[1]))["surveys"][0]; print(*s[sys.argv[2]])' "$1" "$2"
}
timed() {  # timed OUTFILE cmd... : wall seconds of the command
  /usr/bin/time -f "%e s wall, %M kB peak RSS" -o "$dir/time" "$@" >/dev/null
  cat "$dir/time"
}

echo "== hrov (10 min, USBL 1 Hz with 30% lost in bursts and 2% outliers, DVL, pressure)"
"$S" simulate --scenario hrov --out "$dir/hrov" >/dev/null
T="$dir/hrov/truth/trajectory.tum"
echo "localize (smoothed): $(timed "$S" localize "$dir/hrov/survey.slog" --out "$dir/h.tum" --fixes "$dir/h.fix.tum" --report "$dir/h.json")"
echo "  fused APE:         $(ape "$T" "$dir/h.tum")"
echo "  raw USBL fixes:    $(ape "$T" "$dir/h.fix.tum")"
echo "  depth (z) error:   $(python3 - "$T" "$dir/h.tum" <<'PY'
import sys, bisect, math
def load(p):
    return [list(map(float, l.split())) for l in open(p) if l.strip() and not l.startswith('#')]
ref, est = load(sys.argv[1]), load(sys.argv[2])
rt = [r[0] for r in ref]; s = n = 0
for e in est:
    i = bisect.bisect_left(rt, e[0] - 0.005)
    if i < len(rt) and abs(rt[i] - e[0]) < 0.01: s += (e[3] - ref[i][3]) ** 2; n += 1
print("rmse %.4f m (n %d)" % (math.sqrt(s / n), n))
PY
)"
echo "  position NEES:     $(python3 - "$T" "$dir/h" <<'PY'
import json, sys, bisect
ref = [list(map(float, l.split())) for l in open(sys.argv[1]) if l.strip() and not l.startswith('#')]
est = [list(map(float, l.split())) for l in open(sys.argv[2] + '.tum')]
cov = [json.loads(l)['cov'] for l in open(sys.argv[2] + '.cov.jsonl')]
rt = [r[0] for r in ref]; s = n = 0
def solve3(P, d):  # d^T P^-1 d by Cramer's rule
    a, b, c, e, f, g, h, i, k = P
    det = a*(f*k-g*i) - b*(e*k-g*h) + c*(e*i-f*h)
    inv = [(f*k-g*i), -(b*k-c*i), (b*g-c*f), -(e*k-g*h), (a*k-c*h), -(a*g-c*e), (e*i-f*h), -(a*i-b*h), (a*f-b*e)]
    return sum(d[r] * inv[3*r+q] * d[q] for r in range(3) for q in range(3)) / det
for e, C in zip(est, cov):
    i = bisect.bisect_left(rt, e[0] - 0.005)
    if i < len(rt) and abs(rt[i] - e[0]) < 0.01:
        d = [e[k] - ref[i][k] for k in (1, 2, 3)]
        s += solve3([C[0], C[1], C[2], C[6], C[7], C[8], C[12], C[13], C[14]], d); n += 1
print("mean %.2f (3 expected; n %d)" % (s / n, n))
PY
)"
"$S" localize "$dir/hrov/survey.slog" --out "$dir/hf.tum" --no-smooth >/dev/null
echo "  forward filter:    $(ape "$T" "$dir/hf.tum")"

echo "== hrov with a 60 s USBL outage (forward filter: DVL + IMU dead reckoning)"
"$S" simulate --scenario hrov --usbl-outage 60 --out "$dir/h60" >/dev/null
read -r o0 o1 < <(window "$dir/h60/truth/site.json" usbl_outage_s)
"$S" localize "$dir/h60/survey.slog" --out "$dir/h60.tum" --no-smooth >/dev/null
echo "  just before:       $(ape "$dir/h60/truth/trajectory.tum" "$dir/h60.tum" --from "$(python3 -c "print($o0-5)")" --to "$o0")"
echo "  inside the outage: $(ape "$dir/h60/truth/trajectory.tum" "$dir/h60.tum" --from "$o0" --to "$o1")"
echo "  distance in it:    $(python3 -c "print('%.1f m' % (1.15*($o1-$o0)))") (1.15 m/s)"

echo "== bejanca (22 min surface survey, GNSS 5 Hz + dual-antenna heading, 90 s outage)"
"$S" simulate --scenario bejanca --out "$dir/bej" >/dev/null
T="$dir/bej/truth/trajectory.tum"
read -r g0 g1 < <(window "$dir/bej/truth/site.json" gnss_outage_s)
for mode in smoothed filtered; do
  flag=""
  [ "$mode" = filtered ] && flag="--no-smooth"
  echo "localize ($mode): $(timed "$S" localize "$dir/bej/survey.slog" --out "$dir/b.tum" --report "$dir/b.json" $flag)"
  echo "  filter+smoother time (report): $(python3 -c "import json; print('%.2f s' % json.load(open('$dir/b.json'))['seconds'])")"
  echo "  APE before the outage: $(ape "$T" "$dir/b.tum" --to "$g0")"
  echo "  APE after the outage:  $(ape "$T" "$dir/b.tum" --from "$(python3 -c "print($g1+20)")")"
  echo "  inside the outage:     $(ape "$T" "$dir/b.tum" --from "$g0" --to "$g1")"
done
