"""Camera tracks as measurements: the missing body force of balls in free flight, found by
weak-form sparse regression, robust to tracking noise.

>>> from pmill_rs import synthetic, tracks
>>> model = pmill_rs.Model.paper(n_balls=8)
>>> tr = synthetic.trajectory(model, lambda m: m.with_expression(
...     "drag", fx="-c*ux", fy="-c*uy", c=0.02), position_noise=20e-6)      # doctest: +SKIP
>>> fit = tracks.regress(tr, model)                                        # doctest: +SKIP
>>> print(fit); model2 = fit.add_to(model)                                 # doctest: +SKIP

Tracks
    A table of ball positions over time as a high-speed camera gives them through a
    transparent lid (5–10 kHz, tracking noise of tens of µm): ``time`` (s), ``ball``,
    ``x``, ``y`` (m) in the vial frame (origin at the vial centre, axes turning with the
    arm, +x away from the mill axis), optionally ``spin`` (rad/s, marked balls; the spin
    terms of the library need it) and the condition columns ``n_balls`` and ``rpm``: a
    table holding several fillings or speeds is regressed with one force law for all,
    each condition against the model with its own ball count and speed.

Why the weak form
    Differentiating noisy positions twice amplifies the noise by 1/h²: at 10 kHz and 20 µm
    a pointwise acceleration carries hundreds of m/s² of noise, against missing forces of
    a few m/s² (1–10 % of the centrifugal acceleration). Instead each free flight is cut
    into windows of ``window`` seconds, and the equation of motion is integrated against
    a smooth test function φ(t) = (1 − s²)⁴ (s from −1 to 1 over the window), which
    vanishes with its first three derivatives at the window's ends. Integrating by parts
    twice moves both time derivatives onto φ:

        ∫ φ ẍ dt = ∫ φ̈ x dt,     ∫ φ ẋ dt = −∫ φ' x dt,

    so positions are never differentiated. Per window and component, divided by ∫ φ dt
    (so every row is an acceleration, m/s²):

        ⟨a⟩_φ − ⟨a_model⟩_φ = Σ_k ξ_k ⟨θ_k⟩_φ

    The model's pseudo-forces in the arm frame, Ω² (r + L e_x) − 2 Ω ẑ × v (Ω the arm
    speed, L the arm radius), are affine in the state, a₀ + J_r r + J_v v, and enter
    exactly through the identities above; the map (a₀, J_r, J_v) is read from the
    engine's own frame terms (``_core.frame_map``), never re-derived here. The model's own
    body effects (``viscous_drag``, ``floor_friction``, expression effects) and the
    library terms θ_k are evaluated on states smoothed by a local quadratic fit over
    ``smooth`` samples (first derivative only) and integrated against φ, which averages
    their noise further.

Free flights
    A sample is free when the smoothed centre is clear of the wall and of every other ball
    by ``margin`` plus twice the distance travelled in one sample interval; windows lie
    wholly inside runs of free samples of one ball, ``stride`` apart.

Library (:data:`LIBRARY`)
    Vector fields with one coefficient each, named in the physics' terms: a constant force
    ``e_x``, ``e_y``; position fields ``r`` (radial), ``z×r`` (swirl), ``saddle`` (y, x)
    and ``saddle'`` (x, −y) — these four span every linear field of the position — and
    ``|r|²r``; the velocity relative to the vial's floor and air u = v − ω_rel ẑ × r
    (ω_rel = (k − 1) Ω the vial's spin in the arm frame, k the speed ratio): ``u`` (linear
    drag), ``z×u`` (a Coriolis-like force; a mis-set arm speed shows here), ``|u|u``
    (quadratic drag), ``|u|z×u``; with a ``spin`` column, ``spin*z×u`` (Magnus-like) and
    ``spin*u``. A coefficient ξ is the force per unit mass per unit of its field (SI).
    Which of them a catalog effect makes (a linear drag ``u``, a mis-set mill speed the
    frame terms, the floor friction ``u`` with ``|u|u`` bending it): :data:`CATALOG_TERMS`,
    :func:`catalog_effects`; the rest, :func:`uncatalogued`, are forces the catalog lacks,
    which :func:`pmill_rs.diagnose` with ``tracks`` reports as outside the catalog.

Selection and errors
    Rows of one flight are correlated (the windows overlap, and a flight is one
    trajectory): every standard error is cluster-robust over flights (the sandwich
    estimator). A term is kept by sequential thresholding when its t-ratio is at least
    ``t_min`` and its contribution's RMS is at least ``floor`` × the RMS of the model's own
    acceleration (below that a residual is the integrator's or the clock's, not physics).
    The selection is repeated on ``bags`` bootstrap resamples of the flights (bagging, as
    ensemble SINDy): a term's inclusion probability is the fraction of bags keeping it,
    and the terms with inclusion ≥ 0.5 are refitted on all flights for the coefficients
    and their cluster-robust errors.

:func:`pointwise_baseline` regresses the same library on pointwise second differences of
the same tracks, for comparison (``benches/tracks_bench.py``).

Modules, each layer importing only the ones above it:

- :mod:`~pmill_rs.tracks.grid` — checks of a track table, its conditions, the (time × ball)
  grid, smoothing, free flights;
- :mod:`~pmill_rs.tracks.weak_form` — the library, the model's frame terms, the test
  function, the weak-form rows (:func:`weak_rows`);
- :mod:`~pmill_rs.tracks.regression` — cluster-robust fits, bagged selection
  (:func:`regress`, :class:`TrackRegression`), the pointwise baseline;
- :mod:`~pmill_rs.tracks.motion` — the mill's motion: :func:`arm_speed`, :func:`departures`,
  :func:`kinematics`, :class:`TrackKinematics`;
- :mod:`~pmill_rs.tracks.measured` — the rows tracks add to a measurement table
  (:func:`observables`, :func:`with_tracks`).
"""

from __future__ import annotations

from .grid import _check_tracks as _check_tracks
from .grid import _condition_model as _condition_model
from .grid import _conditions as _conditions
from .grid import _free as _free
from .grid import _gaps as _gaps
from .grid import _grid as _grid
from .grid import _runs as _runs
from .grid import _sg as _sg
from .grid import _smooth as _smooth
from .grid import _windows as _windows
from .measured import observables as observables
from .measured import with_tracks as with_tracks
from .motion import STICK_PEAK as STICK_PEAK
from .motion import STICK_SHARE as STICK_SHARE
from .motion import WALL_SPEED_SYSTEMATIC as WALL_SPEED_SYSTEMATIC
from .motion import TrackKinematics as TrackKinematics
from .motion import _Departures as _Departures
from .motion import _mode as _mode
from .motion import _sticks as _sticks
from .motion import arm_speed as arm_speed
from .motion import departures as departures
from .motion import kinematics as kinematics
from .regression import (
    TrackRegression,
    pointwise_baseline,
    regress,
)
from .regression import _check_selection as _check_selection
from .regression import _cluster_fit as _cluster_fit
from .regression import _cluster_fit_scaled as _cluster_fit_scaled
from .regression import _fit as _fit
from .regression import _ms as _ms
from .regression import _select as _select
from .weak_form import (
    CATALOG_TERMS,
    LIBRARY,
    catalog_effects,
    uncatalogued,
    weak_rows,
)
from .weak_form import MIN_WINDOW_SAMPLES as MIN_WINDOW_SAMPLES
from .weak_form import PSEUDO_TERMS as PSEUDO_TERMS
from .weak_form import TEST_POWER as TEST_POWER
from .weak_form import WINDOWS as WINDOWS
from .weak_form import Field as Field
from .weak_form import _centrifugal_rms as _centrifugal_rms
from .weak_form import _extra_acceleration as _extra_acceleration
from .weak_form import _frame_map as _frame_map
from .weak_form import _FrameMap as _FrameMap
from .weak_form import _mag as _mag
from .weak_form import _noise_amplification as _noise_amplification
from .weak_form import _Rows as _Rows
from .weak_form import _test_function as _test_function

__all__ = [
    "LIBRARY",
    "CATALOG_TERMS",
    "TrackRegression",
    "regress",
    "weak_rows",
    "pointwise_baseline",
    "catalog_effects",
    "uncatalogued",
]
