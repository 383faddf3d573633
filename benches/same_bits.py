#!/usr/bin/env python3
"""Compares the last snapshots of two runs bit for bit, particle by particle (by id).

    same_bits.py REF_OUT NEW_OUT [LABEL]     exit 1 when any field differs

With SAME_BITS_KINDS=fluid only fluid particles are compared (changes that leave every
fluid bit alone but change idle boundary particles, e.g. walls made lazily).
"""
import os
import sys

import snapshots  # benches/snapshots.py, the shared reader of the per-rank pieces
import numpy as np


def last(out):
    s = snapshots.read(snapshots.steps(out)[-1])
    data = {k: s[k] for k in ("id", "kind", "pos", "vel", "p", "rho", "parent")}
    if os.environ.get("SAME_BITS_KINDS") == "fluid":
        keep = data["kind"] == 0
        data = {k: v[keep] for k, v in data.items()}
    return int(s["attrs"]["step"]), data


ref_step, ref = last(sys.argv[1])
new_step, new = last(sys.argv[2])
label = sys.argv[3] if len(sys.argv) > 3 else sys.argv[2]
bad = [] if ref_step == new_step else [f"step {ref_step} vs {new_step}"]
for k in ref:
    a, b = ref[k], new[k]
    if a.shape != b.shape:
        bad.append(f"{k}: shape {a.shape} vs {b.shape}")
    elif a.dtype.kind == "f" and not np.array_equal(a.view(np.uint64), b.view(np.uint64)):
        bad.append(f"{k}: {int((a.view(np.uint64) != b.view(np.uint64)).sum())} values differ")
    elif a.dtype.kind != "f" and not np.array_equal(a, b):
        bad.append(f"{k}: differs")
print(f"{label}: step {new_step}, {len(new['id'])} particles: " + ("bitwise identical" if not bad else "DIFFERENT: " + "; ".join(bad)))
sys.exit(1 if bad else 0)
