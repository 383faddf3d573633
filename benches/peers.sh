#!/usr/bin/env bash
# eisph side by side with PySPH and SPlisHSPlasH on the peers' two dam breaks
# (../shared/peers/): cases/peer_dam_break_2d (column 1 × 2 m, tank 4 × 4 m, dx = 0.01 m)
# and cases/peer_dam_break_3d (SPHERIC Test 2, dx = 0.02 m). Not a test: timing on a shared
# machine is noisy, so quote the load (printed at the start and end) with the figures.
#
#   benches/peers.sh [THREADS...]            (default: 2, the whole 2-core machine)
#
# 1. Per step, for each thread count: ../shared/peers/bench.sh (PySPH WCSPH, SPlisHSPlasH
#    DFSPH and WCSPH, 2-D and 3-D, short runs without output), then eisph on the 2-D case to
#    t = 0.15 s (as PySPH and SPlisHSPlasH WCSPH) and on the 3-D case for STEPS_3D steps at
#    h/dx = 1.4 (the shipped case) and 1.3 (the per-step goal), K = 1, snapshots off.
# 2. Time to solution, on the last thread count: every code with output to T2D (2-D: front
#    against Martin & Moyce 1952) and T3D (3-D: front arrival at the obstacle and P1 against
#    the SPHERIC Test 2 measurements). The issue allows a shortened simulated time: T3D =
#    0.6 s covers the surge's impact on the obstacle (t ≈ 0.4 s) and the start of the
#    pressure plateau, not the 6 s of the experiment. SPlisHSPlasH's DFSPH writes no
#    pressure (front only); PySPH's 3-D run (~30 min to 0.6 s on 2 cores) only with
#    PYSPH_3D=1, else its time to solution is estimated from its timing run.
# 3. benches/peers_compare.py prints both tables and the eisph/peer ratios.
#
# About 30–35 minutes on 2 cores with the defaults, after the peers' one-time setup (~5 min).
# Environment: PEERS_HOME (default ~/.cache/eisph-peers; ../shared/peers/setup.sh runs when it
# holds no venv), EISPH_PEERS_OUT (default target/bench-peers), T2D (0.75), T3D (0.6),
# STEPS_3D (300), PYSPH_3D (0), BENCH (1; 0 reuses the last bench.sh results),
# ACCURACY (1; 0 skips step 2).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$PWD
PEERS=$(readlink -f "$ROOT/../shared/peers")
export PEERS_HOME=${PEERS_HOME:-$HOME/.cache/eisph-peers}
V=$PEERS_HOME/venv/bin
OUT=$(mkdir -p "${EISPH_PEERS_OUT:-target/bench-peers}" && readlink -f "${EISPH_PEERS_OUT:-target/bench-peers}")
THREADS=("${@:-2}")
LAST=${THREADS[${#THREADS[@]}-1]}
T2D=${T2D:-0.75}
T3D=${T3D:-0.6}
STEPS_3D=${STEPS_3D:-300}
PYSPH_3D=${PYSPH_3D:-0}
BENCH=${BENCH:-1}
ACCURACY=${ACCURACY:-1}
EISPH=$OUT/eisph   # a copy: other builds may replace target/release/eisph during the runs

echo "== $(date -u +%FT%TZ) $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); threads ${THREADS[*]}; output in $OUT"
cargo build --release --quiet
cp target/release/eisph "$EISPH"
[ -x "$V/splash" ] && "$V/python" -c "import pysph" 2>/dev/null || bash "$PEERS/setup.sh"

# Timing copies of the cases: references by absolute path, snapshots off, h/dx as asked.
mkdir -p "$OUT/scenes"
scene() {  # case h_over_dx -> path of the copy
    local s=$OUT/scenes/$1_h$2.toml
    sed -e "s|file = \"reference/|file = \"$ROOT/cases/reference/|" -e "s/^snapshots = .*/snapshots = false/" \
        -e "s/^h_over_dx = .*/h_over_dx = $2/" "cases/$1.toml" >"$s"
    echo "$s"
}
S2=$(scene peer_dam_break_2d 1.4)
S3=$(scene peer_dam_break_3d 1.4)
S3_13=$(scene peer_dam_break_3d 1.3)
run_eisph() {  # label threads scene options...
    local label=$1 nt=$2 s=$3; shift 3
    echo "-- eisph $label, $nt thread(s), load $(cut -d' ' -f1 /proc/loadavg)"
    mkdir -p "$OUT/$label"
    /usr/bin/time -v -o "$OUT/$label.time" "$EISPH" run "$s" --threads "$nt" --ranks 1 --quiet --overwrite --out "$OUT/$label" "$@" |
        tail -n 1
}

# 1. per step
if [ "$BENCH" = 1 ]; then
    echo "== peers: $PEERS/bench.sh ${THREADS[*]}, load $(cut -d' ' -f1 /proc/loadavg)"
    bash "$PEERS/bench.sh" "${THREADS[@]}"
    echo "   done, load $(cut -d' ' -f1 /proc/loadavg)"
fi
cp "$PEERS_HOME/bench/results.csv" "$OUT/peers_bench.csv"
mkdir -p "$OUT/peers_bench" && cp "$PEERS_HOME"/bench/*.time "$OUT/peers_bench/" 2>/dev/null || true
for nt in "${THREADS[@]}"; do
    run_eisph "step/eisph_2d_t$nt" "$nt" "$S2" --end-time 0.15
    run_eisph "step/eisph_3d_h1.4_t$nt" "$nt" "$S3" --steps "$STEPS_3D"
    run_eisph "step/eisph_3d_h1.3_t$nt" "$nt" "$S3_13" --steps "$STEPS_3D"
done

# 2. time to solution
if [ "$ACCURACY" = 1 ]; then
    T=$OUT/tts
    mkdir -p "$T/scenes"
    export LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0   # see ../shared/peers/README.md
    peer() {  # name command... (in $T, OMP_NUM_THREADS=$LAST, log and /usr/bin/time beside)
        local name=$1; shift
        echo "-- $name, $LAST thread(s), load $(cut -d' ' -f1 /proc/loadavg)"
        rm -rf "${T:?}/$name"
        (cd "$T" && OMP_NUM_THREADS=$LAST /usr/bin/time -v -o "$T/$name.time" "$@" >"$T/$name.log" 2>&1) ||
            echo "   $name failed, see $T/$name.log"
    }
    for s in "dfsph_2d 0.01 4 2" "wcsph_2d 0.01 0 0" "dfsph_3d 0.02 4 2" "wcsph_3d 0.02 0 0"; do
        set -- $s
        "$V/python" "$PEERS/make_scenes.py" "$T/scenes/$1" "$2" "$3" "$4" 1 >/dev/null
    done
    splash_frames() { ls -d "$T/$1"/vtk 2>/dev/null || echo "$T/$1"; }

    run_eisph tts/eisph_2d "$LAST" "$S2" --end-time "$T2D"
    peer pysph_2d "$V/python" "$PEERS/db2d.py" --openmp --dx 0.01 --tf "$T2D" --pfreq 80 -d "$T/pysph_2d"
    "$V/python" "$PEERS/extract.py" "$T/pysph_2d" >"$T/pysph_2d.series" 2>/dev/null || true
    for m in dfsph wcsph; do
        peer "splash_2d_$m" "$V/splash" --no-gui --no-initial-pause --stopAt "$T2D" --output-dir "$T/splash_2d_$m" \
            "$T/scenes/${m}_2d/dambreak2d.json"
        "$V/python" "$PEERS/front.py" "$(splash_frames "splash_2d_$m")" 50 --a 1 >"$T/splash_2d_$m.series" || true
    done

    run_eisph tts/eisph_3d "$LAST" "$S3" --end-time "$T3D"
    for m in dfsph wcsph; do
        peer "splash_3d_$m" "$V/splash" --no-gui --no-initial-pause --stopAt "$T3D" --output-dir "$T/splash_3d_$m" \
            "$T/scenes/${m}_3d/dambreak3d.json"
        # SPlisHSPlasH is y-up: P1 on the obstacle's upstream face at x = 2.42, 0.021 m up, centred in z
        "$V/python" "$PEERS/front.py" "$(splash_frames "splash_3d_$m")" 50 --probe 2.42,0.021,0.5 \
            >"$T/splash_3d_$m.series" || true
    done
    if [ "$PYSPH_3D" = 1 ]; then
        # output about every 0.01 s (Δt ≈ 1.5e-4 s); PySPH centres the tank's width on y = 0
        peer pysph_3d "$V/pysph" run dam_break_3d --openmp --dx 0.02 --tf "$T3D" --pfreq 67 -d "$T/pysph_3d"
        "$V/python" benches/peers_compare.py --pysph-probe "$T/pysph_3d" 2.42 0.0 0.021 >"$T/pysph_3d.series" || true
    fi
fi

echo "== $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
"$V/python" benches/peers_compare.py "$OUT" --threads "${THREADS[@]}" --t2d "$T2D" --t3d "$T3D"
