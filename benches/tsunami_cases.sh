#!/usr/bin/env bash
# The tsunami cases end to end, with their figures: solitary run-up on the plane beach
# (non-breaking at the shipped d/dx = 20, ~5 min on 2 shared cores; breaking H/d = 0.3),
# the building flood (~8 min), and the piston's solitary wave (tests/wavemaker.rs checks it).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
out=${OUT:-target/tsunami}
mkdir -p "$out"
./target/release/eisph run cases/solitary_runup_2d.toml --out "$out/runup" --quiet --overwrite
python3 benches/tsunami_report.py runup "$out/runup"
sed 's/height_m = 0.0037/height_m = 0.06/' cases/solitary_runup_2d.toml > cases/.breaking.toml
trap 'rm -f cases/.breaking.toml' EXIT
./target/release/eisph run cases/.breaking.toml --out "$out/breaking" --quiet --overwrite
python3 - "$out/breaking" <<'PY'
import csv, sys
r = list(csv.DictReader(open(sys.argv[1] + "/gauges.csv")))
s = [float(x["shoreline_m"]) for x in r]
k = max(range(len(s)), key=lambda i: s[i])
print(f"breaking H/d = 0.3: R/d = {(s[k] - min(s[:k + 1])) / 19.85 / 0.2:.4f} at t = {float(r[k]['time_s']):.2f} s")
PY
./target/release/eisph run cases/building_flood_3d.toml --out "$out/building" --quiet --overwrite
python3 benches/tsunami_report.py building "$out/building"
