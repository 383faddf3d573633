#!/usr/bin/env bash
# Strong scaling of one step loop with `eisph scale`: dam_break_3d refined to dx = a/44 =
# 0.003318 m (300 k particles), ranks 1,2 × threads 1,2, in-process and under mpirun, the
# median of REPEATS runs of STEPS steps each; then the 1 → 2 core efficiencies (threads and
# ranks) and the cost model's errors on the runs it was not fitted to, from scale.csv, and
# its projection to the seed's run (projection.md); then weak studies from dx·2^(1/3)
# (~150 k particles per core) whose every run the strong study's model predicts
# (`--model-from`: fitted to none of them). Not a test: timing on a shared machine is
# noisy, so run it on a quiet one.
#
#   benches/scale.sh [STEPS] [REPEATS] [DX]      (defaults 100 steps, 3 repeats, a/44)
#
# Output: $EISPH_BENCH_OUT (default target/bench-scale)/{in-process,mpi}{,-weak}/ with scale.csv,
# scale.md, scaling.png, projection.md and the runs.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
STEPS=${1:-100}
REPEATS=${2:-3}
DX=${3:-0.00331818181818}
WEAK_DX=$(python3 -c "print($DX * 2 ** (1 / 3))")
OUT=${EISPH_BENCH_OUT:-target/bench-scale}
TARGET=${CARGO_TARGET_DIR:-target}
mkdir -p "$OUT"

CARGO_TARGET_DIR=$TARGET cargo build --release --quiet
CARGO_TARGET_DIR=$TARGET/mpi cargo build --release --quiet --features eisph/mpi,eisph/hwloc
PLAIN=$TARGET/release/eisph
MPI=$TARGET/mpi/release/eisph
SCENE=cases/dam_break_3d.toml

"$PLAIN" check "$SCENE" --dx "$DX" | grep -E "^particles"
COMMON=(scale "$SCENE" --dx "$DX" --ranks 1,2 --threads 1,2 --steps "$STEPS" --repeats "$REPEATS" --overwrite)
"$PLAIN" "${COMMON[@]}" --out "$OUT/in-process"
"$MPI" "${COMMON[@]}" --mpi --out "$OUT/mpi"
# weak: dx from WEAK_DX (~150 k particles on 1 core) scaled so each core keeps them, every
# run predicted by the strong study's model of the same backend (fitted to none of them)
"$PLAIN" "${COMMON[@]/$DX/$WEAK_DX}" --weak --model-from "$OUT/in-process" --out "$OUT/in-process-weak"
"$MPI" "${COMMON[@]/$DX/$WEAK_DX}" --weak --mpi --model-from "$OUT/mpi" --out "$OUT/mpi-weak"

python3 - "$OUT" <<'PY'
import csv, sys
out = sys.argv[1]
print()
for backend in ["in-process", "mpi", "in-process-weak", "mpi-weak"]:
    rows = {r["label"]: r for r in csv.DictReader(open(f"{out}/{backend}/scale.csv"))}
    for label, what in [("1x2", "threads"), ("2x1", "ranks")]:
        r = rows[label]
        print(f"{backend:10s} 1 -> 2 cores by {what:7s}: efficiency {100 * float(r['efficiency']):5.1f} %  "
              f"({float(r['s_per_step']) * 1e3:.1f} ms/step against {float(rows['1x1']['s_per_step']) * 1e3:.1f})")
    errors = [(r["label"], float(r["model_error"])) for r in rows.values() if r["fitted"] == "false"]
    print(f"{backend:10s} model errors on runs not fitted to: "
          + ", ".join(f"{l} {100 * e:+.1f} %" for l, e in errors))
PY
