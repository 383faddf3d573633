"""Time to solution and error of eisph runs of cases/peer_dam_break_3d (SPHERIC Test 2), one row per
run folder, with the error definitions of benches/peers_compare.py (the peers' table): front arrival at
the obstacle's face against the measured P1 onset, P1 RMS / ρ0gH at 50 Hz over 0.3 s … the run's end,
the P1 plateau mean against the measured one; beside them the run's steps, mean Δt, sweeps per step,
wall time, µs per fluid particle-step and peak resident memory per particle from summary.json.

usage: time_to_solution.py RUN_DIR...      (benches/time_to_solution.sh makes them)
"""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peers_compare as pc  # noqa: E402


def row(d):
    s = json.load(open(os.path.join(d, "summary.json")))
    g = pc.eisph_gauges(d)
    front = [(r["time_s"], r["front_m"]) for r in g]
    p1 = [(r["time_s"], r["P1_Pa"]) for r in g]
    exp = pc.Measured()
    arrival = pc.first_crossing(front, pc.X_OBSTACLE)
    d_arr = abs(arrival - exp.onset) * 1e3 if arrival is not None else None
    rms, onset, peak, bias, _ = pc.p1_errors(exp, p1, s["simulated_time_s"])
    sweeps = (s.get("eisph_sweeps") or {}).get("mean_per_step")
    return (os.path.basename(os.path.normpath(d)), s["steps"], s["simulated_time_s"] / max(s["steps"], 1), sweeps,
            s["wall_time_s"], s["parallel"]["threads_per_rank"] * s["parallel"]["ranks"],
            s["us_per_fluid_particle_step"], s.get("peak_memory_per_particle_bytes"), d_arr, rms, bias, peak)


def main(dirs):
    print("| run | steps | mean Δt [ms] | sweeps/step | wall [s] | threads | µs/fluid particle-step | peak B/particle "
          "| abs(front arrival − P1 onset) [ms] | P1 RMS / ρ0gH (50 Hz) | P1 plateau / measured − 1 | P1 peak [Pa] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for d in dirs:
        name, steps, dt, sweeps, wall, nt, us, memory, d_arr, rms, bias, peak = row(d)
        print(f"| {name} | {steps} | {dt * 1e3:.3f} | {pc.fmt(sweeps, '.2f')} | {wall:.1f} | {nt} | {us:.3f} "
              f"| {pc.fmt(memory, '.0f')} "
              f"| {pc.fmt(d_arr, '.1f')} | {pc.fmt(rms, '.3f')} | {pc.fmt(bias, '+.3f')} | {pc.fmt(peak, '.0f')} |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
