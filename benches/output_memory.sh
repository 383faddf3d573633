#!/usr/bin/env bash
# Rank 0's memory with snapshots on, gathered (before) against per-rank pieces (after):
# a weak series of dam_break_3d under mpirun -np 1, 2, 4, dx scaled by NP^(-1/3) so that
# each rank holds about as many particles, a snapshot after every step. Rank 0's peak
# resident memory is summary.json's `peak_memory_bytes` (rank 0's VmHWM: under MPI each
# rank is its own process). Not a test: it prints a table.
#
#   benches/output_memory.sh [BEFORE_BINARY] [STEPS]
#
# BEFORE_BINARY (default /work/main/target/mpi/release/eisph) is an MPI build whose
# snapshots are gathered to rank 0 (`gather_particles`); the after binary is this tree's
# MPI build (target/mpi). Each binary also runs with snapshots off: what rank 0 costs
# without output. The setup builds the whole initial state on every rank, so that part
# grows with the total count either way; the snapshot writer's own share is the
# difference to it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
BEFORE=${1:-/work/main/target/mpi/release/eisph}
STEPS=${2:-8}
OUT=${EISPH_BENCH_OUT:-target/bench-output-memory}
mkdir -p "$OUT"

CARGO_TARGET_DIR=target/mpi cargo build --release --quiet --features eisph/mpi,eisph/hwloc
AFTER=target/mpi/release/eisph
MPIRUN=(mpirun --allow-run-as-root --oversubscribe --bind-to none)

trap 'rm -f cases/.output-memory-*-$$.toml' EXIT
scene() {  # NP SNAPSHOTS: the scene file of the series' member for NP ranks
    local dx path
    dx=$(python3 -c "print(0.0073 / $1 ** (1 / 3))")
    path=cases/.output-memory-$1-$2-$$.toml
    sed -e "s/^dx_m = .*/dx_m = $dx/" -e "s/^output_interval_s = .*/output_interval_s = 1.0e-6/" \
        -e "s/^snapshots = .*/snapshots = $2/" cases/dam_break_3d.toml > "$path"
    echo "$path"
}
run() {  # LABEL NP BINARY SNAPSHOTS
    local s
    s=$(scene "$2" "$4")
    rm -rf "${OUT:?}/$1-$2"   # (an older binary may lack --overwrite)
    "${MPIRUN[@]}" -np "$2" "$3" run "$s" --threads 1 --expect-ranks "$2" --steps "$STEPS" --quiet \
        --out "$OUT/$1-$2" > /dev/null 2> >(grep -v "onto the particle lattice" >&2)
}
for np in 1 2 4; do
    run before "$np" "$BEFORE" true
    run before-off "$np" "$BEFORE" false
    run after "$np" "$AFTER" true
    run after-off "$np" "$AFTER" false
done

python3 - "$OUT" <<'PY'
import json, os, sys
out = sys.argv[1]
def s(label, np):
    return json.load(open(os.path.join(out, f"{label}-{np}", "summary.json")))
mib = lambda b: b / 2**20
print("rank 0 peak resident memory [MiB] (summary.json peak_memory_bytes), a snapshot after every step")
print(f"{'ranks':>5} {'particles':>10} {'per rank':>9} {'snapshots':>9} | {'gathered':>9} {'off':>9} {'+output':>9} | "
      f"{'pieces':>9} {'off':>9} {'+output':>9}")
for np in (1, 2, 4):
    b, bo, a, ao = (s(label, np) for label in ("before", "before-off", "after", "after-off"))
    n = a["particles"]["total"]
    pb, pbo, pa, pao = (mib(x["peak_memory_bytes"]) for x in (b, bo, a, ao))
    print(f"{np:>5} {n:>10} {n // np:>9} {a['snapshots']:>9} | {pb:>9.1f} {pbo:>9.1f} {pb - pbo:>9.1f} | "
          f"{pa:>9.1f} {pao:>9.1f} {pa - pao:>9.1f}")
PY
