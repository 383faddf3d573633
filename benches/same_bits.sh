#!/usr/bin/env bash
# Behaviour preserved: every shipped case's final snapshot after STEPS steps (default 200)
# is bitwise identical between a reference commit and the working tree. Builds the
# reference in a git worktree under target/same-bits/ (its own target folder), runs both
# binaries on cases/*.toml with the same options, and compares pos, vel, p, rho and kind
# by particle id (benches/same_bits.py).
#
#   benches/same_bits.sh REF [STEPS] [eisph run options…]   e.g. benches/same_bits.sh HEAD~3 200 --ranks 2
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
REF=${1:?usage: benches/same_bits.sh REF [STEPS] [run options]}
STEPS=${2:-200}
shift $(( $# >= 2 ? 2 : 1 ))
OUT=target/same-bits
PY=${EISPH_PYTHON:-target/pyenv/bin/python}
mkdir -p "$OUT"
rev=$(git rev-parse --short "$REF")
tree=$OUT/ref-$rev
if [[ ! -d $tree ]]; then
    git worktree add --detach "$tree" "$rev" >/dev/null
fi
(cd "$tree" && cargo build --release --quiet)
cargo build --release --quiet
status=0
for case in cases/*.toml; do
    name=$(basename "$case" .toml)
    for side in ref new; do
        bin=target/release/eisph
        [[ $side == ref ]] && bin=$tree/target/release/eisph
        rm -rf "$OUT/$name-$side"
        "$bin" run "$case" --steps "$STEPS" --out "$OUT/$name-$side" --quiet "$@" > "$OUT/$name-$side.log" 2>&1
    done
    "$PY" benches/same_bits.py "$OUT/$name-ref" "$OUT/$name-new" "$name" || status=1
done
exit $status
