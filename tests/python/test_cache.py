"""The on-disk cache of finished conditions (``cache_dir=``): a second run reads every
condition back (Parquet tables and arrays, scalars to the bit) instead of simulating it, and
gives the same results."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pmill_rs
from pmill_rs import predictions as comparison
from pmill_rs import study


def _no_simulation(*args, **kwargs):  # type: ignore[no-untyped-def]
    raise AssertionError("simulated although cached")


def test_a_cached_sweep_is_read_back_equal(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    kw = {
        "n_balls": (3, 5),
        "restitution": (0.5,),
        "revolutions": 2,
        "warmup": 1,
        "progress": False,
        "trajectory_every": 500,
    }
    first = study.sweep(cache_dir=tmp_path / "c", **kw)
    entries = sorted((tmp_path / "c").iterdir())
    assert len(entries) == 2 and all(
        (e / "meta.json").exists() and list(e.glob("*.parquet")) for e in entries
    )
    monkeypatch.setattr(study, "_run_condition", _no_simulation)
    again = study.sweep(cache_dir=tmp_path / "c", **kw)
    assert again.table.equals(first.table)
    for k in first.maps:
        for name, v in first.maps[k].items():
            w = again.maps[k][name]
            assert type(w) is type(v) and np.array_equal(np.asarray(w), np.asarray(v)), (k, name)
            if isinstance(v, np.ndarray):
                assert w.dtype == v.dtype and w.shape == v.shape
        for name, v in first.histograms[k].items():
            assert np.array_equal(np.asarray(again.histograms[k][name]), np.asarray(v))
        assert again.departures[k].equals(first.departures[k])
        assert again.trajectories[k].equals(first.trajectories[k])
    # Another setting is another entry: it runs.
    with pytest.raises(AssertionError, match="cached"):
        study.sweep(cache_dir=tmp_path / "c", **{**kw, "revolutions": 3})


def test_cached_mill_runs_of_a_comparison(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    meas = pmill_rs.synthetic.measurements(
        n_balls=(4, 7), revolutions=3, warmup=1, noise=0.0, seed=5, progress=False
    )
    comparison.clear_cache()
    a = pmill_rs.compare(
        pmill_rs.Model.paper(), meas, revolutions=3, warmup=1, progress=False, cache_dir=tmp_path / "c"
    )
    comparison.clear_cache()
    monkeypatch.setattr(comparison, "_run_mill", _no_simulation)
    b = pmill_rs.compare(
        pmill_rs.Model.paper(), meas, revolutions=3, warmup=1, progress=False, cache_dir=tmp_path / "c"
    )
    assert a.table.equals(b.table) and a.chi2 == b.chi2
    # An effect makes another model: never served from the plain model's entry.
    comparison.clear_cache()
    with pytest.raises(AssertionError, match="cached"):
        pmill_rs.compare(
            pmill_rs.Model.paper().with_effect("viscous_drag"),
            meas,
            revolutions=3,
            warmup=1,
            progress=False,
            cache_dir=tmp_path / "c",
        )
