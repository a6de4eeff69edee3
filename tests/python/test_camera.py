"""The camera tracks as an experiment of their own weight (pmill_rs.diagnosis.camera): a
candidate whose force the tracks cannot show at any value is refuted, a contact effect is
refuted beside a body force the tracks show and another candidate explains, and a drag's
value is measured by the tracks."""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import polars as pl
import pytest

import pmill_rs
from pmill_rs import synthetic
from pmill_rs.diagnosis import camera, rivals
from pmill_rs.diagnosis.candidates import candidate_specs

MODEL = pmill_rs.Model.paper()
SPECS = {s.effect: s for s in candidate_specs(MODEL, None, False)}


@functools.cache
def tracks_with(effect: str | None, value: float = 0.0) -> pl.DataFrame:
    """0.25 s at 10 kHz of 6 and 10 balls at 250 rpm, 20 µm noise, with a hidden catalog
    effect (None: the plain model)."""
    parts = []
    for n in (6, 10):
        m = pmill_rs.Model.paper(n_balls=n, rpm=250.0)
        hidden = None if effect is None else (lambda mm, e=effect, v=value: _with(mm, e, v))
        t = synthetic.trajectory(
            m, hidden, revolutions=0.25 / m.revolution_period, warmup=3, position_noise=20e-6, seed=n
        )
        parts.append(t.with_columns(pl.lit(n).alias("n_balls"), pl.lit(250.0).alias("rpm")))
    return pl.concat(parts)


def _with(m, effect: str, value: float):
    param = {"viscous_drag": "coefficient", "floor_friction": "friction"}[effect]
    return m.with_effect(effect, **{param: value})


def candidate(effect: str, value: float, error: float) -> SimpleNamespace:
    return SimpleNamespace(effect=effect, spec=SPECS[effect], value=value, error=error, refined=True)


def test_a_drag_is_measured_and_a_floor_friction_refuted_by_tracks_of_a_drag() -> None:
    tr = tracks_with("viscous_drag", 0.1)
    out = camera.track_tests(
        tr,
        MODEL,
        [
            candidate("floor_friction", 0.5, 0.3),
            candidate("viscous_drag", 0.07, 0.02),
            candidate("rolling_resistance", 0.05, 0.02),
        ],
    )
    drag, floor, roll = out["viscous_drag"], out["floor_friction"], out["rolling_resistance"]
    # The drag at its mill value (−30 %) leaves a force; the tracks' value is the truth.
    assert drag.seen and not drag.refuted
    assert drag.value == pytest.approx(0.1, rel=0.02) and 0 < drag.error < 0.005
    # No floor friction makes a force linear in the slip over the tracks' speeds.
    assert floor.seen and floor.refuted.startswith("the camera tracks refute it") and floor.left
    # A rolling resistance acts only in contact: it cannot make the force the drag explains.
    assert not roll.seen and "viscous_drag explains" in roll.refuted


def test_a_floor_friction_is_explained_and_a_drag_refuted_by_tracks_of_a_floor_friction() -> None:
    tr = tracks_with("floor_friction", 0.5)
    out = camera.track_tests(
        tr, MODEL, [candidate("floor_friction", 0.4, 0.1), candidate("viscous_drag", 0.05, 0.02)]
    )
    floor, drag = out["floor_friction"], out["viscous_drag"]
    assert floor.seen and not floor.refuted and floor.best == pytest.approx(0.5, rel=0.05)
    assert drag.seen and drag.refuted and "|u|u" in drag.left
    # The friction's force is linear in μ, and so is the u term of the regression: the tracks
    # measure μ where that term vanishes (checked: the regression there selects nothing).
    assert floor.value == pytest.approx(0.5, rel=0.05) and 0 < floor.error < 0.1


def test_plain_tracks_put_a_drag_claim_at_its_null_and_leave_contact_effects_alone() -> None:
    tr = tracks_with(None)
    out = camera.track_tests(
        tr, MODEL, [candidate("viscous_drag", 0.05, 0.02), candidate("wall_friction", 0.4, 0.1)]
    )
    drag, wall = out["viscous_drag"], out["wall_friction"]
    assert drag.seen and not drag.refuted and drag.value == 0.0 and 0 < drag.error < 0.005
    assert not wall.seen and not wall.refuted
    # The tracks alone put it at its null, however far the mill fit: its gain comes from
    # something else. A drag the tracks measure at 0.2 is not at its null.
    rec = SimpleNamespace(error_scale=1.0)
    assert camera.at_null(drag, SimpleNamespace(value=0.05, error=0.02, robustness=rec), 0.0)
    assert camera.at_null(drag, SimpleNamespace(value=0.3, error=0.01, robustness=rec), 0.0)
    measured = camera.TrackTest("viscous_drag", seen=True, best=0.2, value=0.2, error=0.0003)
    assert not camera.at_null(measured, SimpleNamespace(value=0.149, error=0.034, robustness=rec), 0.0)
    # Without tracks nothing is tested.
    assert camera.track_tests(None, MODEL, [candidate("viscous_drag", 0.05, 0.02)]) == {}


def test_two_measurements_combine_by_precision_and_disagreeing_ones_do_not() -> None:
    v, e = camera.combined(0.149, 0.034, 0.2, 0.0003)
    assert v == pytest.approx(0.2 - 0.051 * 0.0003**2 / (0.034**2 + 0.0003**2), rel=1e-12)
    assert e == pytest.approx(1 / math.sqrt(1 / 0.034**2 + 1 / 0.0003**2), rel=1e-12)
    assert camera.combined(0.10, 0.01, 0.2, 0.0003) is None  # 10 errors apart
    assert camera.combined(0.1, 0.0, 0.2, 0.01) is None and camera.combined(math.nan, 1, 0.2, 0.01) is None


def test_claim_values_take_the_tracks_measurement_and_say_so() -> None:
    t = camera.TrackTest("viscous_drag", seen=True, best=0.2, value=0.2, error=0.0003)
    c = SimpleNamespace(
        effect="viscous_drag", path="viscous_drag.coefficient", robustness=SimpleNamespace(camera=t)
    )
    values, errors = {c.path: 0.149}, {c.path: 0.034}
    clauses = camera.with_track_values([c], values, errors)
    assert values[c.path] == pytest.approx(0.2, abs=1e-5) and errors[c.path] < 0.0003
    assert clauses[c.path] == (
        "; viscous_drag's value is the camera tracks' (0.2 ± 0.0003) and the mill rows'"
        " (0.149 ± 0.034) together"
    )
    values, errors = {c.path: 0.10}, {c.path: 0.01}
    assert "more than 3 errors apart" in camera.with_track_values([c], values, errors)[c.path]
    assert values[c.path] == 0.10


def test_a_rival_the_tracks_refute_is_no_a_or_b_with_the_lead() -> None:
    def rec(passes: bool, refuted: str = "") -> SimpleNamespace:
        return SimpleNamespace(passes=passes, refuted_by_tracks=bool(refuted), jitter=1.0)

    lead = SimpleNamespace(effect="viscous_drag", robustness=rec(True))
    fragile = SimpleNamespace(effect="floor_friction", robustness=rec(False))
    refuted = SimpleNamespace(effect="floor_friction", robustness=rec(False, "refuted"))
    gain = {id(lead): 25.0, id(fragile): 25.3, id(refuted): 25.3}.__getitem__

    def g(c):
        return gain(id(c))

    assert rivals.outranked(lead, [lead, fragile], g) == [fragile]
    assert rivals.outranked(lead, [lead, refuted], g) == []


def test_the_tracks_alone_measure_a_drag_or_a_floor_friction_and_nothing_in_plain_tracks() -> None:
    specs = list(SPECS.values())
    # A drag: measured where its term vanishes, 100s of errors from none; the floor friction
    # leaves |u|u at every value (refuted), so it is the only one.
    ((sp, t),) = camera.led(tracks_with("viscous_drag", 0.1), MODEL, specs)
    assert sp.effect == "viscous_drag" and t.value == pytest.approx(0.1, rel=0.02)
    assert 0 < t.error and abs(t.value) / t.error > camera.LED_Z
    ((sp, t),) = camera.led(tracks_with("floor_friction", 0.5), MODEL, specs)
    assert sp.effect == "floor_friction" and t.value == pytest.approx(0.5, rel=0.05)
    # Without the drag among the candidates a floor friction does not stand in for it.
    assert camera.led(tracks_with("viscous_drag", 0.1), MODEL, [SPECS["floor_friction"]]) == []
    # Plain tracks show no force; without tracks nothing is measured.
    assert camera.led(tracks_with(None), MODEL, specs) == []
    assert camera.led(None, MODEL, specs) == []


def test_the_tracks_measure_a_drag_past_the_end_of_its_search_range() -> None:
    # The search range (of the mill rows) ends at 0.3 N s/m; the catalog accepts up to 10.
    # A drag of 0.4 is measured where its term vanishes, not lost at the range's end.
    sp0 = SPECS["viscous_drag"]
    assert sp0.upper < 0.4
    ((sp, t),) = camera.led(tracks_with("viscous_drag", 0.4), MODEL, list(SPECS.values()))
    assert sp is sp0 and t.value == pytest.approx(0.4, rel=0.02) and t.value > sp0.upper
    assert 0 < t.error and t.value / t.error > camera.LED_Z


def _fake_ctx(found_tracks: pl.DataFrame, scores: list[tuple[float, float]]) -> SimpleNamespace:
    """A diagnosis context whose two mill comparisons (the model as given, then with the
    effect) score ``scores``: (plain χ², S) each, over three rows."""
    it = iter(SimpleNamespace(plain_chi2=p, chi2=s) for p, s in scores)
    return SimpleNamespace(
        tracks=found_tracks,
        model=MODEL,
        say=lambda *_: None,
        settings=SimpleNamespace(threshold=10.0),
        comparisons=lambda ms: [SimpleNamespace(used=pl.DataFrame({"row": [0, 1, 2]})) for _ in ms],
        score=lambda comp, scored: next(it),
    )


def test_a_measured_effect_joins_the_model_unless_the_mill_rows_refuse_it(monkeypatch) -> None:
    from pmill_rs.diagnosis import measured
    from pmill_rs.params import get_param

    tr = tracks_with("viscous_drag", 0.1)
    found = camera.led(tr, MODEL, list(SPECS.values()))
    monkeypatch.setattr(measured._camera, "led", lambda *_: found)
    specs = list(SPECS.values())
    # Their plain χ² rises: a claim that raises χ²/dof is none, the model stays as given.
    ctx = _fake_ctx(tr, [(10.0, 20.0), (10.5, 19.0)])
    left, m = measured.measured_step(ctx, specs)
    assert m.refused == "their χ² rises (10 → 10.5)" and ctx.model is MODEL and left == specs
    # Their score rises by the claim threshold.
    ctx = _fake_ctx(tr, [(10.0, 20.0), (9.0, 31.0)])
    assert measured.measured_step(ctx, specs)[1].refused == "their score rises by 11.0 ≥ 10"
    # Neither: claimed at the tracks' value, and the rounds run on top of it without it.
    ctx = _fake_ctx(tr, [(10.0, 20.0), (9.0, 25.0)])
    left, m = measured.measured_step(ctx, specs)
    assert not m.refused and m.given is MODEL and m.value == found[0][1].value
    assert get_param(ctx.model, "viscous_drag.coefficient") == m.value
    assert [s.effect for s in left] == [s.effect for s in specs if s.effect != "viscous_drag"]
    assert m.claim == measured.Claim("viscous_drag", "viscous_drag.coefficient", m.value, m.error, "effect")
    z = m.value / m.error
    assert m.clause() == (
        f"missing effect measured by the camera tracks: viscous_drag with viscous_drag.coefficient ="
        f" {m.value:.4g} ± {m.error:.2g} ({z:.0f} of their errors from none; nothing else left in free"
        " flight); the table's rows at that value: χ²/dof 3.33 → 3, score -5.0: they do not refuse it"
    )
    # Every set of the probabilities found on top of it holds it.
    p = pl.DataFrame(
        {"set": ["nothing missing", "wall_damping"], "k": [0, 1], "members": [[], ["wall_damping"]]}
    )
    shown = measured.with_measured(p, m)
    assert shown["set"].to_list() == ["viscous_drag", "viscous_drag + wall_damping"]
    assert shown["members"].to_list() == [["viscous_drag"], ["viscous_drag", "wall_damping"]]
    assert shown["k"].to_list() == [1, 2]
    assert measured.with_measured(p, None) is p
    # One candidate only: the rounds need it, nothing is measured before them.
    assert measured.measured_step(_fake_ctx(tr, []), [SPECS["viscous_drag"]]) == (
        [SPECS["viscous_drag"]],
        None,
    )


def test_diagnose_claims_the_drag_the_tracks_measure_and_a_wall_dashpot_on_top_of_it() -> None:
    # Drop tests of a hidden wall dashpot beside tracks of a viscous drag 0.1 (whose speeds
    # join the table as mill rows). The tracks measure the drag before the rounds; the
    # rounds then find the dashpot on top of it.
    meas = synthetic.measurements(
        hidden={"wall_damping": {"normal_damping": 2e9}}, n_balls=(), noise=0.02, seed=3
    )
    d = pmill_rs.diagnose(
        MODEL,
        meas,
        tracks=tracks_with("viscous_drag", 0.1),
        candidates=["wall_damping", "viscous_drag", "floor_friction"],
        ensemble=None,
        revolutions=2,
        warmup=1,
        progress=False,
    )
    assert [c.effect for c in d.claimed] == ["viscous_drag", "wall_damping"], d.verdict
    drag, dashpot = d.claimed
    assert drag.value == pytest.approx(0.1, rel=0.02) and drag.value == d.measured.value
    assert dashpot.value == pytest.approx(2e9, rel=0.15)
    assert d.model is MODEL and d.measured.given is MODEL and not d.measured.refused
    assert d.verdict.startswith(
        "missing effect measured by the camera tracks: viscous_drag with viscous_drag.coefficient = "
    ), d.verdict
    assert "; on top of it: missing effect: wall_damping with wall_damping.normal_damping = " in d.verdict
    assert all("viscous_drag" in m for m in d.probabilities["members"].to_list())
    assert d.to_dict()["measured"]["value"] == drag.value
    # The report's sentence says how it is known and what would change it.
    from pmill_rs.diagnosis.report import claim_sentences

    first, second = claim_sentences(d)
    assert first.startswith("viscous_drag is missing: ") and "measured by the camera tracks" in first
    assert second.startswith("wall_damping is missing: ") and "ΔBIC" in second
