"""Tables of benches/peers.sh: eisph against PySPH and SPlisHSPlasH, per step and to solution.

usage: peers_compare.py OUT [--threads N...] [--t2d T] [--t3d T]
       peers_compare.py --pysph-probe DIR X Y Z   (t, front x and Shepard-interpolated p at one point
                                                   of PySPH output, as extract.py, which fails for a
                                                   single 3-D probe; needs the peers' venv)
  OUT/peers_bench.csv          ../shared/peers/parse_bench.py's results of bench.sh
  OUT/step/eisph_*_t<N>/       eisph timing runs (summary.json)
  OUT/tts/                     time-to-solution runs: eisph_{2d,3d}/ (gauges.csv, summary.json),
                               <peer>.log and <peer>.series (extract.py / front.py output)

Errors (the same definition for every code; fronts are the largest x of any fluid particle):
  2-D front: mean |ΔZ| against Martin & Moyce (1952) set A (n² = 2) for T ≤ 3, Z = x/a,
    T = t √(2g/a), a = 1 m (as tests/dam_break.rs); the mean signed ΔZ is printed beside. The
    experiment's gate opened in finite time, so a numerical front leads it and mean |ΔZ|
    favours a slow front; the front speed error |dZ/dT / measured − 1| over 1.5 ≤ T ≤ 3 (the
    other check of tests/dam_break.rs) does not.
  3-D front: |t_arrival − t_onset|, t_arrival when the front first reaches the obstacle's
    upstream face (x = 2.42 m), t_onset when the measured P1 first exceeds 1 kPa.
  3-D P1: RMS over 0.3 s ≤ t ≤ T3D of p − p_exp at the 50 Hz instants of SPlisHSPlasH's output
    (t = k/50 s; eisph's and PySPH's nearest samples), p_exp the measurement averaged over ±5 ms,
    divided by ρ0 g H = 1000 · 9.81 · 0.55 Pa (the goal's P1 error; the same RMS over every sample
    of a code, 2 ms for eisph, is printed beside: it weighs a short impact spike by how often the
    code samples it); then the mean P1 over the plateau
    0.45 s ≤ t ≤ T3D relative to the measured mean.
Time to solution is the simulation loop's wall time over the same simulated window (eisph
summary.json wall_time_s, PySPH "Run took", SPlisHSPlasH "Time sum: SimStep"), output included.
"""
import argparse
import csv
import json
import math
import os
import sys
import re

G, RHO0 = 9.81, 1000.0
H3D = 0.55                       # SPHERIC Test 2 column height [m]
P_SCALE = RHO0 * G * H3D         # [Pa]
X_OBSTACLE = 2.42                # upstream face of the obstacle [m]
HERE = os.path.dirname(os.path.abspath(__file__))
REF = os.path.join(HERE, "..", "cases", "reference")
# simulated end times of ../shared/peers/bench.sh's runs [s]
BENCH_END = {"pysph_2d_wcsph_dx01": 0.15, "pysph_3d_wcsph_dx02": 0.01, "splash_2d_dfsph_vm_dx01": 1.0,
             "splash_2d_wcsph_ak_dx01": 0.15, "splash_3d_dfsph_vm_dx02": 0.2, "splash_3d_wcsph_ak_dx02": 0.04}
LABEL = {"pysph_2d_wcsph_dx01": "PySPH WCSPH", "pysph_3d_wcsph_dx02": "PySPH WCSPH",
         "splash_2d_dfsph_vm_dx01": "SPlisHSPlasH DFSPH", "splash_2d_wcsph_ak_dx01": "SPlisHSPlasH WCSPH",
         "splash_3d_dfsph_vm_dx02": "SPlisHSPlasH DFSPH", "splash_3d_wcsph_ak_dx02": "SPlisHSPlasH WCSPH"}
TTS_PEER = {"pysph_3d_wcsph_dx02": "pysph_3d", "splash_3d_dfsph_vm_dx02": "splash_3d_dfsph",
            "splash_3d_wcsph_ak_dx02": "splash_3d_wcsph", "pysph_2d_wcsph_dx01": "pysph_2d",
            "splash_2d_dfsph_vm_dx01": "splash_2d_dfsph", "splash_2d_wcsph_ak_dx01": "splash_2d_wcsph"}


def fmt(v, spec=".3g", none="n/a"):
    return none if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def interpolate(series, x):
    """Piecewise linear value of sorted (x, y) pairs at x, None outside."""
    if not series or x < series[0][0] or x > series[-1][0]:
        return None
    for (x0, y0), (x1, y1) in zip(series, series[1:]):
        if x0 <= x <= x1:
            return y0 if x1 == x0 else y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    return series[-1][1]


def first_crossing(series, level):
    """First x at which y reaches `level`, linearly interpolated; None if never."""
    for (x0, y0), (x1, y1) in zip(series, series[1:]):
        if y0 < level <= y1:
            return x0 + (x1 - x0) * (level - y0) / (y1 - y0)
    return None


def martin_moyce():
    rows = []
    for line in open(os.path.join(REF, "martin_moyce_koshizuka_oka_front.txt")):
        f = line.split()
        if len(f) == 3 and f[0] == "A":
            rows.append((float(f[1]), float(f[2])))
    return rows


def spheric(column):
    with open(os.path.join(REF, "spheric_test2_exp_data.dat")) as f:
        names = [w for w in f.readline().split() if not w.startswith("(")]
        k = names.index(column)
        return [(float(r[0]), float(r[k])) for r in (line.split() for line in f) if len(r) == len(names)]


def front_error_2d(front, t_max=3.0):
    """(mean |ΔZ|, mean ΔZ, points) against Martin & Moyce set A for T ≤ t_max; front = [(t, x)], a = 1 m."""
    a = 1.0
    sim = [(t * math.sqrt(2 * G / a), x / a) for t, x in front]
    d = [interpolate(sim, t) - z for t, z in martin_moyce() if t <= t_max and interpolate(sim, t) is not None]
    if len(d) < 3:
        return None, None, len(d)
    return sum(abs(v) for v in d) / len(d), sum(d) / len(d), len(d)


def slope(series, lo, hi):
    """Least-squares slope of (x, y) pairs with lo ≤ x ≤ hi."""
    pts = [(x, y) for x, y in series if lo <= x <= hi]
    if len(pts) < 3:
        return None
    mx, my = sum(x for x, _ in pts) / len(pts), sum(y for _, y in pts) / len(pts)
    sxx = sum((x - mx) ** 2 for x, _ in pts)
    return sum((x - mx) * (y - my) for x, y in pts) / sxx if sxx > 0 else None


def front_speed_error(front):
    """|dZ/dT / measured − 1| over 1.5 ≤ T ≤ 3 (Martin & Moyce set A), None unless the run reached T = 3."""
    a = 1.0
    sim = [(t * math.sqrt(2 * G / a), x / a) for t, x in front]
    if not sim or sim[-1][0] < 3.0:
        return None
    s_sim, s_exp = slope(sim, 1.5, 3.0), slope(martin_moyce(), 1.5, 3.0)
    return abs(s_sim / s_exp - 1.0) if s_sim is not None and s_exp else None


class Measured:
    def __init__(self):
        self.p1 = spheric("P1")
        self.onset = first_crossing(self.p1, 1000.0)
        self._t = [t for t, _ in self.p1]

    def p1_mean(self, t, half=0.005):
        import bisect
        i0, i1 = bisect.bisect_left(self._t, t - half), bisect.bisect_right(self._t, t + half)
        v = [p for _, p in self.p1[i0:i1]]
        return sum(v) / len(v) if v else None


def at_frames(series, fps=50.0, tol=1.5e-3):
    """The samples of `series` nearest to t = k/fps (within tol): SPlisHSPlasH's export instants."""
    out = []
    k = 0
    while series and k / fps <= series[-1][0] + tol:
        t = k / fps
        near = min(series, key=lambda s: abs(s[0] - t))
        if abs(near[0] - t) <= tol:
            out.append(near)
        k += 1
    return out


def p1_errors(exp, p1, t_end):
    """P1 of a code's series against the measurement: RMS (p − p_exp)/(ρ0 g H) over 0.3 ≤ t ≤ t_end at the
    50 Hz instants t = k/50 s (every code has those samples, so a densely sampled spike counts alike),
    onset time (> 1 kPa), peak [Pa] in 0.3 … 0.5 s, and mean p/p_exp − 1 over the plateau 0.45 s … t_end."""
    frames = at_frames(p1)
    d = [(p - exp.p1_mean(t)) / P_SCALE for t, p in frames if 0.3 <= t <= t_end and exp.p1_mean(t) is not None]
    rms = math.sqrt(sum(v * v for v in d) / len(d)) if len(d) >= 3 else None
    peak = max((p for t, p in p1 if 0.3 <= t <= 0.5), default=None)
    plateau = [(p, exp.p1_mean(t)) for t, p in p1 if 0.45 <= t <= t_end and exp.p1_mean(t) is not None]
    bias = sum(p for p, _ in plateau) / sum(e for _, e in plateau) - 1.0 if plateau else None
    every = [(p - exp.p1_mean(t)) / P_SCALE for t, p in p1 if 0.3 <= t <= t_end and exp.p1_mean(t) is not None]
    rms_all = math.sqrt(sum(v * v for v in every) / len(every)) if len(every) >= 3 else None
    return rms, first_crossing(p1, 1000.0), peak, bias, rms_all


def read_table(path, columns):
    """Numeric rows of a whitespace table (comment lines skipped) as lists of the given columns."""
    out = []
    if not os.path.exists(path):
        return out
    for line in open(path):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        try:
            row = [float(f[c]) for c in columns]
        except (ValueError, IndexError):
            continue
        if not math.isnan(row[1]):
            out.append(row)
    return sorted(out)


def eisph_gauges(d):
    with open(os.path.join(d, "gauges.csv")) as f:
        r = csv.DictReader(f)
        rows = [{k: float(v) for k, v in row.items()} for row in r]
    return rows


def cpu_percent(time_file):
    """'Percent of CPU this job got' from a /usr/bin/time -v file: about 100 × threads on idle cores."""
    if not os.path.exists(time_file):
        return None
    m = re.search(r"Percent of CPU this job got: (\d+)%", open(time_file).read())
    return int(m.group(1)) if m else None


def elapsed_s(time_file):
    """Wall clock of a /usr/bin/time -v file [s]."""
    if not os.path.exists(time_file):
        return None
    m = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", open(time_file).read())
    return sum(float(p) * 60 ** i for i, p in enumerate(reversed(m.group(1).split(":")))) if m else None


def summary(d):
    p = os.path.join(d, "summary.json")
    return json.load(open(p)) if os.path.exists(p) else None


def peer_loop_s(log):
    """Loop time [s] from a peer's log, None if unfinished."""
    if not os.path.exists(log):
        return None
    txt = open(log, errors="replace").read()
    m = re.search(r"Run took: ([\d.]+) secs", txt)
    if m:
        return float(m.group(1))
    m = re.search(r"Time sum: SimStep: ([\d.e+-]+) ms", txt)
    return float(m.group(1)) / 1e3 if m else None


def cpu_us(r):
    return None if r.get("cpu") is None else r["us"] * r["cpu"] / 100.0


def step_table(out, threads):
    rows = []
    bench = os.path.join(out, "peers_bench.csv")
    peers = list(csv.DictReader(open(bench))) if os.path.exists(bench) else []
    eisph = {}
    for nt in threads:
        for dim, label, name in [(2, "eisph EISPH K=1 h/dx 1.4", f"eisph_2d_t{nt}"),
                                 (3, "eisph EISPH K=1 h/dx 1.4", f"eisph_3d_h1.4_t{nt}"),
                                 (3, "eisph EISPH K=1 h/dx 1.3", f"eisph_3d_h1.3_t{nt}")]:
            s = summary(os.path.join(out, "step", name))
            if s is None:
                continue
            r = {"dim": dim, "code": label, "threads": nt, "fluid": s["particles"]["fluid"],
                 "total": s["particles"]["total"], "steps": s["steps"],
                 "us": s["us_per_fluid_particle_step"], "dt": s["simulated_time_s"] / s["steps"],
                 "wall_per_sim": s["wall_time_s"] / s["simulated_time_s"], "name": name,
                 "cpu": cpu_percent(os.path.join(out, "step", name + ".time"))}
            rows.append(r)
            eisph[(dim, nt, label)] = r
    for p in peers:
        name = p["run"].rsplit("_t", 1)[0]
        nt = int(p["threads"])
        if nt not in threads or name not in BENCH_END:
            continue
        steps, loop = int(p["steps"]), float(p["loop_s"])
        dt = float(p["avg_dt"]) if p.get("avg_dt") else BENCH_END[name] / steps
        rows.append({"dim": 2 if "_2d_" in name else 3, "code": LABEL[name], "threads": nt,
                     "fluid": int(p["n_fluid"]), "total": int(p["n_fluid"]) + int(p["n_boundary"]), "steps": steps,
                     "us": float(p["us_per_fluid_particle_step"]), "dt": dt, "wall_per_sim": loop / (steps * dt),
                     "name": name, "cpu": cpu_percent(os.path.join(out, "peers_bench", p["run"] + ".time"))})
    print("\n## Per step (µs per fluid particle per step; core-µs = µs × threads; "
          "wall per simulated second = loop wall time / simulated time;\n"
          "CPU % = share of the cores the process got (/usr/bin/time), about 100 × threads on an idle machine;\n"
          "CPU-µs = µs × CPU %/100, the cost per fluid particle-step in core time when other jobs share the cores)\n")
    print("| dim | code | threads | CPU % | fluid | all particles | steps | µs/fluid/step | core-µs/fluid/step | CPU-µs/fluid/step "
          "| mean Δt [s] | wall s per sim. s | eisph/peer µs (h 1.4, h 1.3) | eisph/peer wall per sim. s (h 1.4, h 1.3) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in sorted(rows, key=lambda r: (r["dim"], r["threads"], not r["code"].startswith("eisph"), r["code"])):
        ratio_us = ratio_wall = ""
        if not r["code"].startswith("eisph"):
            mine = [eisph.get((r["dim"], r["threads"], f"eisph EISPH K=1 h/dx {h}")) for h in ("1.4", "1.3")]
            mine = [m for m in mine if m is not None]
            ratio_us = ", ".join(f"{m['us'] / r['us']:.2f}" for m in mine)
            ratio_wall = ", ".join(f"{m['wall_per_sim'] / r['wall_per_sim']:.2f}" for m in mine)
        print(f"| {r['dim']}-D | {r['code']} | {r['threads']} | {fmt(r['cpu'], 'd')} | {r['fluid']} | {r['total']} | {r['steps']} "
              f"| {r['us']:.3f} | {r['us'] * r['threads']:.3f} | {fmt(cpu_us(r), '.3f')} | {r['dt']:.2e} | {r['wall_per_sim']:.1f} "
              f"| {ratio_us} | {ratio_wall} |")
    return rows


def tts_tables(out, threads, t2d, t3d, step_rows):
    t = os.path.join(out, "tts")
    if not os.path.isdir(t):
        print("\n(no time-to-solution runs)")
        return
    nt = threads[-1]
    exp = Measured()
    # 2-D
    t_scale = math.sqrt(2 * G / 1.0)
    print(f"\n## Time to solution, 2-D (t ≤ {t2d} s, {nt} threads): front against Martin & Moyce set A, T ≤ 3\n")
    print("A peer run that stopped early is scored over the T it reached, eisph over the same T (last column).\n")
    print("| code | CPU % | loop wall [s] | reached t [s] | T range | mean abs ΔZ | mean ΔZ | eisph mean abs ΔZ, same T "
          "| front speed error | eisph/peer wall | eisph error ≤ peer's (ΔZ, speed) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    codes = []
    s = summary(os.path.join(t, "eisph_2d"))
    mine = None
    if s:
        g = eisph_gauges(os.path.join(t, "eisph_2d"))
        mine = [(r["time_s"], r["front_m"]) for r in g]
        codes.append(("eisph EISPH K=1 h/dx 1.4", s["wall_time_s"], True, mine, "eisph_2d"))
    for name, label, cols in [("pysph_2d", "PySPH WCSPH", [0, 1]), ("splash_2d_dfsph", "SPlisHSPlasH DFSPH", [0, 2]),
                              ("splash_2d_wcsph", "SPlisHSPlasH WCSPH", [0, 2])]:
        series = [tuple(r) for r in read_table(os.path.join(t, name + ".series"), cols)]
        wall = peer_loop_s(os.path.join(t, name + ".log"))
        codes.append((label, wall if wall is not None else elapsed_s(os.path.join(t, name + ".time")),
                      wall is not None, series, name))
    for label, wall, finished, series, name in codes:
        reached = series[-1][0] if series else None
        t_max = min(3.0, reached * t_scale) if reached else 3.0
        err, bias, n = front_error_2d(series, t_max)
        same = ratio = ok = ""
        if mine is not None and series is not mine:
            e_mine = front_error_2d(mine, t_max)[0]
            same = fmt(e_mine, ".3f")
            if finished and wall and codes[0][1]:
                ratio = f"{codes[0][1] / wall:.2f}"
            elif not finished:
                ratio = "n/a (peer stopped)"
            flags = []
            for a, b in [(e_mine, err), (front_speed_error(mine), front_speed_error(series))]:
                flags.append("n/a" if a is None or b is None else ("yes" if a <= b else "no"))
            ok = ", ".join(flags)
        wall_s = fmt(wall, ".1f") + ("" if finished else " (process; stopped early)")
        print(f"| {label} | {fmt(cpu_percent(os.path.join(t, name + '.time')), 'd')} | {wall_s} | {fmt(reached, '.3f')} "
              f"| T ≤ {t_max:.2f} ({n} points) | {fmt(err, '.3f')} | {fmt(bias, '+.3f')} | {same} "
              f"| {fmt(front_speed_error(series), '.3f')} | {ratio} | {ok} |")
    # 3-D
    print(f"\n## Time to solution, 3-D SPHERIC Test 2 (t ≤ {t3d} s, {nt} threads): front arrival at the obstacle "
          f"and P1 against the measurements\n")
    print(f"Measured: P1 onset (> 1 kPa) at {exp.onset:.4f} s; P1 peak (±5 ms mean) "
          f"{max(exp.p1_mean(tt) or 0 for tt, _ in exp.p1 if 0.35 <= tt <= 0.5):.0f} Pa; ρ0 g H = {P_SCALE:.0f} Pa.\n")
    print("| code | CPU % | loop wall [s] | front arrival [s] | abs(arrival − onset) [ms] | P1 onset [s] | P1 peak [Pa] "
          "| P1 RMS error / ρ0gH (50 Hz) | same, every sample | P1 plateau mean / measured − 1 | eisph/peer wall | eisph error ≤ peer's (front, P1) | goal: ≤ ½ wall at no worse error |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    s = summary(os.path.join(t, "eisph_3d"))
    if s:
        g = eisph_gauges(os.path.join(t, "eisph_3d"))
        front = [(r["time_s"], r["front_m"]) for r in g]
        p1 = [(r["time_s"], r["P1_Pa"]) for r in g]
        rows.append(("eisph EISPH K=1 h/dx 1.4", s["wall_time_s"], False, front, p1, "eisph_3d"))
    est = {r["name"]: r["wall_per_sim"] * t3d for r in step_rows if r["threads"] == nt and r["dim"] == 3}
    for name, label, fcol, pcol in [("splash_3d_wcsph", "SPlisHSPlasH WCSPH", 2, 5),
                                    ("splash_3d_dfsph", "SPlisHSPlasH DFSPH", 2, None),
                                    ("pysph_3d", "PySPH WCSPH", 1, 2)]:
        series = read_table(os.path.join(t, name + ".series"), [0, fcol] + ([pcol] if pcol else []))
        front = [(r[0], r[1]) for r in series]
        p1 = [(r[0], r[2]) for r in series if pcol and not math.isnan(r[2])]
        wall, estimated = peer_loop_s(os.path.join(t, name + ".log")), False
        if wall is None or not series:
            bench_name = {v: k for k, v in TTS_PEER.items()}[name]
            wall, estimated, front, p1 = est.get(bench_name), True, [], []
        rows.append((label, wall, estimated, front, p1, name))
    results = []
    for label, wall, estimated, front, p1, name in rows:
        arrival = first_crossing(front, X_OBSTACLE) if front else None
        d_arr = abs(arrival - exp.onset) * 1e3 if arrival is not None else None
        rms, onset, peak, bias, rms_all = p1_errors(exp, p1, t3d) if p1 else (None,) * 5
        cpu = None if estimated else cpu_percent(os.path.join(t, name + ".time"))
        results.append((label, wall, estimated, arrival, d_arr, onset, peak, rms, cpu, bias, rms_all))
    mine = results[0] if results and results[0][0].startswith("eisph") else None
    for label, wall, estimated, arrival, d_arr, onset, peak, rms, cpu, bias, rms_all in results:
        ratio = ok = goal = ""
        if mine and label != mine[0] and wall and mine[1]:
            r = mine[1] / wall
            ratio = f"{r:.2f}"
            checks = [(mine[4], d_arr), (mine[7], rms)]
            flags = ["n/a" if a is None or b is None else ("yes" if a <= b else "no") for a, b in checks]
            ok = ", ".join(flags)
            known = [f for f in flags if f != "n/a"]
            goal = "n/a" if not known else ("met" if r <= 0.5 and all(f == "yes" for f in known) else "not met")
        wall_s = fmt(wall, ".1f") + (" (est.)" if estimated else "")
        print(f"| {label} | {fmt(cpu, 'd')} | {wall_s} | {fmt(arrival, '.4f')} | {fmt(d_arr, '.1f')} | {fmt(onset, '.4f')} "
              f"| {fmt(peak, '.0f')} | {fmt(rms, '.3f')} | {fmt(rms_all, '.3f')} | {fmt(bias, '+.3f')} | {ratio} | {ok} | {goal} |")
    print("\n(est.: no run with output; wall time = the timing run's wall per simulated second × T3D, error n/a)")


def per_core_goal(step_rows):
    print("\n## Per-step goal: 3-D, Wendland C2, h/dx = 1.3, K = 1: ≤ 1.0 µs per fluid particle per core\n")
    for r in step_rows:
        if r["code"].startswith("eisph") and r["dim"] == 3:
            c = r["us"] * r["threads"]
            print(f"- {r['code']}, {r['threads']} thread(s): {r['us']:.3f} µs per fluid particle per step = "
                  f"{c:.3f} core-µs, {fmt(cpu_us(r), '.3f')} CPU-µs ({'met' if c <= 1.0 else 'not met'})")


def pysph_probe(d, x, y, z):
    import numpy as np
    from pysph.solver.utils import get_files, iter_output
    from pysph.tools.interpolator import Interpolator
    interp = None
    print("# t[s]  x_front  p_probe[Pa]")
    for sd, arrays in iter_output(get_files(d)):
        pas = list(arrays.values())
        if interp is None:
            interp = Interpolator(pas, x=np.array([x]), y=np.array([y]), z=np.array([z]), method="shepard")
        else:
            interp.update_particle_arrays(pas)
        p = np.atleast_1d(interp.interpolate("p"))[0]
        print("%8.4f %8.4f %10.1f" % (sd["t"], arrays["fluid"].x.max(), p))


def main():
    if len(sys.argv) == 6 and sys.argv[1] == "--pysph-probe":
        pysph_probe(sys.argv[2], *map(float, sys.argv[3:]))
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--threads", type=int, nargs="+", default=[2])
    ap.add_argument("--t2d", type=float, default=0.75)
    ap.add_argument("--t3d", type=float, default=0.6)
    o = ap.parse_args()
    rows = step_table(o.out, o.threads)
    per_core_goal(rows)
    tts_tables(o.out, o.threads, o.t2d, o.t3d, rows)


if __name__ == "__main__":
    main()
