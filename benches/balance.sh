#!/usr/bin/env bash
# The load balancer against its alternatives (issue 10): dam_break_3d refined to ~314 k
# particles (a/44), STEPS steps, rebalancing every EVERY steps, on
#   mpirun -np 2 × 1 thread and 4 in-process ranks × 1 thread (4 columns),
# with balance = none / particle_count / cost_model / measured_time, and the heterogeneous
# case — rank 1 made 1.5× slower (--slow-rank 1:1.5) — under particle_count and
# measured_time on mpirun -np 2. Prints, per run: the imbalance of the measured busy times
# (mean and worst over windows, and worst after the first WARM windows), time per step
# and its spread over the windows after the warm-up. Not a test: timing on a shared
# machine is noisy; quote medians of repeats.
#
#   benches/balance.sh [DX] [STEPS] [EVERY] [WARM]   (defaults 0.00331818 m, 400, 25, 4)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
DX=${1:-0.00331818181818}
STEPS=${2:-400}
EVERY=${3:-25}
WARM=${4:-4}
OUT=${EISPH_BENCH_OUT:-target/bench-balance}
mkdir -p "$OUT"

cargo build --release --quiet
CARGO_TARGET_DIR=target/mpi cargo build --release --quiet --features eisph/mpi
PLAIN=target/release/eisph
MPI=target/mpi/release/eisph

SCENE=cases/.balance-dam_break_3d.toml
trap 'rm -f "$SCENE"' EXIT
sed -e "s/^dx_m = .*/dx_m = $DX/" -e "s/^output_interval_s = .*/output_interval_s = 100.0/" \
    -e "s/^snapshots = .*/snapshots = false/" cases/dam_break_3d.toml > "$SCENE"
"$PLAIN" check "$SCENE" | grep -E "particles"

MPIRUN=(mpirun --allow-run-as-root --oversubscribe --bind-to none)
run() {  # label command... (steps, rebalancing, --quiet and --out are appended)
    local label=$1; shift
    "$@" --steps "$STEPS" --rebalance-every "$EVERY" --quiet --overwrite --out "$OUT/$label" >/dev/null
    python3 benches/balance_report.py "$OUT/$label" "$label" "$WARM"
}
printf '%-28s %9s %9s %9s %11s %9s %6s\n' run "imb.mean" "imb.worst" "worst>warm" "ms/step" "spread" moves
for policy in none particle_count cost_model measured_time; do
    run "mpi2-$policy" "${MPIRUN[@]}" -np 2 "$MPI" run "$SCENE" --threads 1 --expect-ranks 2 --balance "$policy"
done
# the slab is 0.073 m deep: 8 cells across, too few to cut in y within a few per cent, so
# the 4 in-process ranks are 4 columns
SCENE4=cases/.balance4-dam_break_3d.toml
trap 'rm -f "$SCENE" "$SCENE4"' EXIT
{ cat "$SCENE"; printf '\n[parallel]\ncolumns = 4\n'; } > "$SCENE4"
for policy in none particle_count cost_model measured_time; do
    run "local4-$policy" "$PLAIN" run "$SCENE4" --ranks 4 --threads 1 --balance "$policy"
done
for policy in particle_count measured_time; do
    run "mpi2-slow-$policy" "${MPIRUN[@]}" -np 2 "$MPI" run "$SCENE" --threads 1 --expect-ranks 2 \
        --balance "$policy" --slow-rank 1:1.5
done
