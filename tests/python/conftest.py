"""Shared fixtures: short runs of the paper's mill (a few revolutions, few balls) so that the
whole default suite stays well under a few minutes on two cores."""

from __future__ import annotations

import pytest

import pmill_rs


@pytest.fixture(scope="session")
def model() -> pmill_rs.Model:
    """The paper's P5 preset with 8 balls, e = 0.5."""
    return pmill_rs.Model.paper(n_balls=8, restitution=0.5)


@pytest.fixture(scope="session")
def short_run(model: pmill_rs.Model) -> pmill_rs.Run:
    """Two recorded revolutions after one of warm-up, events kept (about 0.1 s of work)."""
    return pmill_rs.simulate(model, revolutions=2, warmup=1, keep_events=True, progress=False)
