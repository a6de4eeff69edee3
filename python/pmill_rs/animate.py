"""An animation of the charge in the vial frame, impacts marked (``pmill animate``).

The frame turns with the planetary arm (+x away from the mill axis), as the paper's
figures: the wall moves past the balls at (k − 1) Ω. Each frame draws the balls at one
instant; every collision with a normal dissipated energy of at least ``min_energy`` is
marked at its impact point when it starts, red for ball–wall and orange for ball–ball, its
size growing with the energy, and fades over a few frames. GIF needs only Pillow
(matplotlib's own dependency); MP4 needs ffmpeg on the PATH.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from ._core import Model, Simulation
from ._progress import StatusLine
from .errors import invalid

__all__ = ["animate", "frames"]

#: Frames an impact marker stays visible, fading.
FADE_FRAMES = 6


def frames(
    model: Model | None = None,
    *,
    seconds: float = 0.3,
    warmup: float = 3.0,
    fps: float = 25.0,
    slow_motion: float = 10.0,
) -> tuple[pl.DataFrame, pl.DataFrame, float]:
    """Simulate ``warmup`` vial revolutions, then ``seconds`` of mill time sampled for an
    animation at ``fps`` frames per second played ``slow_motion`` times slower than real
    time. Returns (ball positions: ``frame``, ``time``, ``ball``, ``x``, ``y``; collision
    events of the filmed interval with their ``frame``; the frame interval in mill
    seconds)."""
    m = model if model is not None else Model.paper()
    for name, v, lo in (("seconds", seconds, 0.0), ("fps", fps, 0.0), ("slow_motion", slow_motion, 0.0)):
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > lo):
            raise invalid(name, v, f"must be a number > {lo:g}")
    if not (isinstance(warmup, (int, float)) and np.isfinite(warmup) and warmup >= 0):
        raise invalid("warmup", warmup, "must be a number of revolutions >= 0")
    sim = Simulation(m)
    sim.run(sim.steps_for_revolutions(warmup))
    dt_frame = 1.0 / (fps * slow_motion)
    every = max(1, int(round(dt_frame / m.dt)))
    n_frames = max(1, int(round(seconds / (every * m.dt))))
    if n_frames > 5000:
        raise invalid(
            "seconds", seconds, f"makes {n_frames} frames; at most 5000 (lower fps, seconds or slow_motion)"
        )
    sim.run((-sim.step) % every)  # samples fall on steps that are multiples of `every`
    sim.set_record_events(True)
    sim.set_trajectory_sampling(every)
    t0 = sim.time
    sim.run(every * n_frames)
    tr = pl.DataFrame(sim.drain_trajectory())
    ev = pl.DataFrame(sim.drain_events())
    frame_dt = every * m.dt
    tr = tr.with_columns(((pl.col("time") - t0) / frame_dt).round().cast(pl.Int64).alias("frame") - 1).filter(
        pl.col("frame") >= 0
    )
    ev = ev.with_columns(
        ((pl.col("start_time") - t0) / frame_dt).floor().cast(pl.Int64).alias("frame")
    ).filter(pl.col("frame") >= 0)
    return tr.select("frame", "time", "ball", "x", "y"), ev, frame_dt


def animate(
    model: Model | None = None,
    path: str | Path = "charge.gif",
    *,
    seconds: float = 0.3,
    warmup: float = 3.0,
    fps: float = 25.0,
    slow_motion: float = 10.0,
    min_energy: float = 1e-4,
    progress: bool | None = None,
) -> Path:
    """Write an animation of ``model``'s charge (default: the paper's P5, 8 balls) to
    ``path`` (``.gif`` or ``.mp4``): see :func:`frames` for the timing; impacts with a
    normal dissipated energy ≥ ``min_energy`` (J) are marked. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
    from matplotlib.patches import Circle

    p = Path(path)
    kind = p.suffix.lower()
    if kind not in (".gif", ".mp4"):
        raise invalid("path", str(p), "must end in .gif or .mp4")
    if kind == ".mp4" and not FFMpegWriter.isAvailable():
        raise invalid("path", str(p), "an .mp4 needs ffmpeg on the PATH; write a .gif instead")
    m = model if model is not None else Model.paper()
    tr, ev, frame_dt = frames(m, seconds=seconds, warmup=warmup, fps=fps, slow_motion=slow_motion)
    n_frames = int(tr["frame"].max()) + 1 if tr.height else 0
    R, Rv = m.ball_radius, m.vial_radius
    ev = ev.filter(pl.col("e_normal") >= min_energy)
    pos = {int(f): g.sort("ball") for (f,), g in tr.group_by("frame")}

    fig, ax = plt.subplots(figsize=(4.5, 4.5), dpi=80)
    ax.set_aspect("equal")
    ax.set_xlim(-1.1 * Rv, 1.1 * Rv)
    ax.set_ylim(-1.1 * Rv, 1.1 * Rv)
    ax.set_axis_off()
    ax.add_patch(Circle((0, 0), Rv, fill=False, lw=2, color="0.2"))
    ax.annotate("", xy=(1.08 * Rv, 0), xytext=(0.85 * Rv, 0), arrowprops={"arrowstyle": "->", "color": "0.5"})
    ax.text(0.86 * Rv, 0.04 * Rv, "away from\nmill axis", fontsize=6, color="0.5")
    balls = [ax.add_patch(Circle((0, 0), R, color="steelblue", alpha=0.9)) for _ in range(m.n_balls)]
    marks = ax.scatter([], [], s=[], c=[], zorder=5)
    title = ax.set_title("", fontsize=8)
    e_scale = max(float(ev["e_normal"].max()), min_energy) if ev.height else min_energy
    ev_f = ev["frame"].to_numpy() if ev.height else np.zeros(0, dtype=np.int64)
    ev_xy = ev.select("impact_x", "impact_y").to_numpy() if ev.height else np.zeros((0, 2))
    ev_wall = (ev["kind"] == "ball-wall").to_numpy() if ev.height else np.zeros(0, dtype=bool)
    ev_e = ev["e_normal"].to_numpy() if ev.height else np.zeros(0)
    status = StatusLine(progress)

    def draw(k: int) -> Any:
        g = pos.get(k)
        if g is not None:
            for b, (x, y) in zip(balls, g.select("x", "y").iter_rows()):
                b.center = (x, y)
        age = k - ev_f
        on = (age >= 0) & (age < FADE_FRAMES)
        alpha = 1.0 - age[on] / FADE_FRAMES
        colors = np.zeros((int(on.sum()), 4))
        colors[:, :3] = np.where(ev_wall[on][:, None], [0.85, 0.1, 0.1], [1.0, 0.6, 0.0])
        colors[:, 3] = alpha
        marks.set_offsets(ev_xy[on] if on.any() else np.zeros((0, 2)))
        marks.set_sizes(20 + 180 * np.sqrt(ev_e[on] / e_scale))
        marks.set_facecolor(colors)
        title.set_text(
            f"{m.n_balls} balls, {m.rpm:.0f} rpm, k = {m.speed_ratio:g}: t = "
            f"{1e3 * (k + 1) * frame_dt:6.1f} ms (×{slow_motion:g} slower)"
        )
        status.show(f"pmill animate: frame {k + 1}/{n_frames}")
        return [*balls, marks, title]

    anim = FuncAnimation(fig, draw, frames=n_frames, blit=False)
    writer = PillowWriter(fps=fps) if kind == ".gif" else FFMpegWriter(fps=fps)
    p.parent.mkdir(parents=True, exist_ok=True)
    try:
        anim.save(str(p), writer=writer)
    finally:
        status.close()
        plt.close(fig)
    return p
