#!/usr/bin/env bash
# SPHERIC Test 2 (cases/spheric_test2, Kleefsman et al. 2005) at the shipped resolution,
# dx = 0.02 m (85 400 fluid particles), to t = 2 s, and its gauges against the
# measurements: P1 onset, peak and RMS, and H1–H4 RMS (benches/spheric_test2_compare.py).
# Not a test (tests/spheric.rs checks dx = 0.04 m). Measured 2026-12-15 at dx = 0.02 m on
# 2 cores shared with other work (load 6–8): 7 886 steps, 2 303 s wall; P1 onset +0.022 s,
# P1 peak 35 962 Pa at 0.440 s against 11 239 Pa at 0.415 s, P1 RMS 1 863 Pa; RMS H1 0.021,
# H2 0.022, H3 0.096, H4 0.009 m; no fluid through a wall, 474 particles out over the walls.
#
#   benches/spheric_test2.sh [DX]        (default 0.02; OUT: target/bench-spheric-test2)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
DX=${1:-0.02}
OUT=${EISPH_SPHERIC_OUT:-target/bench-spheric-test2}/dx_$DX
mkdir -p "$OUT"
SCENE=$OUT/spheric_test2.toml
# the case with its dx replaced; its reference paths resolve against cases/
sed -e "s/^dx_m = .*/dx_m = $DX/" \
    -e "s|file = \"reference/|file = \"$PWD/cases/reference/|" cases/spheric_test2.toml > "$SCENE"
echo "load at start: $(cut -d' ' -f1-3 /proc/loadavg)"
cargo run --release -q -- check "$SCENE" | grep -E 'particles|time step'
cargo run --release -q -- run "$SCENE" --out "$OUT" --quiet --overwrite
echo "load at end: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 benches/spheric_test2_compare.py "$OUT/gauges.csv" cases/reference/spheric_test2_exp_data.dat \
    --summary "$OUT/summary.json"
