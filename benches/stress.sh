#!/usr/bin/env bash
# Stability stress runs, the long versions of tests/stress.rs (`eisph stress`, src/stress.rs).
# Prints one line per run and one per Δt search; each job's stress.csv and dt_search.csv are
# in $OUT/<job>/. Two queues of one-thread jobs run side by side (~7 min on 2 cores).
#
#   benches/stress.sh
#
# still water (hydrostatic_2d, H = 0.9 m; C = Δt √(2 g H)/dx):
#   long-0.02-C0.053   dx 0.02, Δt 2.5e-4 s (the case shipped before these runs): 50 000 steps
#   long-0.02-C0.026   dx 0.02, Δt 1.25e-4 s: 50 000 steps
#   long-0.05-C0.026   dx 0.05, Δt 3.125e-4 s: 50 000 steps (tests/stress.rs runs 20 000)
#   long-0.05-C0.053   dx 0.05, Δt 6.25e-4 s: 50 000 steps
#   alpha-0.05         dx 0.05, C = 0.026, 20 000 steps: α = 0 … 0.1
#   sweeps-0.05        dx 0.05, C = 0.026, 20 000 steps: K = 1, 2, 4, 8
#   still-dt-0.05      dx 0.05, to 12.5 s: largest fixed Δt keeping KE/(M g H) ≤ 1e-4
# dam break (dam_break_2d, shipped a/40, to 0.3 s):
#   dam-alpha          largest stable fixed Δt in [2e-4, 8e-3] for α = 0 … 0.1 (the case's
#                      sweeps, chosen per step: τ = 1e-2, cap 32; stable to 2.7e-3 at α = 2e-5)
#   dam-sweeps         the same for fixed K = 1, 2, 4, 8 (α = 2e-5)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=${EISPH_BENCH_OUT:-target/bench-stress}
mkdir -p "$OUT"
cargo build --release --quiet
EISPH=target/release/eisph

# scene NAME CASE DX [DT]: the case with dx (and a fixed Δt) replaced, written to
# $OUT/NAME.toml with reference paths made absolute.
scene() {
    local name=$1 case=$2 dx=$3 dt=${4:-}
    local edits=(-e "s/^dx_m = .*/dx_m = $dx/" -e "s|file = \"reference/|file = \"$PWD/cases/reference/|")
    if [ -n "$dt" ]; then edits+=(-e "s/^dt_s = .*/dt_s = $dt/"); fi
    sed "${edits[@]}" "cases/$case.toml" > "$OUT/$name.toml"
    echo "$OUT/$name.toml"
}

# job NAME SCENE OPTIONS...: one `eisph stress` invocation, its command and lines.
job() {
    local name=$1 scene=$2; shift 2
    local start=$SECONDS
    echo "== $name: eisph stress $scene $* --threads 1"
    "$EISPH" stress "$scene" "$@" --threads 1 --out "$OUT/$name" | grep -v '^stress.csv in'
    echo "   ($((SECONDS - start)) s wall)"
}

H002=$(scene hydro-0.02-C0.053 hydrostatic_2d 0.02 2.5e-4)
H002S=$(scene hydro-0.02-C0.026 hydrostatic_2d 0.02 1.25e-4)
H005=$(scene hydro-0.05-C0.053 hydrostatic_2d 0.05 6.25e-4)
H005S=$(scene hydro-0.05-C0.026 hydrostatic_2d 0.05 3.125e-4)
DAM=$(scene dam-a40 dam_break_2d 0.00365)

queue1() {
    job long-0.02-C0.053 "$H002" --steps 50000
    job long-0.02-C0.026 "$H002S" --steps 50000
    job dam-alpha "$DAM" --dt-search 2e-4,8e-3 --bisections 6 --alpha 0,2e-5,1e-3,1e-2,0.1
}

queue2() {
    job long-0.05-C0.026 "$H005S" --steps 50000
    job long-0.05-C0.053 "$H005" --steps 50000
    job alpha-0.05 "$H005S" --steps 20000 --alpha 0,1e-5,2e-5,1e-4,1e-3,1e-2,0.1
    job sweeps-0.05 "$H005S" --steps 20000 --sweeps 1,2,4,8
    job still-dt-0.05 "$H005" --end-time 12.5 --max-ke 1e-4 --dt-search 2e-4,8e-4 --bisections 5
    job dam-sweeps "$DAM" --dt-search 2e-4,2e-3 --bisections 6 --sweeps 1,2,4,8
}

start=$SECONDS
queue1 > "$OUT/queue1.log" 2>&1 &
q1=$!
queue2 > "$OUT/queue2.log" 2>&1 &
q2=$!
status=0
wait "$q1" || status=$?
wait "$q2" || status=$?
cat "$OUT/queue1.log" "$OUT/queue2.log"
echo "all in $((SECONDS - start)) s wall; tables in $OUT/*/stress.csv, dt_search.csv"
exit "$status"
