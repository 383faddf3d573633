#!/usr/bin/env python3
"""Reads a run's snapshots: the one reader the bench scripts share (src/output/mod.rs
describes the layout).

A run's output folder OUT holds, per snapshot, the folder OUT/snapshots/eisph_<step>/
with one HDF5 piece per rank that held particles, rank-<r>.h5, each the rank's owned
particles in id order. Merged and sorted by id the pieces of a step are the snapshot,
the same for any number of ranks.

    import snapshots
    for step in snapshots.steps(OUT):          # step folders, in step order
        s = snapshots.read(step)               # dict: datasets merged by id, "attrs"
        fluid = s["kind"] == 0
        x = s["pos"][fluid]; t = s["attrs"]["time"]

    snapshots.py OUT     prints each step's time, pieces and particles

Needs h5py and numpy (scripts/test puts them in target/pyenv).
"""
import os
import sys

import h5py
import numpy as np


def steps(out):
    """The snapshot folders of the run in OUT, in step order."""
    folder = os.path.join(out, "snapshots")
    return [os.path.join(folder, d) for d in sorted(os.listdir(folder)) if os.path.isdir(os.path.join(folder, d))]


def pieces(step):
    """The piece files of a snapshot folder, in rank order."""
    return [os.path.join(step, f) for f in sorted(os.listdir(step)) if f.endswith(".h5")]


def read(step, fields=None):
    """The snapshot in folder STEP: every dataset (or those of FIELDS, with "id") of its
    pieces concatenated and sorted by id, and "attrs", the root attributes the pieces
    share (time, step, dx, h, ranks; not rank), and "pieces", how many were read. Fails on
    an id in two pieces or pieces whose attributes disagree."""
    parts, attrs = {}, None
    files = pieces(step)
    for name in files:
        with h5py.File(name, "r") as f:
            a = {k: v.item() if hasattr(v, "item") else v for k, v in f.attrs.items() if k != "rank"}
            if attrs is None:
                attrs = a
            elif a != attrs:
                raise ValueError(f"{name}: attributes {a} differ from the other pieces' {attrs}")
            keys = [k for k, v in f.items() if isinstance(v, h5py.Dataset)]
            if fields is not None:
                keys = [k for k in keys if k in fields or k == "id"]
            for k in keys:
                parts.setdefault(k, []).append(f[k][()])
    if not files:
        raise ValueError(f"{step}: no pieces")
    merged = {k: np.concatenate(v) for k, v in parts.items()}
    order = np.argsort(merged["id"], kind="stable")
    merged = {k: v[order] for k, v in merged.items()}
    if len(merged["id"]) > 1 and not (np.diff(merged["id"].astype(np.int64)) > 0).all():
        raise ValueError(f"{step}: an id in two pieces")
    merged["attrs"] = attrs
    merged["pieces"] = len(files)
    return merged


if __name__ == "__main__":
    for step in steps(sys.argv[1]):
        s = read(step, fields=("kind",))
        print(f"{os.path.basename(step)}: t = {s['attrs']['time']:.6f} s, {s['pieces']} pieces, {len(s['id'])} particles")
