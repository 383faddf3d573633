#!/usr/bin/env bash
# Containment of every impact case, counted from the snapshots (benches/count_walls.py):
# fluid centres behind a wall face and past a wall particle layer, fluid conserved, values
# finite. Each run's summary.json also has the run's own per-step count ("containment").
#
#   benches/walls.sh              all cases below (~45 min on 2 cores, most of it the 3-D peer case)
#   benches/walls.sh marrone-40   the named ones
#
#   dam_break_2d                  shipped (a/40, to 0.3 s)
#   marrone-40, marrone-80        cases/dam_break_2d_marrone at H/dx = 40 (shipped) and 80, to t √(g/H) = 7
#   dam_break_3d                  shipped (to 0.3 s)
#   peer_dam_break_2d             shipped (to 0.75 s)
#   peer_dam_break_3d             SPHERIC Test 2 at dx = 0.02, to t = 2 s (the case ships to 1 s)
#
# Set WALL=solved to run the same with the wall rows of [A12] instead of the extrapolated walls.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=${EISPH_BENCH_OUT:-target/bench-walls}
mkdir -p "$OUT"
cargo build --release --quiet
EISPH=target/release/eisph
PY=${EISPH_PYTHON:-target/pyenv/bin/python}

# scene NAME CASE [SED…]: the case edited, written to $OUT/NAME.toml with reference paths
# made absolute and the wall model of $WALL.
scene() {
    local name=$1 case=$2
    shift 2
    local edits=(-e "s|file = \"reference/|file = \"$PWD/cases/reference/|")
    if [[ -n ${WALL:-} ]]; then
        edits+=(-e "s/^solver = \"eisph\"/solver = \"eisph\"\nwall = \"$WALL\"/")
    fi
    sed "${edits[@]}" "$@" "cases/$case.toml" > "$OUT/$name.toml"
    echo "$OUT/$name.toml"
}

# job NAME CASE [eisph run options] -- [sed edits]
job() {
    local name=$1 case=$2
    shift 2
    local opts=() edits=()
    while [[ $# -gt 0 && $1 != -- ]]; do opts+=("$1"); shift; done
    [[ ${1:-} == -- ]] && shift
    edits=("$@")
    local file
    file=$(scene "$name" "$case" "${edits[@]}")
    rm -rf "${OUT:?}/$name"   # a run does not delete an earlier run's snapshots
    "$EISPH" run "$file" --out "$OUT/$name" --quiet "${opts[@]}" > "$OUT/$name.log" 2>&1 || {
        echo "$name: eisph run failed, see $OUT/$name.log"
        return 1
    }
    grep -h "warning" "$OUT/$name.log" || true
    grep -h "steps to t" "$OUT/$name.log" | sed "s/^/$name: /"
    "$PY" benches/count_walls.py "$file" "$OUT/$name" "$name" || STATUS=1
}

want() { [[ ${#SELECTED[@]} -eq 0 ]] || [[ " ${SELECTED[*]} " == *" $1 "* ]]; }
SELECTED=("$@")
STATUS=0
want dam_break_2d && job dam_break_2d dam_break_2d
want marrone-40 && job marrone-40 dam_break_2d_marrone
want marrone-80 && job marrone-80 dam_break_2d_marrone -- -e "s/^dx_m = .*/dx_m = 0.0075/" \
    -e "s/^max_m = \[3.21, 2.4\]/max_m = [3.2175, 2.4]/" -e "s/position_m = \[3.21,/position_m = [3.2175,/"
want dam_break_3d && job dam_break_3d dam_break_3d
want peer_dam_break_2d && job peer_dam_break_2d peer_dam_break_2d
want peer_dam_break_3d && job peer_dam_break_3d peer_dam_break_3d --end-time 2 -- -e "s/^output_interval_s = .*/output_interval_s = 0.1/"
exit $STATUS
