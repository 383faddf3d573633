#!/usr/bin/env python3
"""How a pressure gauge's sampling moves an impact's first peak (README, "Gauges").

usage: sampling_phase.py GAUGES_CSV EXP_DAT [--column P1_Pa] [--series P1]
                         [--intervals 0.002,0.001] [--width 0.01] [--window 0.001,0.6]

GAUGES_CSV must hold a row after every step (a run with a gauge interval shorter than
any step, e.g. `gauge_interval_s = 1.0e-6`). From it, for each interval Δ and four
phases φ of the sampling grid (0, ¼, ½, ¾ of Δ), the series a run with that interval
would have written:

  instant  the value after the first step at or past each k Δ + φ (sampling = "instant")
  mean     the Δt-weighted mean of the steps since the previous row (a window that ends
           at the row; eisph's `sampling = "mean"` centres it on the row instead)

and for each the first peak as `eisph study --error pressure --peak-smoothing WIDTH`
takes it (the largest centred moving average of the piecewise-linear series within 0.5
of the onset, where that average first reaches half its largest value, inside the
window), against the measurement's (EXP_DAT: SPHERIC Test 2's data file). Last, the same
over every step.
"""
import argparse
import bisect
import csv


def read_gauges(path, column):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return [float(r["time_s"]) for r in rows], [float(r[column]) for r in rows]


def read_exp(path, series):
    with open(path) as f:
        lines = [l.split() for l in f if l.strip()]
    names = [w for w in lines[0] if not w.startswith("(")]
    k = names.index(series)
    data = [[float(x) for x in l] for l in lines[1:]]
    return [r[0] for r in data], [r[k] for r in data]


def moving_average(t, v, width):
    """Centred mean over [t - w/2, t + w/2] (cut to the span) of the linear interpolant."""
    if width == 0:
        return list(v)
    c = [0.0]
    for k in range(1, len(t)):
        c.append(c[-1] + 0.5 * (v[k] + v[k - 1]) * (t[k] - t[k - 1]))

    def integral(x):
        k = min(max(bisect.bisect_right(t, x) - 1, 0), len(t) - 2)
        s = (x - t[k]) / (t[k + 1] - t[k]) if t[k + 1] > t[k] else 0.0
        vx = v[k] + s * (v[k + 1] - v[k])
        return c[k] + 0.5 * (v[k] + vx) * (x - t[k])

    out = []
    for x in t:
        lo, hi = max(x - width / 2, t[0]), min(x + width / 2, t[-1])
        out.append((integral(hi) - integral(lo)) / (hi - lo) if hi > lo else v[t.index(x)])
    return out


def first_peak(t, v, width, window):
    sel = [(a, b) for a, b in zip(t, v) if window[0] <= a <= window[1]]
    t, v = [a for a, _ in sel], [b for _, b in sel]
    m = moving_average(t, v, width)
    top = max(m)
    onset = next(a for a, b in zip(t, m) if b >= 0.5 * top)
    return max(((b, a) for a, b in zip(t, m) if onset <= a <= onset + 0.5), key=lambda p: p[0])


def resample(t, v, interval, phase):
    """The rows of a run with this gauge interval: (time, instant value, interval mean)."""
    rows, due, s, w, prev = [], phase, 0.0, 0.0, 0.0
    for a, b in zip(t, v):
        dt, prev = a - prev, a
        s, w = s + dt * b, w + dt
        if a >= due - 1e-9 * interval:
            rows.append((a, b, s / w if w > 0 else b))
            s, w = 0.0, 0.0
            while due <= a + 1e-9 * interval:
                due += interval
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("gauges")
    ap.add_argument("exp")
    ap.add_argument("--column", default="P1_Pa")
    ap.add_argument("--series", default="P1")
    ap.add_argument("--intervals", default="0.002,0.001")
    ap.add_argument("--width", type=float, default=0.01)
    ap.add_argument("--window", default="0.001,0.6")
    a = ap.parse_args()
    window = tuple(float(x) for x in a.window.split(","))
    t, v = read_gauges(a.gauges, a.column)
    te, ve = read_exp(a.exp, a.series)
    ref, ref_t = first_peak(te, ve, a.width, window)
    print(f"measured first peak ({a.width * 1e3:g} ms means): {ref:.0f} Pa at {ref_t:.4f} s")
    for interval in (float(x) for x in a.intervals.split(",")):
        for quarter in range(4):
            phase = quarter * interval / 4
            rows = resample(t, v, interval, phase)
            rt = [r[0] for r in rows]
            (pi, ti), (pm, tm) = (first_peak(rt, [r[k] for r in rows], a.width, window) for k in (1, 2))
            print(f"Δ = {interval * 1e3:g} ms, phase {phase * 1e3:.2f} ms: instant {pi:.0f} Pa at {ti:.4f} s "
                  f"({pi / ref - 1:+.0%}), mean {pm:.0f} Pa at {tm:.4f} s ({pm / ref - 1:+.0%})")
    p, tp = first_peak(t, v, a.width, window)
    print(f"every step ({len(t)} rows): {p:.0f} Pa at {tp:.4f} s ({p / ref - 1:+.0%})")


if __name__ == "__main__":
    main()
