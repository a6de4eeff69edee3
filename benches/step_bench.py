"""Step throughput from Python, as a user runs it (``Simulation.run``, events off, one
thread): steps per second and simulated mill seconds per wall second.

    python benches/step_bench.py                  # 3/8/12/16 balls at dt = 1e-6 s and dt="auto"
    python benches/step_bench.py --many           # + cost per ball-step from 16 to 1000 small balls
    python benches/step_bench.py --seconds 0.05   # shorter timed stretches

Each case: the paper's P5 (300 rpm, e = 0.5), 3 vial revolutions of warm-up (a tumbling
charge), then ``--seconds`` of simulated time timed. ``--many``: 5 mm and 2 mm balls
(radius 2.5 / 1 mm) in the P5 vial and 2 mm balls in a vial of twice the radius, filled to
about the same fraction; prints ns per ball-step (the broad phase's scaling). The figures
move with the machine's load: compare ratios measured in one run (``farm-bench`` for A/B).
"""

from __future__ import annotations

import argparse
import time

import pmill_rs


def timed(model: pmill_rs.Model, seconds: float) -> tuple[float, float]:
    """(steps/s, simulated s per wall s) over ``seconds`` of simulated time after warm-up."""
    sim = pmill_rs.Simulation(model)
    sim.run(sim.steps_for_revolutions(3.0))
    steps = max(1000, int(round(seconds / model.dt)))
    t0 = time.perf_counter()
    sim.run(steps)
    wall = time.perf_counter() - t0
    return steps / wall, steps * model.dt / wall


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=0.2, help="simulated seconds timed per case")
    ap.add_argument("--many", action="store_true", help="also 16-1000 small balls")
    a = ap.parse_args()
    print(
        "| balls | dt (s) | M steps/s | simulated s per wall s | auto dt (s) | M steps/s | simulated s per "
        "wall s | ratio |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for n in (3, 8, 12, 16):
        m = pmill_rs.Model.paper(n_balls=n)
        rate, sim_rate = timed(m, a.seconds)
        auto = m.replace(dt="auto")
        rate_a, sim_rate_a = timed(auto, a.seconds)
        print(
            f"| {n} | {m.dt:.0e} | {rate / 1e6:.2f} | {sim_rate:.2f} | {auto.dt:.3g} | {rate_a / 1e6:.2f} | "
            f"{sim_rate_a:.2f} | {sim_rate_a / sim_rate:.2f} |",
            flush=True,
        )
    if not a.many:
        return
    print()
    print("| vial radius (m) | ball radius (m) | balls | filling | dt (s) | ns per ball-step |")
    print("|---|---|---|---|---|---|")
    base = pmill_rs.Model.paper()
    cases = [(base.vial_radius, 2.5e-3, n) for n in (16, 64, 110)]
    cases += [(base.vial_radius, 1e-3, n) for n in (100, 300, 600)]
    cases += [(2 * base.vial_radius, 1e-3, n) for n in (300, 1000)]
    for vial, r, n in cases:
        m = pmill_rs.Model.paper(n_balls=1, vial_radius=vial, ball_radius=r, dt=1e-8).replace(n_balls=n)
        m = m.replace(dt=min(1e-6, 0.5 * m.max_time_step))
        rate, _ = timed(m, a.seconds / 4)
        print(
            f"| {vial:.4g} | {r:.2g} | {n} | {m.filling_fraction:.2f} | {m.dt:.2g} | {1e9 / (rate * n):.0f} "
            "|",
            flush=True,
        )


if __name__ == "__main__":
    main()
