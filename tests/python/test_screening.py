"""The screening's linear fit (diagnosis.screening): what a screened offset may gain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pmill_rs import diagnosis

N = 40


def test_an_unphysical_screened_offset_gains_nothing_in_every_mode() -> None:
    # The screening's linear fit: residuals that a *negative* friction would remove gain
    # nothing, not their unclipped Δχ² (heldout8 u00: five such candidates outranked the truth).
    from pmill_rs.diagnosis.screening import _Linear, _linear_fit

    spec = diagnosis.Spec("wall_friction", "friction", 0.0, 0.05, 0.0, 1.0, False)
    sig = np.linspace(1.0, 2.0, N)
    sigma = np.full(N, 0.1)
    a, err, dchi = _linear_fit(sig, -0.3 * sig, sigma, spec)
    assert a == 0.0 and dchi == 0.0 and math.copysign(1.0, dchi) == 1.0
    # Unclipped, the projection would have "gained" this much.
    assert float(np.sum((0.3 * sig / sigma) ** 2)) > 100
    # A physical offset gains its full Δχ².
    a, err, dchi = _linear_fit(sig, 0.3 * sig, sigma, spec)
    assert a == pytest.approx(0.3) and dchi == pytest.approx(float(np.sum((0.3 * sig / sigma) ** 2)))
    # _Linear.fit clips without the selection too.
    lin = _Linear.__new__(_Linear)
    lin.r_vec, lin.s_vec, lin.s_fit, lin.select = -0.3 * sig, sigma, sigma, False
    assert lin.fit(sig, spec)[2] == 0.0 and lin.fit(sig, spec)[3] == 0.0
