"""Runs on a Dask cluster (``client=``): one condition per task, the same numbers as local
threads bit for bit. A LocalCluster of two worker processes, as a real cluster would be."""

from __future__ import annotations

import numpy as np
import pytest

import pmill_rs
from pmill_rs import study
from pmill_rs.errors import InvalidParameterError

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.filterwarnings(
    "ignore::DeprecationWarning",
    "ignore::ResourceWarning",
    "ignore::UserWarning",
    "ignore::pytest.PytestUnraisableExceptionWarning",
)


@pytest.fixture(scope="module")
def client():  # type: ignore[no-untyped-def]
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as c,
    ):
        yield c


def test_sweep_of_8_conditions_equals_local_threads(client) -> None:  # type: ignore[no-untyped-def]
    kw = {
        "n_balls": (3, 4, 5, 6),
        "restitution": (0.5, 0.3),
        "revolutions": 2,
        "warmup": 1,
        "progress": False,
    }
    on_cluster = study.sweep(client=client, **kw)
    local = study.sweep(workers=2, **kw)
    assert on_cluster.table.height == 8
    assert on_cluster.table.drop("wall_time_s").equals(local.table.drop("wall_time_s"))
    for k, maps in local.maps.items():
        for name, a in maps.items():
            assert np.array_equal(np.asarray(on_cluster.maps[k][name]), np.asarray(a)), (k, name)


def test_comparison_on_the_cluster_equals_the_local_one(client) -> None:  # type: ignore[no-untyped-def]
    from pmill_rs import comparison

    meas = pmill_rs.synthetic.measurements(
        n_balls=(4, 7), revolutions=3, warmup=1, noise=0.0, seed=3, progress=False
    )
    comparison.clear_cache()
    a = pmill_rs.compare(pmill_rs.Model.paper(), meas, revolutions=3, warmup=1, progress=False, client=client)
    comparison.clear_cache()
    b = pmill_rs.compare(pmill_rs.Model.paper(), meas, revolutions=3, warmup=1, progress=False)
    assert a.table.equals(b.table) and a.chi2 == b.chi2


def test_a_client_that_is_not_one_is_refused() -> None:
    with pytest.raises(InvalidParameterError, match="client"):
        study.sweep(
            n_balls=(3,), restitution=(0.5,), revolutions=1, warmup=0, progress=False, client="localhost:8786"
        )
