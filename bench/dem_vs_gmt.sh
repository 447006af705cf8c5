#!/usr/bin/env bash
# DEM accuracy against GMT (issue 6): the same georeferenced soundings gridded by Strata (TSDF
# ingest + strata export dem) and by GMT (blockmedian + surface, the hydrographers' tool) on
# the COG's exact grid, both against the simulator's true terrain on the same cells.
#   bench/dem_vs_gmt.sh [SCENARIO] [BUILD_DIR]      (default: bejanca build/release)
# 1. strata simulate; 2. strata ingest with the TRUE poses into a fresh store, strata export
# dem (both timed); 3. strata export soundings: the soundings ingest integrates (same scan
# preparation, true poses) in the COG's CRS and datum; 4. gmt blockmedian | surface on the
# COG's cells (nodes at their centres, see below), masked to the cells holding at least one
# sounding (grdmask -S0 of the block medians: surface interpolates everywhere); 5. strata
# eval dem: both grids against the truth on the cells both have and the truth covers: RMS,
# p95, max of |error|; a table and a JSON line.
# Installs Debian's gmt (4 packages) if missing; CI does not. Env: GMT_SURFACE_OPTS (default
# "-T0.25"), SIM_ARGS (more strata simulate options, e.g. --noiseless), DEM_BENCH_DIR (keep
# the files there instead of a temporary directory).
set -euo pipefail
scenario=${1:-bejanca}
build=${2:-build/release}
S="$(realpath "$build/apps/strata")"
surface_opts=${GMT_SURFACE_OPTS:--T0.25}
if [[ -n ${DEM_BENCH_DIR:-} ]]; then
  dir=$DEM_BENCH_DIR
  mkdir -p "$dir"
else
  dir=$(mktemp -d)
  trap 'rm -rf "$dir"' EXIT
fi

if ! command -v gmt >/dev/null; then
  sudo=""
  [[ $(id -u) -eq 0 ]] || sudo=sudo
  echo "installing Debian's gmt (apt-get install --no-install-recommends gmt)" >&2
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get install -y --no-install-recommends gmt >&2 ||
    { $sudo apt-get update >&2 && $sudo apt-get install -y --no-install-recommends gmt >&2; }
fi

now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }

echo "== $scenario: simulate" >&2
t=$(now)
# shellcheck disable=SC2086
"$S" simulate --scenario "$scenario" ${SIM_ARGS:-} --out "$dir/sim" >/dev/null
t_sim=$(elapsed "$t")
log="$dir/sim/survey.slog"
truth="$dir/sim/truth"
rm -rf "$dir/store"

echo "== strata ingest (true poses) + export dem" >&2
t=$(now)
"$S" ingest "$log" --store "$dir/store" --poses "$truth/trajectory.tum" >"$dir/ingest.txt"
t_ingest=$(elapsed "$t")
t=$(now)
"$S" export dem --store "$dir/store" --out "$dir/strata.tif" >"$dir/export.txt"
t_export=$(elapsed "$t")

echo "== strata export soundings" >&2
t=$(now)
"$S" export soundings "$log" --poses "$truth/trajectory.tum" --format bin \
  --out "$dir/soundings.bin" >"$dir/soundings.txt"
t_soundings=$(elapsed "$t")
soundings=$(awk '{ print $1; exit }' "$dir/soundings.txt")
kept=$(sed -n 's/.* beams: \([0-9]*\) kept.*/\1/p' "$dir/ingest.txt")
[[ $soundings == "$kept" ]] || {
  echo "soundings ($soundings) differ from the points ingest kept ($kept)" >&2
  exit 1
}

# The COG's grid as GMT sees it: name w e s n z0 z1 dx dy nx ny registration (1 = pixel).
read -r w e s n dx nx ny reg < <(gmt grdinfo -C "$dir/strata.tif" |
  awk '{ printf "%.6f %.6f %.6f %.6f %.6f %d %d %d\n", $2, $3, $4, $5, $8, $10, $11, $12 }')
cell=$(awk -v d="$dx" 'BEGIN { printf "%.6g", d }')
if [[ $reg != 1 ]]; then  # read as gridline nodes at the cell centres: the cell edges
  read -r w e s n < <(awk -v w="$w" -v e="$e" -v s="$s" -v n="$n" -v c="$cell" \
    'BEGIN { printf "%.6f %.6f %.6f %.6f\n", w - c / 2, e + c / 2, s - c / 2, n + c / 2 }')
fi
# GMT works in metres from the grid's SW corner, on gridline nodes at the COG's cell centres
# (the same cells). Why not UTM and -r (GMT 6.4): at UTM northings surface's output comes
# out one row (0.1 m) north of its input, and with -r its automatic enlargement of the
# region to good dimensions (odd cell counts split in halves) moves its lattice half a cell,
# so that a quarter of the block medians are "unusable"; -r -Qr keeps the lattice but the
# dimensions may be mutually prime ("convergence very unlikely"). BENCHMARKS.md has the
# figures. The result is relabelled to the COG's region at the end (grdedit: the rows stay).
R="-R$(awk -v c="$cell" -v nx="$nx" -v ny="$ny" \
  'BEGIN { printf "%.6f/%.6f/%.6f/%.6f", c / 2, (nx - 0.5) * c, c / 2, (ny - 0.5) * c }')"
R_utm="-R$(awk -v w="$w" -v s="$s" -v c="$cell" -v nx="$nx" -v ny="$ny" \
  'BEGIN { printf "%.6f/%.6f/%.6f/%.6f", w + c / 2, w + (nx - 0.5) * c, s + c / 2, s + (ny - 0.5) * c }')"
local_xy="-i$(awk -v w="$w" -v s="$s" 'BEGIN { printf "0+o%.6f,1+o%.6f,2", -w, -s }')"

echo "== gmt blockmedian + surface ($nx x $ny cells of $cell m, $surface_opts)" >&2
cd "$dir"  # gmt.history
t=$(now)
gmt blockmedian soundings.bin -bi3d "$local_xy" -bo3d "$R" -I"$cell" >blockmedian.bin
t_block=$(elapsed "$t")
t=$(now)
# shellcheck disable=SC2086
gmt surface blockmedian.bin -bi3d "$R" -I"$cell" $surface_opts -Gsurface.nc 2>surface.log
t_surface=$(elapsed "$t")
grep -i warning surface.log >&2 || true
t=$(now)
gmt grdmask blockmedian.bin -bi3d "$R" -I"$cell" -S0 -NNaN/1/1 -Gmask.nc
gmt grdmath surface.nc mask.nc MUL = gmt_local.nc
gmt grdedit gmt_local.nc "$R_utm"
gmt grdconvert gmt_local.nc gmt.tif=gd:GTiff
t_mask=$(elapsed "$t")
blocks=$(gmt gmtinfo blockmedian.bin -bi3d | sed -n 's/.*N = \([0-9]*\).*/\1/p')
cd - >/dev/null

echo "== strata eval dem" >&2
"$S" eval dem "$dir/strata.tif" "$dir/gmt.tif" --truth "$truth" --json >"$dir/eval.json"

python3 - "$dir/eval.json" <<PY
import json, sys
j = json.load(open(sys.argv[1]))
strata, gmt = j["dems"]
t = {"simulate_s": $t_sim, "strata_ingest_s": $t_ingest, "strata_export_dem_s": $t_export,
     "strata_s": round($t_ingest + $t_export, 1), "export_soundings_s": $t_soundings,
     "gmt_blockmedian_s": $t_block, "gmt_surface_s": $t_surface, "gmt_mask_s": $t_mask,
     "gmt_s": round($t_block + $t_surface, 1)}
print("scenario $scenario: %d soundings (%d blocks of $cell m), %d x %d cells in %s" %
      ($soundings, $blocks, j["width"], j["height"], j["crs"]))
print("compared on %d cells both grids have and the truth covers (GMT masked to cells with a sounding)"
      % j["compared_cells"])
print("| grid | cells with a value | RMS | p95 abs | max abs | mean (bias) | over 0.5 m | time |")
print("|---|---|---|---|---|---|---|---|")
rows = [("Strata (ingest + export dem)", strata, "%.1f s + %.1f s" % (t["strata_ingest_s"], t["strata_export_dem_s"])),
        ("GMT (blockmedian + surface $surface_opts)", gmt, "%.1f s + %.1f s" % (t["gmt_blockmedian_s"], t["gmt_surface_s"]))]
for name, d, time in rows:
    print("| %s | %d | %.3f m | %.3f m | %.2f m | %+.3f m | %d | %s |" % (name, d["valid_cells"],
          d["rms_m"], d["p95_abs_m"], d["max_abs_m"], d["mean_m"], d["over_0_5_m"], time))
print("exporting the soundings: %.1f s; simulation: %.1f s" % (t["export_soundings_s"], t["simulate_s"]))
summary = {"scenario": "$scenario", "soundings": $soundings, "blocks": $blocks,
           "gmt_surface_opts": "$surface_opts", "gmt_mask": "grdmask -S0 of the block medians",
           "cell_m": j["cell_m"], "crs": j["crs"], "compared_cells": j["compared_cells"],
           "strata": strata, "gmt": gmt, "times": t}
print(json.dumps(summary))
PY
