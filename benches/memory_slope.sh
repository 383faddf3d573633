#!/usr/bin/env bash
# Peak resident memory against the particle count on the 3-D peer case (SPHERIC Test 2,
# cases/peer_dam_break_3d.toml) at three resolutions, with snapshots off and with a
# snapshot every 5 steps: the least-squares line peak = fixed + slope × particles separates
# the process's fixed memory (executable, libraries, thread stacks, ~10 MiB) from what
# each particle costs, which is what a node of a large run pays (the seed's 100 M
# particles on 50 nodes: 2 M a node). summary.json's `peak_memory_bytes` is the run's
# VmHWM. Not a test: it prints a table.
#
#   benches/memory_slope.sh [STEPS] [THREADS]      (defaults 100 and 2; ~6 min on 2 cores)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
STEPS=${1:-100}
THREADS=${2:-2}
OUT=${EISPH_BENCH_OUT:-target/bench-memory-slope}
mkdir -p "$OUT"
cargo build --release --quiet
trap 'rm -f cases/.memory-slope-*-$$.toml' EXIT
for dx in 0.02 0.016 0.0133; do
    for snapshots in false true; do
        case=cases/.memory-slope-$dx-$snapshots-$$.toml
        # a snapshot every 5 steps of the case's first steps (Δt is 1 ms there)
        sed -e "s/^dx_m = .*/dx_m = $dx/" -e "s/^snapshots = .*/snapshots = $snapshots/" \
            -e "s/^output_interval_s = .*/output_interval_s = 0.005/" cases/peer_dam_break_3d.toml > "$case"
        ./target/release/eisph run "$case" --steps "$STEPS" --threads "$THREADS" --quiet --overwrite \
            --out "$OUT/$dx-$snapshots" > /dev/null
    done
done
python3 - "$OUT" <<'PY'
import json, os, sys
out = sys.argv[1]
print("| dx [m] | particles | peak, snapshots off [MiB] | B per particle | peak, a snapshot every 5 steps [MiB] | B per particle |")
print("|---|---|---|---|---|---|")
series = {False: [], True: []}
for dx in ("0.02", "0.016", "0.0133"):
    row = [dx]
    for snapshots in (False, True):
        s = json.load(open(os.path.join(out, f"{dx}-{str(snapshots).lower()}", "summary.json")))
        n, peak = s["particles"]["total"], s["peak_memory_bytes"]
        series[snapshots].append((n, peak))
        if not snapshots:
            row.append(str(n))
        row += [f"{peak / 2**20:.1f}", f"{peak / n:.0f}"]
    print("| " + " | ".join(row) + " |")
for snapshots, points in series.items():
    k = len(points)
    mx = sum(n for n, _ in points) / k
    my = sum(p for _, p in points) / k
    slope = sum((n - mx) * (p - my) for n, p in points) / sum((n - mx) ** 2 for n, _ in points)
    fixed = my - slope * mx
    label = "a snapshot every 5 steps" if snapshots else "snapshots off"
    print(f"{label}: peak = {fixed / 2**20:.1f} MiB + {slope:.0f} B × particles "
          f"(2 M particles a node: {(fixed + slope * 2e6) / 2e6:.0f} B per particle)")
PY
