"""``pmill demo``: the whole loop on bundled measurements with a hidden effect.

The package ships ``data/demo_measurements.csv``: drop tests (restitution, contact duration
and peak force at 0.5–4 m/s on the wall and on a ball) and mill observables (slip factor,
dissipated powers, impacts per revolution) at four fillings, made once with
:mod:`pmill_rs.synthetic` by a model carrying an effect the paper's model lacks, with 3 %
noise (see :data:`DEMO_TRUTH`; :func:`make_data` rebuilds the file). The demo

1. compares the paper's model with them and shows where it fails,
2. diagnoses which effect of the catalog is missing,
3. adds it and recalibrates its parameter,
4. shows the error fall and writes a report with figures.

>>> from pmill_rs import demo
>>> result = demo.run("pmill-demo")          # doctest: +SKIP
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import polars as pl

from . import _core, synthetic
from . import measurements as _meas
from .comparison import Comparison, compare
from .diagnosis import Diagnosis, diagnose

__all__ = ["run", "data_path", "load", "make_data", "DEMO_TRUTH", "DemoResult"]

#: The hidden effect of the bundled measurements (what the demo should find).
DEMO_TRUTH: dict[str, dict[str, float]] = {"wall_damping": {"normal_damping": 1.5e9}}
#: How the bundled file was made (:func:`make_data`).
DEMO_DATA = {"n_balls": (5, 8, 11, 14), "noise": 0.03, "seed": 2026, "revolutions": 80, "warmup": 3.5}
#: Revolutions per condition of the demo's own simulations (after 3 of warm-up).
DEMO_REVOLUTIONS = 15
DEMO_WARMUP = 3


def data_path() -> Path:
    """Path of the bundled measurement file."""
    return Path(__file__).parent / "data" / "demo_measurements.csv"


def load() -> pl.DataFrame:
    """The bundled measurements, validated."""
    return _meas.load(data_path())


def make_data(path: str | Path | None = None, progress: bool | None = None) -> Path:
    """Rebuild the bundled file from :data:`DEMO_TRUTH` (a few minutes)."""
    meas = synthetic.measurements(hidden=DEMO_TRUTH, progress=progress, **DEMO_DATA)  # type: ignore[arg-type]
    return _meas.write(meas, path or data_path())


@dataclass(eq=False)
class DemoResult:
    baseline: Comparison
    diagnosis: Diagnosis
    recalibrated: Comparison | None
    report: Path
    wall_time_s: float


def run(
    out: str | Path = "pmill-demo",
    *,
    revolutions: float = DEMO_REVOLUTIONS,
    warmup: float = DEMO_WARMUP,
    workers: int = 2,
    progress: bool | None = None,
    echo: Callable[[str], Any] = print,
) -> DemoResult:
    """Run the demo, write its report under ``out`` and print a short summary with
    ``echo``. Returns the comparisons, the diagnosis and the report's path."""
    t0 = time.perf_counter()
    out = Path(out)
    meas = load()
    model = _core.Model.paper()
    n_mill = meas.filter(pl.col("n_balls").is_not_null())["n_balls"].n_unique()
    echo(
        f"pmill demo: {meas.height} bundled measurements (drop tests and {n_mill} mill fillings) of a mill "
        "whose physics is not the paper's"
    )
    echo(f"1. compare the paper's model ({revolutions:g} revolutions per condition)")
    base = compare(
        model,
        meas,
        revolutions=revolutions,
        warmup=warmup,
        workers=workers,
        progress=progress,
        name="paper's model",
    )
    echo(f"   χ²/dof = {base.chi2_dof:.3g}: the model fails. Worst rows:")
    for r in base.worst(5).iter_rows(named=True):
        echo(
            f"     {r['observable']:<17} {r['conditions']:<30} measured {r['value']:.4g} ± "
            f"{r['sigma']:.2g}, predicted {r['prediction']:.4g}  (z = {r['z']:+.1f})"
        )
    echo("2. diagnose: which effect of the catalog is missing?")
    d = diagnose(model, meas, revolutions=revolutions, warmup=warmup, workers=workers, progress=progress)
    for line in d.summary().splitlines()[2:]:
        echo("   " + line.strip())
    rec = d.best.comparison if d.best is not None else None
    echo("3. add it and recalibrate; watch the error fall:")
    h = d.history().filter(pl.col("observable") == "overall")
    for r in h.iter_rows(named=True):
        echo(f"     {r['version']:<40} χ²/dof = {r['chi2_dof']:.3g}   NRMSE = {r['nrmse']:.3g}")
    base.report(out / "baseline", title="The paper's model against the bundled measurements")
    rep = d.report(out)
    truth = ", ".join(
        f"{e}: {', '.join(f'{k} = {v:g}' for k, v in p.items())}" for e, p in DEMO_TRUTH.items()
    )
    echo(f"   (the hidden truth: {truth})")
    wall = time.perf_counter() - t0
    echo(f"4. report: {rep} (and {out / 'baseline' / 'report.md'}); {wall:.0f} s")
    return DemoResult(baseline=base, diagnosis=d, recalibrated=rec, report=rep, wall_time_s=wall)
