#!/usr/bin/env bash
# Hybrid scaling of one step loop: dam_break_3d refined to ~300 k particles, 200 steps, on
#   1 rank × 1 thread, 1 rank × 2 threads, 2 in-process ranks × 1 thread, and
#   mpirun -np 2 × 1 thread (and -np 1 × 2 threads),
# then speed-ups against 1 × 1 from each run's summary.json. Not a test: timing on a shared
# machine is noisy, so run it on a quiet one and quote medians of repeats.
#
#   benches/scaling.sh [DX] [STEPS] [REPEATS]      (defaults a/44 = 0.003318 m: 314 k particles; 200 steps; 1 repeat)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
DX=${1:-0.00331818181818}
STEPS=${2:-200}
REPEATS=${3:-1}
OUT=${EISPH_BENCH_OUT:-target/bench-scaling}
mkdir -p "$OUT"

cargo build --release --quiet
CARGO_TARGET_DIR=target/mpi cargo build --release --quiet --features eisph/mpi,eisph/hwloc
PLAIN=target/release/eisph
MPI=target/mpi/release/eisph

SCENE=cases/.scaling-dam_break_3d.toml
trap 'rm -f "$SCENE"' EXIT
sed -e "s/^dx_m = .*/dx_m = $DX/" -e "s/^output_interval_s = .*/output_interval_s = 100.0/" \
    -e "s/^snapshots = .*/snapshots = false/" cases/dam_break_3d.toml > "$SCENE"
"$PLAIN" check "$SCENE" | grep -E "particles|memory"

MPIRUN=(mpirun --allow-run-as-root --oversubscribe --bind-to none)
run() {  # label command... (the run's --steps, --quiet and --out are appended)
    local label=$1; shift
    for r in $(seq "$REPEATS"); do
        "$@" --steps "$STEPS" --quiet --overwrite --out "$OUT/$label-$r" >/dev/null
        python3 -c "import json,sys; s=json.load(open('$OUT/$label-$r/summary.json')); print('%-22s %8.2f s  %d rank(s) x %d thread(s) %-10s %.3f us/particle/step' % ('$label', s['wall_time_s'], s['parallel']['ranks'], s['parallel']['threads_per_rank'], s['parallel']['backend'], s['us_per_particle_step']))"
    done
}
run 1x1 "$PLAIN" run "$SCENE" --ranks 1 --threads 1
run 1x2 "$PLAIN" run "$SCENE" --ranks 1 --threads 2
run 2x1-in-process "$PLAIN" run "$SCENE" --ranks 2 --threads 1
run 2x1-mpi "${MPIRUN[@]}" -np 2 "$MPI" run "$SCENE" --threads 1 --expect-ranks 2
run 1x2-mpi "${MPIRUN[@]}" -np 1 "$MPI" run "$SCENE" --threads 2 --expect-ranks 1

python3 - "$OUT" "$REPEATS" <<'PY'
import json, sys, statistics
out, n = sys.argv[1], int(sys.argv[2])
def med(label):
    return statistics.median(json.load(open(f"{out}/{label}-{r}/summary.json"))["wall_time_s"] for r in range(1, n + 1))
base = med("1x1")
print()
for label in ["1x2", "2x1-in-process", "2x1-mpi", "1x2-mpi"]:
    print(f"speed-up {label:16s} {base / med(label):5.2f}x")
print(f"2x1 MPI against 1x2 threads: {med('2x1-mpi') / med('1x2'):.2f} of the wall time")
PY
