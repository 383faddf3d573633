#!/usr/bin/env python3
"""eisph's SPHERIC Test 2 gauges against the measurements (the definitions of tests/spheric.rs).

usage: spheric_test2_compare.py GAUGES_CSV EXP_DAT [--summary SUMMARY_JSON] [--end T]

  P1 onset  first time P1 exceeds 10 % of the measured P1 peak over 0 ≤ t ≤ END, for both
            series; printed as the simulated minus the measured onset
  P1 peak   largest P1 over 0 ≤ t ≤ END, simulated and measured, with their times
  P1 RMS    RMS over the simulated samples (t ≤ END) of p − p_exp, p_exp the measurement
            linearly interpolated at the sample's time; also relative to ρ0 g H (0.55 m)
  H1–H4     the same RMS for the water levels [m]
"""
import argparse
import bisect
import csv
import json
import math


def read_gauges(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    head = rows[0]
    cols = {name: [float(r[k]) for r in rows[1:]] for k, name in enumerate(head)}
    return cols["time_s"], cols


def read_exp(path):
    with open(path) as f:
        lines = [l.split() for l in f if l.strip()]
    names = [w for w in lines[0] if not w.startswith("(")]
    data = [[float(x) for x in l] for l in lines[1:]]
    return {n: [r[k] for r in data] for k, n in enumerate(names)}


def interp(ts, vs, t):
    k = bisect.bisect_right(ts, t)
    if k == 0 or k == len(ts):
        return None
    t0, t1 = ts[k - 1], ts[k]
    return vs[k - 1] + (vs[k] - vs[k - 1]) * (t - t0) / (t1 - t0) if t1 > t0 else vs[k]


def rms(t_sim, v_sim, t_exp, v_exp, end):
    d = [v - m for t, v in zip(t_sim, v_sim) if t <= end for m in [interp(t_exp, v_exp, t)] if m is not None]
    return math.sqrt(sum(x * x for x in d) / max(len(d), 1))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("gauges")
    ap.add_argument("exp")
    ap.add_argument("--summary")
    ap.add_argument("--end", type=float, default=2.0)
    a = ap.parse_args()
    t, g = read_gauges(a.gauges)
    e = read_exp(a.exp)
    te = e["Time"]
    end = a.end
    sim = list(zip(t, g["P1_Pa"]))
    exp = [(x, y) for x, y in zip(te, e["P1"]) if x <= end]
    t_pe, p_pe = max(exp, key=lambda p: p[1])
    t_ps, p_ps = max(((x, y) for x, y in sim if x <= end), key=lambda p: p[1])
    thr = 0.1 * p_pe
    on_e = next(x for x, y in exp if y > thr)
    on_s = next((x for x, y in sim if y > thr), None)
    print(f"P1 onset (> {thr:.0f} Pa): eisph {on_s} s, measured {on_e:.4f} s, "
          + (f"error {on_s - on_e:+.4f} s" if on_s is not None else "never reached"))
    print(f"P1 peak: eisph {p_ps:.0f} Pa at {t_ps:.3f} s, measured {p_pe:.0f} Pa at {t_pe:.3f} s ({p_ps / p_pe - 1:+.1%})")
    r = rms(t, g["P1_Pa"], te, e["P1"], end)
    print(f"P1 RMS over 0–{end} s: {r:.0f} Pa ({r / (1000 * 9.81 * 0.55):.3f} ρ0 g H)")
    for h in ["H1", "H2", "H3", "H4"]:
        print(f"{h} RMS over 0–{end} s: {rms(t, g[h + '_m'], te, e[h], end):.4f} m")
    if a.summary:
        s = json.load(open(a.summary))
        print(f"wall time {s['wall_time_s']:.0f} s, {s['steps']} steps, {s['particles']['fluid']} fluid particles")


if __name__ == "__main__":
    main()
