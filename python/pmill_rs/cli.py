"""The ``pmill`` command line.

``pmill run`` simulates the paper's Fritsch P5 preset (8 balls, e = 0.5, 300 rpm, 505
revolutions after 5 of warm-up) and prints the summary with units; ``pmill drop-test`` runs
the calibration experiment; ``pmill reproduce`` reruns the paper's study; ``pmill demo``
the whole loop on bundled data.

On the user's own data: ``pmill template`` writes a measurement table to fill in;
``pmill compare FILE``, ``pmill diagnose FILE``, ``pmill calibrate FILE --param PATH`` and
``pmill tracks FILE`` compare the model with it, name what is missing, fit parameters and
read camera tracks. Each takes ``--mill MILL.toml`` (the user's mill, see
:mod:`pmill_rs.millfile`; default the paper's P5), ``--json`` (a machine-readable result on
stdout, progress on stderr) and, where it writes a report, ``--out DIR``.

Exit codes: 0 whatever the verdict; 2 bad input (a file, a column, a value: the message
names it); 3 a failed run (a simulation diverged); 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import polars as pl

from ._api import drop_test, simulate, stream
from ._core import Model, PmillError, SimulationDiverged
from .animate import animate
from .calibration import calibrate
from .comparison import compare
from .demo import DEMO_REVOLUTIONS
from .demo import run as run_demo
from .diagnosis import diagnose
from .errors import invalid
from .measurements import load as load_measurements
from .measurements import template
from .millfile import load as load_mill
from .plot import write_html
from .reproduce import FULL_REVOLUTIONS, QUICK_REVOLUTIONS, reproduce
from .tracks import kinematics, regress

EXIT_ERROR = 2
EXIT_FAILED_RUN = 3
EXIT_INTERRUPTED = 130


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="pmill", description="PMILL: DEM of grinding balls in a planetary ball mill (SI units)."
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    _add_run(sub)
    _add_drop_test(sub)
    _add_reproduce(sub)
    _add_demo(sub)
    _add_template(sub)
    _add_own_data_commands(sub)
    _add_animate(sub)
    _add_tracks(sub)
    return p


def _own_data(sub: Any, name: str, help: str) -> argparse.ArgumentParser:
    """A command on the user's measurements: the file, ``--mill``, ``--out``, ``--json`` and the
    run options."""
    c = sub.add_parser(name, help=help)
    c.add_argument("file", type=Path, help="measurements: a .csv (see `pmill template`) or .parquet table")
    c.add_argument(
        "--mill",
        type=Path,
        default=None,
        metavar="MILL.toml",
        help="the mill described in TOML (default: the paper's P5; see pmill_rs.millfile)",
    )
    c.add_argument("--out", type=Path, default=None, metavar="DIR", help="write a report with figures to DIR")
    c.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    c.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    c.add_argument("--revolutions", type=float, default=None, help="recorded vial revolutions per condition")
    c.add_argument("--warmup", type=float, default=5, help="warm-up revolutions (default 5)")
    _add_progress(c, "progress")
    return c


def _add_progress(parser: Any, what: str) -> None:
    """``--progress`` / ``--no-progress`` (default: shown when stderr is a terminal)."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument(
        "--progress", dest="progress", action="store_true", default=None, help=f"always show {what}"
    )
    g.add_argument("--no-progress", dest="progress", action="store_false", help=f"never show {what}")


def _add_run(sub: Any) -> None:
    """``pmill run``: the paper's P5 preset."""
    r = sub.add_parser("run", help="simulate the paper's P5 preset and print the summary")
    r.add_argument(
        "--balls", type=int, default=8, help="number of balls (default 8; at most 19 in the paper's vial)"
    )
    r.add_argument(
        "--restitution", type=float, default=0.5, help="paper's damping preset: 0.5 or 0.3 (default 0.5)"
    )
    r.add_argument("--revolutions", type=float, default=505, help="recorded vial revolutions (default 505)")
    r.add_argument("--warmup", type=float, default=5, help="warm-up revolutions, not recorded (default 5)")
    r.add_argument("--rpm", type=float, default=None, help="arm speed in rev/min (default 300)")
    r.add_argument("--dt", type=float, default=None, help="time step in s (default 1e-6)")
    r.add_argument("--frame", default=None, help="integration frame: rotating (default) or lab")
    r.add_argument(
        "--events",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the collision events to FILE.parquet or FILE.csv",
    )
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    _add_progress(r, "the progress bar")


def _add_drop_test(sub: Any) -> None:
    """``pmill drop-test``: one normal impact."""
    d = sub.add_parser("drop-test", help="the paper's calibration experiment: one normal impact")
    d.add_argument("--speed", type=float, default=2.0, help="impact speed in m/s (default 2)")
    d.add_argument(
        "--surface", default="wall", help="wall (flat plate, default) or ball (identical free ball)"
    )
    d.add_argument(
        "--restitution", type=float, default=0.5, help="paper's damping preset: 0.5 or 0.3 (default 0.5)"
    )
    d.add_argument("--dt", type=float, default=None, help="time step in s (default 1e-6)")
    d.add_argument("--json", action="store_true", help="print the result as JSON")


def _add_reproduce(sub: Any) -> None:
    """``pmill reproduce``: the paper's study."""
    q = sub.add_parser("reproduce", help="rerun the paper's study (Figs 2-6) and write a claims report")
    q.add_argument(
        "--quick",
        action="store_true",
        help=f"count {QUICK_REVOLUTIONS} revolutions per condition instead of {FULL_REVOLUTIONS}",
    )
    q.add_argument(
        "--out",
        type=Path,
        default=Path("pmill-reproduce"),
        help="output directory (default ./pmill-reproduce)",
    )
    q.add_argument(
        "--revolutions",
        type=float,
        default=None,
        help="counted revolutions per condition (overrides --quick)",
    )
    q.add_argument("--warmup", type=float, default=5, help="warm-up revolutions (default 5)")
    q.add_argument("--balls", type=int, nargs="+", default=None, help="ball counts to run (default 3..16)")
    q.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    q.add_argument(
        "--fresh",
        action="store_true",
        help="rerun every condition (default: reuse those finished in OUT/cache by an interrupted run)",
    )
    _add_progress(q, "the progress bar")


def _add_demo(sub: Any) -> None:
    """``pmill demo``: the whole loop on bundled data."""
    m = sub.add_parser(
        "demo",
        help=(
            "the whole loop on bundled measurements with a hidden effect: compare, diagnose, add, "
            "recalibrate, report"
        ),
    )
    m.add_argument(
        "--out", type=Path, default=Path("pmill-demo"), help="output directory (default ./pmill-demo)"
    )
    m.add_argument(
        "--revolutions", type=float, default=None, help="recorded revolutions per condition (default 15)"
    )
    m.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    _add_progress(m, "progress messages")


def _add_template(sub: Any) -> None:
    """``pmill template``: a measurement table to fill in."""
    tp = sub.add_parser(
        "template",
        help=(
            "write a measurement table template (every observable, its conditions and units, one example row "
            "each)"
        ),
    )
    tp.add_argument(
        "--out", type=Path, default=None, metavar="FILE", help="write to FILE.csv instead of stdout"
    )


def _add_own_data_commands(sub: Any) -> None:
    """``pmill compare``, ``diagnose`` and ``calibrate``: the user's measurements."""
    _own_data(sub, "compare", "compare the model with a measurement table: χ² per observable and condition")
    dg = _own_data(
        sub, "diagnose", "name what the model lacks: a missing effect of the catalog or a mis-set parameter"
    )
    dg.add_argument(
        "--select",
        action="store_true",
        help="forward selection: several effects and mis-set parameters, with probabilities",
    )
    dg.add_argument(
        "--max-effects",
        type=int,
        default=None,
        metavar="K",
        help="at most K effects claimed together (default: 2 without --select, 3 with; 1: one effect)",
    )
    dg.add_argument(
        "--tracks",
        type=Path,
        default=None,
        metavar="FILE",
        help="camera tracks (.parquet/.csv) to add their kinematics",
    )
    cb = _own_data(sub, "calibrate", "fit model parameters to a measurement table")
    cb.add_argument(
        "--param",
        action="append",
        required=True,
        metavar="PATH",
        help="a parameter to fit: a Model field (e.g. normal_damping) or effect.param (repeatable)",
    )


def _add_animate(sub: Any) -> None:
    """``pmill animate``: the charge filmed in the vial frame."""
    an = sub.add_parser(
        "animate", help="an animation (GIF or MP4) of the charge in the vial frame, impacts marked"
    )
    an.add_argument(
        "--out",
        type=Path,
        default=Path("charge.gif"),
        help="output file, .gif or .mp4 (default ./charge.gif)",
    )
    an.add_argument(
        "--mill",
        type=Path,
        default=None,
        metavar="MILL.toml",
        help="the mill described in TOML (default: the paper's P5)",
    )
    an.add_argument(
        "--balls", type=int, default=None, help="number of balls (default: the mill's, 8 for the P5)"
    )
    an.add_argument("--rpm", type=float, default=None, help="arm speed in rev/min")
    an.add_argument("--seconds", type=float, default=0.3, help="mill time filmed, s (default 0.3)")
    an.add_argument("--warmup", type=float, default=3, help="vial revolutions before filming (default 3)")
    an.add_argument("--fps", type=float, default=25, help="frames per second of the animation (default 25)")
    an.add_argument("--slow", type=float, default=10, help="slow motion factor (default 10)")


def _add_tracks(sub: Any) -> None:
    """``pmill tracks``: camera tracks."""
    t = sub.add_parser(
        "tracks",
        help=(
            "camera tracks: the body force missing from the paper's model (weak-form regression) and the "
            "mill's motion"
        ),
    )
    t.add_argument(
        "file",
        type=Path,
        help=(
            "tracks as .parquet or .csv: time (s), ball, x, y (m, vial frame), optional spin (rad/s), "
            "n_balls, rpm"
        ),
    )
    t.add_argument(
        "--balls",
        type=int,
        default=None,
        help="balls in the vial when the file has no n_balls column (default: the balls in the file)",
    )
    t.add_argument(
        "--rpm",
        type=float,
        default=None,
        help="arm speed in rev/min when the file has no rpm column (default 300)",
    )
    t.add_argument(
        "--json", action="store_true", help="print the terms, inclusion probabilities and speeds as JSON"
    )
    t.add_argument(
        "--mill",
        type=Path,
        default=None,
        metavar="MILL.toml",
        help="the mill described in TOML (default: the paper's P5)",
    )
    t.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="write tracks.md, tracks.html and terms.csv to DIR",
    )


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def _mill(path: Path | None) -> Model:
    """The user's mill (``--mill``), or the paper's P5."""
    if path is None:
        return Model.paper()
    return load_mill(path)


def _table(path: Path) -> Any:
    if not path.exists():
        raise invalid("file", str(path), "does not exist")
    return load_measurements(path)


def _rows(df: Any) -> list[dict[str, Any]]:
    return [_json_safe(r) for r in df.iter_rows(named=True)]


def _template(a: argparse.Namespace) -> int:
    text = template()
    if a.out is None:
        sys.stdout.write(text)
    else:
        a.out.write_text(text, encoding="utf-8")
        print(f"template written to {a.out}", file=sys.stderr)
    return 0


def _on_own_data(a: argparse.Namespace, run: Any, to_json: Any, **extra: Any) -> int:
    """The shape of `pmill compare/diagnose/calibrate`: the mill and the table, the run
    settings, ``run(model, table, **kw)``, the report with ``--out``, then ``to_json(result)``
    with ``--json`` or the result's summary."""
    model, meas = _mill(a.mill), _table(a.file)
    kw: dict[str, Any] = {"warmup": a.warmup, "workers": a.workers, "progress": a.progress, **extra}
    if a.revolutions is not None:
        kw["revolutions"] = a.revolutions
    if a.out is not None:
        kw["cache_dir"] = a.out / "cache"  # rerun after an interrupt: finished conditions are reused
    result = run(model, meas, **kw)
    report = result.report(a.out) if a.out is not None else None
    if a.json:
        out = {
            **to_json(result),
            "report": str(report) if report else None,
            "wall_time_s": result.wall_time_s,
        }
        print(json.dumps(_json_safe(out), indent=2, allow_nan=False))
    else:
        print(result.summary())
        if report:
            print(f"report: {report}")
    return 0


def _compare(a: argparse.Namespace) -> int:
    def to_json(c: Any) -> dict[str, Any]:
        return {
            "chi2": c.chi2,
            "dof": c.dof,
            "chi2_dof": c.chi2_dof,
            "by_observable": _rows(c.scores),
            "worst": _rows(c.worst(10)),
            "unpredicted": c.unpredicted.height,
        }

    return _on_own_data(a, compare, to_json)


def _diagnose(a: argparse.Namespace) -> int:
    def to_json(d: Any) -> dict[str, Any]:
        return d.to_dict()

    extra: dict[str, Any] = {"select": True, "parameters": True} if a.select else {}
    if a.max_effects is not None:
        extra["max_effects"] = a.max_effects
    if a.tracks is not None:
        extra["tracks"] = _read_tracks(a.tracks)
    return _on_own_data(a, diagnose, to_json, **extra)


def _calibrate(a: argparse.Namespace) -> int:
    def to_json(c: Any) -> dict[str, Any]:
        return {
            "params": c.params,
            "errors": c.errors,
            "chi2_before": c.initial.chi2,
            "chi2_after": c.comparison.chi2,
            "dof": c.comparison.dof,
            "at_bound": c.at_bound,
            "evaluations": c.n_evaluations,
            "message": c.message,
            "model": c.model.to_dict(),
        }

    return _on_own_data(a, lambda m, t, **kw: calibrate(m, t, a.param, **kw), to_json)


def _animate(a: argparse.Namespace) -> int:
    overrides: dict[str, Any] = {}
    if a.balls is not None:
        overrides["n_balls"] = a.balls
    if a.rpm is not None:
        overrides["rpm"] = a.rpm
    model = _mill(a.mill).replace(**overrides)
    path = animate(model, a.out, seconds=a.seconds, warmup=a.warmup, fps=a.fps, slow_motion=a.slow)
    print(f"animation written to {path}")
    return 0


def _read_tracks(path: Path) -> Any:
    suffix = path.suffix.lower()
    if suffix not in (".parquet", ".csv"):
        raise invalid("tracks", str(path), "must end in .parquet or .csv")
    if not path.exists():
        raise invalid("tracks", str(path), "does not exist")
    return pl.read_parquet(path) if suffix == ".parquet" else pl.read_csv(path)


class _EventWriter:
    """Writes event batches to .parquet (incrementally with pyarrow if installed) or .csv."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.kind = path.suffix.lower()
        if self.kind not in (".parquet", ".csv"):
            raise invalid("events", str(path), "the file name must end in .parquet or .csv")
        self.rows = 0
        self._pq: Any = None
        self._frames: list[Any] = []
        self._csv: Any = None

    def write(self, batch: Any) -> None:
        self.rows += batch.num_rows
        if self.kind == ".csv":
            if self._csv is None:
                self._csv = open(self.path, "w", newline="")
                pl.DataFrame(batch).write_csv(self._csv, include_header=True)
            else:
                pl.DataFrame(batch).write_csv(self._csv, include_header=False)
            return
        try:
            import pyarrow as pa  # type: ignore[import-untyped]
            import pyarrow.parquet as pq  # type: ignore[import-untyped]
        except ImportError:
            self._frames.append(pl.DataFrame(batch))
            return
        rb = pa.record_batch(batch)
        if self._pq is None:
            self._pq = pq.ParquetWriter(self.path, rb.schema)
        self._pq.write_batch(rb)

    def close(self) -> None:
        if self._csv is not None:
            self._csv.close()
        if self._pq is not None:
            self._pq.close()
        if self._frames:
            pl.concat(self._frames).write_parquet(self.path)


def _run(a: argparse.Namespace) -> int:
    overrides: dict[str, Any] = {}
    if a.rpm is not None:
        overrides["rpm"] = a.rpm
    if a.dt is not None:
        overrides["dt"] = a.dt
    if a.frame is not None:
        overrides["frame"] = a.frame
    model = Model.paper(n_balls=a.balls, restitution=a.restitution, **overrides)
    writer = _EventWriter(a.events) if a.events is not None else None
    if writer is None:
        # Only the summary is wanted: the observers see every event, none is kept.
        run = simulate(model, a.revolutions, a.warmup, progress=a.progress)
        summary, steps, wall = run.summary, run.steps, run.wall_time_s
    else:
        t0 = time.perf_counter()
        events = stream(model, a.revolutions, a.warmup, progress=a.progress)
        try:
            for batch in events:
                writer.write(batch)
        finally:
            writer.close()
        summary, steps = events.summary(), events.simulation.step
        wall = time.perf_counter() - t0
    if a.json:
        out = {
            "summary": summary.to_dict(),
            "units": summary.units(),
            "model": model.to_dict(),
            "revolutions": a.revolutions,
            "warmup": a.warmup,
            "steps": steps,
            "wall_time_s": wall,
            "events_file": str(a.events) if writer else None,
            "events_written": writer.rows if writer else None,
        }
        print(json.dumps(_json_safe(out), indent=2, allow_nan=False))
    else:
        rate = steps / wall if wall > 0 else float("nan")
        print(
            f"PMILL: {model.n_balls} balls (n_v = {model.filling_fraction:.2f}), "
            f"Cn = {model.normal_damping:.4g} N s m^-3, {model.rpm:.4g} rpm, dt = {model.dt:g} s, "
            f"frame {model.frame}; {a.revolutions:g} revolutions after {a.warmup:g} warm-up"
        )
        print(f"{steps} steps in {wall:.2f} s wall ({rate:.3g} steps/s)")
        if writer:
            print(f"{writer.rows} events written to {a.events}")
        print(summary)
    return 0


def _drop(a: argparse.Namespace) -> int:
    overrides: dict[str, Any] = {}
    if a.dt is not None:
        overrides["dt"] = a.dt
    model = Model.paper(restitution=a.restitution, **overrides)
    r = drop_test(model, a.speed, a.surface)
    fields = {
        "impact_speed": (r.impact_speed, "m/s"),
        "surface": (r.surface, "-"),
        "restitution": (r.restitution, "-"),
        "contact_duration": (r.contact_duration, "s"),
        "peak_force": (r.peak_force, "N"),
        "max_overlap": (r.max_overlap, "m"),
        "dissipated": (r.dissipated, "J"),
    }
    if a.json:
        print(json.dumps({k: v for k, (v, _) in fields.items()}, indent=2))
    else:
        w = max(len(k) for k in fields)
        for k, (v, unit) in fields.items():
            shown = f"{v:.6g}" if isinstance(v, float) else str(v)
            print(f"{k:<{w}}  {shown:>12}  {unit}")
    return 0


def _reproduce(a: argparse.Namespace) -> int:
    kwargs: dict[str, Any] = {}
    if a.balls is not None:
        kwargs["n_balls"] = tuple(a.balls)
    t0 = time.perf_counter()
    path = reproduce(
        a.out,
        quick=a.quick,
        revolutions=a.revolutions,
        warmup=a.warmup,
        workers=a.workers,
        progress=a.progress,
        resume=not a.fresh,
        **kwargs,
    )
    print(f"claims report: {path} ({time.perf_counter() - t0:.0f} s)")
    for line in path.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| C") and len(cells) == 5:
            print(f"  {cells[0]:<4} {cells[-1].strip('*'):<15} {cells[3]}")
    return 0


def _demo(a: argparse.Namespace) -> int:
    run_demo(a.out, revolutions=a.revolutions or DEMO_REVOLUTIONS, workers=a.workers, progress=a.progress)
    return 0


def _tracks(a: argparse.Namespace) -> int:
    tr = _read_tracks(a.file)
    n = (
        a.balls
        if a.balls is not None
        else (
            None if "n_balls" in tr.columns else int(tr["ball"].n_unique()) if "ball" in tr.columns else None
        )
    )
    overrides: dict[str, Any] = {}
    if a.rpm is not None:
        overrides["rpm"] = a.rpm
    base = _mill(a.mill)
    model = base.replace(**({"n_balls": n} if n is not None else {}), **overrides)
    fit = regress(tr, model)
    # The free flights give the arm speed only against a model with every body force in
    # it: a missing drag leans on the Coriolis term. Hence the model with the law found.
    kin = kinematics(tr, fit.add_to(model))
    if a.json:
        out = {
            "terms": {k: {"coefficient": c, "error": e} for k, (c, e) in fit.terms.items()},
            "inclusion": dict(zip(fit.table["term"].to_list(), fit.table["inclusion"].to_list())),
            "expression": fit.expression(),
            "arm_speed": kin.arm_speed,
            "wall_speed": kin.wall_speed,
            "speed_ratio": kin.speed_ratio,
            "slip_factor": kin.slip_factor,
            "departures": kin.departures.height,
        }
        print(json.dumps(_json_safe(out), indent=2))
    else:
        print(fit.summary())
        print(kin.summary())
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        fit.table.write_csv(a.out / "terms.csv")
        md = a.out / "tracks.md"
        md.write_text(
            "# Camera tracks: the force the model lacks, and the mill's motion\n\n## Regression\n\n```\n"
            + fit.summary()
            + "\n```\n\n## Kinematics\n\n```\n"
            + kin.summary()
            + "\n```\n",
            encoding="utf-8",
        )
        write_html(md)
        print(f"report: {md}", file=sys.stderr if a.json else sys.stdout)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pmill`` and ``python -m pmill_rs``; returns the exit code."""
    a = _parser().parse_args(argv)
    try:
        if a.command == "run":
            return _run(a)
        if a.command == "reproduce":
            return _reproduce(a)
        if a.command == "demo":
            return _demo(a)
        if a.command == "tracks":
            return _tracks(a)
        if a.command == "animate":
            return _animate(a)
        if a.command == "template":
            return _template(a)
        if a.command == "compare":
            return _compare(a)
        if a.command == "diagnose":
            return _diagnose(a)
        if a.command == "calibrate":
            return _calibrate(a)
        return _drop(a)
    except SimulationDiverged as e:
        print(f"pmill: a run failed: {e}", file=sys.stderr)
        return EXIT_FAILED_RUN
    except PmillError as e:
        print(f"pmill: error: {e}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as e:
        print(f"pmill: error: {e}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("pmill: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    raise SystemExit(main())
