#!/usr/bin/env bash
# The behaviour fingerprint of a `strata` binary, for changes that must not change behaviour
# (issue 28): the same fingerprint before and after means the same maps, products and numbers.
#   bench/behaviour.sh STRATA OUT.txt [WORKDIR]
# On `bejanca` and `excavation --base bejanca` (the demo's flow): per version of the store the
# delta hash, tiles hash and counts; the dig's cut and fill; the soundings export's SHA-256; a `--register` ingest's
# delta hashes; `strata localize` + `eval ape`, `slam` + `eval ape`, `eval consistency` and
# `eval dem` numbers. Compare two fingerprints with `diff`. Takes about 4 minutes on 2 cores.
set -euo pipefail
strata=$(realpath "$1")
out=$(realpath -m "$2")
work=${3:-$(mktemp -d)}
mkdir -p "$work"
cd "$work"
q() { "$strata" "$@" >/dev/null 2>&1; }
sql() { sqlite3 "$1/store.sqlite" \
  "SELECT id, parent, delta_hash, tiles_hash, pings, points, rejected, leaves, bbox FROM versions ORDER BY id"; }
{
  [ -f bej/survey.slog ] || q simulate --scenario bejanca --out bej
  [ -f dig/survey_2.slog ] || q simulate --scenario excavation --base bej --out dig
  echo "== logs"; sha256sum bej/survey.slog dig/survey_1.slog dig/survey_2.slog
  rm -rf store reg
  q ingest bej/survey.slog --store store --version-every 300
  q export dem --store store --out site.tif
  q ingest dig/survey_1.slog --store store
  mkdir reg && sqlite3 store/store.sqlite ".backup reg/store.sqlite" && cp store/site.key reg/
  q ingest dig/survey_2.slog --store store
  echo "== store: id parent delta_hash tiles_hash pings points rejected leaves bbox"; sql store
  q verify --store store && echo "verify: ok"
  echo "== diff 6 -> 7 (the dig)"; "$strata" diff --store store --from 6 --to 7
  echo "== tiles rows"; sqlite3 store/store.sqlite \
    "SELECT layer, count(*), sum(length(data)) FROM tiles GROUP BY layer ORDER BY layer"
  echo "== localize + eval ape"
  q localize bej/survey.slog --out loc.tum
  sha256sum loc.tum | cut -d' ' -f1
  "$strata" eval ape --ref bej/truth/trajectory.tum --est loc.tum --json
  echo
  echo "== soundings"
  q export soundings bej/survey.slog --poses loc.tum --out soundings.xyz
  sha256sum soundings.xyz | cut -d' ' -f1
  echo "== slam + eval ape"
  q slam bej/survey.slog --poses loc.tum --out slam.tum --report slam.json
  sha256sum slam.tum | cut -d' ' -f1
  "$strata" eval ape --ref bej/truth/trajectory.tum --est slam.tum --json
  echo
  echo "== eval consistency"
  "$strata" eval consistency bej/survey.slog --poses loc.tum --json; echo
  echo "== eval dem"
  "$strata" eval dem site.tif --truth bej/truth --json; echo
  echo "== ingest --register: id delta_hash tiles_hash"
  q localize dig/survey_2.slog --out loc2.tum
  q ingest dig/survey_2.slog --store reg --poses loc2.tum --register --registered-poses reg.tum
  sqlite3 reg/store.sqlite "SELECT id, delta_hash, tiles_hash, points FROM versions ORDER BY id DESC LIMIT 1"
  sha256sum reg.tum | cut -d' ' -f1
} > "$out"
echo "fingerprint: $out"
