#!/usr/bin/env bash
# Lazy against eager walls (DESIGN §7): peak wall + dummy particles, peak resident memory
# and µs per fluid particle-step from each run's summary.json, on
#   - peer_dam_break_3d (SPHERIC Test 2, 82 k fluid): STEPS steps (default 400), REPEAT
#     (default 3) alternating pairs, the median of each;
#   - site_flood_3d to its end (END, default the scene's 40 s): the water in every room of
#     both buildings per snapshot (benches/site_report.py: the closed room must stay dry).
#
#   benches/lazy_walls.sh            RUNS="peer site" picks which
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PY=${EISPH_PYTHON:-target/pyenv/bin/python}
OUT=target/lazy-walls
STEPS=${STEPS:-400}
REPEAT=${REPEAT:-3}
RUNS=${RUNS:-peer site}
mkdir -p "$OUT"
cargo build --release --quiet
bin=target/release/eisph

# the case with `walls = MODE` in [simulation]
variant() {
    local case=$1 mode=$2 file=$OUT/$1-$2.toml
    sed -e '/^walls = /d' -e "s/^\[simulation\]$/[simulation]\nwalls = \"$mode\"/" "cases/$case.toml" \
        | sed -e "s#\"site/#\"$PWD/cases/site/#g" -e "s#\"reference/#\"$PWD/cases/reference/#g" > "$file"
    echo "$file"
}

figures() { # summary.json → mode, peak walls, peak RSS MiB, µs per fluid particle-step
    "$PY" - "$1" <<'PY'
import json, sys
s = json.load(open(sys.argv[1] + "/summary.json"))
w = s["walls"]
print(f"{w['mode']:>5}  {w['peak']:>8}  {s['peak_memory_bytes'] / 2**20:8.1f}  {s['us_per_fluid_particle_step']:7.3f}")
PY
}

if [[ " $RUNS " == *" peer "* ]]; then
    echo "peer_dam_break_3d, $STEPS steps, $REPEAT pairs:  mode  peak walls  RSS MiB  µs/fluid-step"
    for i in $(seq "$REPEAT"); do
        for mode in eager lazy; do
            scene=$(variant peer_dam_break_3d "$mode")
            "$bin" run "$scene" --steps "$STEPS" --out "$OUT/peer-$mode-$i" --quiet --overwrite > /dev/null
            figures "$OUT/peer-$mode-$i"
        done
    done | tee "$OUT/peer.txt"
    "$PY" - "$OUT/peer.txt" <<'PY'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1])]
for mode in ("eager", "lazy"):
    us = [float(r[3]) for r in rows if r[0] == mode]
    print(f"median {mode}: {statistics.median(us):.3f} µs per fluid particle-step over {len(us)} runs")
e = statistics.median(float(r[3]) for r in rows if r[0] == "eager")
l = statistics.median(float(r[3]) for r in rows if r[0] == "lazy")
print(f"lazy/eager: {l / e:.3f}")
PY
fi

status=0
if [[ " $RUNS " == *" site "* ]]; then
    for mode in lazy eager; do
        scene=$(variant site_flood_3d "$mode")
        extra=()
        [[ -n ${END:-} ]] && extra=(--end-time "$END")
        "$bin" run "$scene" --out "$OUT/site-$mode" --quiet --overwrite "${extra[@]}" > /dev/null
        echo "site_flood_3d, walls = $mode:"
        "$PY" benches/site_report.py "$OUT/site-$mode" || { echo "site_flood_3d ($mode): FAILED the room checks"; status=1; }
    done
fi
exit $status
