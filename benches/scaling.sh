#!/usr/bin/env bash
# Kept for the old name and argument order: the scaling benchmark is benches/scale.sh
# (`eisph scale`, in-process and MPI, with the cost model and its projection).
#
#   benches/scaling.sh [DX] [STEPS] [REPEATS]   =   benches/scale.sh STEPS REPEATS DX
exec "$(dirname "${BASH_SOURCE[0]}")/scale.sh" "${2:-100}" "${3:-3}" "${1:-0.00331818181818}"
