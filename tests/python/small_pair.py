"""The small pair case two test modules share: a wall dashpot and a wall friction hidden in
three fillings (6 balls among them, a filling that can be multistable), and the small
default-mode settings that diagnose it. ``test_determinism`` adds forward selection and one
mis-set parameter for its golden diagnosis; ``test_diagnose`` runs it as it is (two rounds
without ``select``)."""

from __future__ import annotations

from typing import Any

import pmill_rs
from pmill_rs import synthetic

HIDDEN = {"wall_damping": {"normal_damping": 1.6e9}, "wall_friction": {"friction": 0.3}}
DATA = {"n_balls": (6, 9, 12), "revolutions": 12, "noise": 0.03, "seed": 2512}
SETTINGS: dict[str, Any] = {
    "candidates": ["wall_damping", "wall_friction", "viscous_drag", "rolling_resistance"],
    "revolutions": 6,
    "warmup": 2,
    "top": 2,
    "probe_starts": 3,
    "probe_revolutions": 3,
    "ensemble_size": 3,
    "progress": False,
}


def measurements() -> pmill_rs.Measurements:
    """The pair case's synthetic table (3 % noise, a fixed seed)."""
    return synthetic.measurements(hidden=HIDDEN, progress=False, **DATA)
