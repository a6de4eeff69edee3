"""Measurement tables: loading from CSV, Parquet and DataFrames, defaults, unit conversion,
and every validation error (unknown observable, bad sigma, missing condition, wrong unit,
non-finite values), each naming the row, the column, the value and what is valid. No row
is ever dropped."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import polars as pl
import pytest

from pmill_rs import measurements
from pmill_rs.errors import InvalidParameterError, PmillError

NAN, INF = math.nan, math.inf


def good_rows() -> list[dict[str, Any]]:
    """One valid row of every observable."""
    return [
        {
            "observable": "restitution",
            "impact_speed": 2.0,
            "surface": "wall",
            "value": 0.5,
            "sigma": 0.01,
            "unit": "-",
        },
        {"observable": "contact_duration", "impact_speed": 2.0, "value": 62.5, "sigma": 0.5, "unit": "µs"},
        {
            "observable": "peak_force",
            "impact_speed": 1.0,
            "surface": "ball",
            "value": 0.9,
            "sigma": 0.01,
            "unit": "kN",
        },
        {"observable": "slip_factor", "n_balls": 8, "value": 0.6, "sigma": 0.05, "unit": "-"},
        {"observable": "power_normal", "n_balls": 8, "rpm": 250.0, "value": 2.0, "sigma": 0.1, "unit": "W"},
        {"observable": "power_tangential", "n_balls": 8, "value": 3000.0, "sigma": 100.0, "unit": "mW"},
        {
            "observable": "power_total",
            "n_balls": 8,
            "restitution_preset": 0.3,
            "value": 5.0,
            "sigma": 0.2,
            "unit": "W",
        },
        {"observable": "power_input", "n_balls": 8, "value": 5.1, "sigma": 0.3, "unit": "W"},
        {"observable": "impacts_per_rev", "n_balls": 8, "value": 400.0, "sigma": 20.0, "unit": "1/rev"},
        {
            "observable": "impact_histogram",
            "n_balls": 8,
            "energy_bin_mj": 3,
            "value": 5.0,
            "sigma": 1.0,
            "unit": "1/rev",
        },
        {"observable": "departure_angle", "n_balls": 8, "value": math.pi / 2, "sigma": 0.1, "unit": "rad"},
        {
            "observable": "reaction_fraction",
            "n_balls": 8,
            "time_s": 10800.0,
            "powder_mass_kg": 0.003,
            "value": 0.2,
            "sigma": 0.02,
            "unit": "-",
        },
        {"observable": "arm_speed", "n_balls": 8, "value": 300.0, "sigma": 0.1, "unit": "rpm"},
        {"observable": "wall_speed", "n_balls": 8, "value": -70.7, "sigma": 0.05, "unit": "rad/s"},
    ]


def frame(rows: list[dict[str, Any]]) -> pl.DataFrame:
    return pl.DataFrame(rows, infer_schema_length=None)


def test_load_every_observable_with_defaults_and_units() -> None:
    t = measurements.load(frame(good_rows()))
    assert t.height == len(good_rows())
    assert t.columns[: len(measurements.COLUMNS)] == list(measurements.COLUMNS)
    assert t["row"].to_list() == list(range(t.height))
    assert t["observable"].to_list() == [r["observable"] for r in good_rows()]
    r = {o: t.filter(pl.col("observable") == o).row(0, named=True) for o in measurements.OBSERVABLES}
    # Defaults: surface "wall" on drop tests; rpm 300 and preset 0.5 on mill rows.
    assert r["contact_duration"]["surface"] == "wall"
    assert r["peak_force"]["surface"] == "ball"
    assert r["slip_factor"]["rpm"] == 300.0 and r["slip_factor"]["restitution_preset"] == 0.5
    assert r["power_normal"]["rpm"] == 250.0
    assert r["power_total"]["restitution_preset"] == 0.3
    # Conditions an observable does not use stay null.
    assert r["restitution"]["n_balls"] is None and r["restitution"]["rpm"] is None
    # Unit conversion to the canonical unit.
    assert r["contact_duration"]["value"] == pytest.approx(62.5e-6) and r["contact_duration"][
        "sigma"
    ] == pytest.approx(0.5e-6)
    assert r["contact_duration"]["unit"] == "s"
    assert r["peak_force"]["value"] == pytest.approx(900.0) and r["peak_force"]["unit"] == "N"
    assert r["power_tangential"]["value"] == pytest.approx(3.0) and r["power_tangential"]["unit"] == "W"
    assert r["departure_angle"]["value"] == pytest.approx(90.0) and r["departure_angle"]["unit"] == "deg"
    assert r["impact_histogram"]["energy_bin_mj"] == 3
    assert r["arm_speed"]["value"] == pytest.approx(10 * math.pi) and r["arm_speed"]["unit"] == "rad/s"


def test_extra_columns_kept_and_order_preserved() -> None:
    rows = good_rows()
    for i, r in enumerate(rows):
        r["source"] = f"lab notebook p.{i}"
    t = measurements.load(frame(rows))
    assert t["source"].to_list() == [r["source"] for r in rows]


def test_csv_and_parquet_round_trip(tmp_path: Path) -> None:
    t = measurements.load(frame(good_rows()))
    for name in ("m.csv", "m.parquet"):
        p = measurements.write(t, tmp_path / name)
        back = measurements.load(p)
        assert back.equals(t), name
    # The same from a hand-written CSV with blank cells.
    csv = tmp_path / "hand.csv"
    csv.write_text(
        "observable,n_balls,impact_speed,value,sigma,unit\nrestitution,,2,0.5,0.01,-\npower_total,8,,5.0,0.2,W\n"
    )
    h = measurements.load(csv)
    assert h["n_balls"].to_list() == [None, 8]
    assert h["rpm"].to_list() == [None, 300.0]


def test_write_rejects_other_suffix(tmp_path: Path) -> None:
    with pytest.raises(InvalidParameterError, match=r"\.csv or \.parquet"):
        measurements.write(frame(good_rows()), tmp_path / "m.xlsx")


def test_bad_source() -> None:
    with pytest.raises(InvalidParameterError, match="DataFrame"):
        measurements.load(42)  # type: ignore[arg-type]
    with pytest.raises(FileNotFoundError):
        measurements.load("/nonexistent/m.csv")


def _one_bad(change: dict[str, Any], index: int = 3) -> InvalidParameterError:
    rows = good_rows()
    rows[index] = {**rows[index], **change}
    with pytest.raises(InvalidParameterError) as ei:
        measurements.load(frame(rows))
    err = ei.value
    assert isinstance(err, ValueError) and isinstance(err, PmillError)
    assert err.row == index  # type: ignore[attr-defined]
    assert f"row {index}" in str(err)
    assert err.expected and err.expected in str(err)
    return err


@pytest.mark.parametrize(
    ("index", "change", "column", "fragment"),
    [
        (3, {"observable": "slipfactor"}, "observable", "must be one of"),
        (3, {"observable": None}, "observable", "must be one of"),
        (3, {"sigma": None}, "sigma", "missing"),
        (3, {"sigma": -0.05}, "sigma", "> 0"),
        (3, {"sigma": 0.0}, "sigma", "> 0"),
        (3, {"sigma": NAN}, "sigma", "finite"),
        (3, {"sigma": INF}, "sigma", "finite"),
        (3, {"value": NAN}, "value", "finite"),
        (3, {"value": -INF}, "value", "finite"),
        (3, {"value": None}, "value", "missing"),
        (3, {"n_balls": None}, "n_balls", "needs the condition `n_balls`"),
        (0, {"impact_speed": None}, "impact_speed", "needs the condition `impact_speed`"),
        (9, {"energy_bin_mj": None}, "energy_bin_mj", "needs the condition `energy_bin_mj`"),
        (11, {"time_s": None}, "time_s", "needs the condition `time_s`"),
        (11, {"powder_mass_kg": None}, "powder_mass_kg", "needs the condition `powder_mass_kg`"),
        (3, {"unit": "W"}, "unit", "is in '-'"),
        (4, {"unit": "J"}, "unit", "is in 'W'"),
        (1, {"unit": "min"}, "unit", "is in 's'"),
        (3, {"unit": None}, "unit", "missing"),
        (3, {"n_balls": 2.5}, "n_balls", "integer"),
        (3, {"n_balls": 0}, "n_balls", "integer >= 1"),
        (3, {"rpm": -300.0}, "rpm", "> 0"),
        (3, {"restitution_preset": 0.4}, "restitution_preset", "0.5 or 0.3"),
        (0, {"impact_speed": -2.0}, "impact_speed", "> 0"),
        (0, {"impact_speed": NAN}, "impact_speed", "finite"),
        (0, {"surface": "floor"}, "surface", '"wall"'),
        (9, {"energy_bin_mj": -1}, "energy_bin_mj", "integer >= 0"),
        (11, {"powder_mass_kg": 0.0}, "powder_mass_kg", "> 0"),
    ],
)
def test_each_validation_error(index: int, change: dict[str, Any], column: str, fragment: str) -> None:
    err = _one_bad(change, index)
    assert err.field == column, str(err)
    assert f"`{column}`" in str(err)
    assert fragment in str(err), str(err)
    assert err.value is not None and err.value in str(err)


def test_all_problems_listed() -> None:
    rows = good_rows()
    rows[0]["sigma"] = -1.0
    rows[4]["unit"] = "J"
    rows[7]["observable"] = "power"
    with pytest.raises(InvalidParameterError) as ei:
        measurements.load(frame(rows))
    probs = ei.value.problems  # type: ignore[attr-defined]
    assert len(probs) == 3
    assert "3 problems" in str(ei.value)
    assert all(f"row {i}" in p for i, p in zip((0, 4, 7), probs))


def test_missing_column() -> None:
    df = frame(good_rows()).drop("sigma")
    with pytest.raises(InvalidParameterError, match="column `sigma` is missing") as ei:
        measurements.load(df)
    assert ei.value.field == "sigma"


def test_csv_errors_name_the_line(tmp_path: Path) -> None:
    csv = tmp_path / "bad.csv"
    csv.write_text("observable,n_balls,value,sigma,unit\npower_total,8,5.0,0.2,W\npower_total,8,abc,0.2,W\n")
    with pytest.raises(InvalidParameterError) as ei:
        measurements.load(csv)
    msg = str(ei.value)
    assert "bad.csv row 1, line 3" in msg and "`value` = 'abc'" in msg and "real number" in msg


def test_irrelevant_condition_kept_but_must_parse() -> None:
    rows = good_rows()
    rows[0]["rpm"] = 300.0  # a drop test ignores rpm, but the value stays in the table
    t = measurements.load(frame(rows))
    assert t["rpm"][0] == 300.0
    rows[0]["rpm"] = -1.0
    with pytest.raises(InvalidParameterError, match="does not use it"):
        measurements.load(frame(rows))


def test_own_row_ids() -> None:
    df = frame(good_rows()[:2]).with_columns(pl.Series("row", [10, 20]))
    assert measurements.load(df)["row"].to_list() == [10, 20]
    with pytest.raises(InvalidParameterError, match="unique"):
        measurements.load(frame(good_rows()[:2]).with_columns(pl.Series("row", [1, 1])))


def test_empty_table() -> None:
    t = measurements.empty()
    assert t.height == 0 and t.columns == list(measurements.COLUMNS)


def test_conditions_are_checked_against_the_model_at_load(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # A row at 40 balls in the P5's 19-ball vial fails at load, naming row, column and range.
    import pmill_rs

    t = pl.DataFrame(
        {
            "observable": ["power_total", "power_total", "restitution"],
            "n_balls": [8, 40, None],
            "impact_speed": [None, None, 2.0],
            "value": [5.0, 9.0, 0.5],
            "sigma": [0.1, 0.1, 0.01],
            "unit": ["W", "W", "-"],
        }
    )
    loaded = measurements.load(t)  # without a model: nothing to check against
    assert loaded.height == 3
    with pytest.raises(InvalidParameterError) as e:
        measurements.load(t, pmill_rs.Model.paper())
    assert e.value.field == "n_balls" and e.value.row == 1 and "1 to 19 balls" in str(e.value)  # type: ignore[attr-defined]
    # Smaller balls fit more: the same table is fine for a mill of 3 mm balls.
    measurements.load(t, pmill_rs.Model.paper(1, 0.5, ball_radius=3e-3))
    # compare refuses it before running anything.
    with pytest.raises(InvalidParameterError, match="1 to 19 balls"):
        pmill_rs.compare(pmill_rs.Model.paper(), t, progress=False)
    # A speed the model's time step cannot follow is named at load too.
    fast = pl.DataFrame(
        {
            "observable": ["power_total"],
            "n_balls": [8],
            "rpm": [20000.0],
            "value": [5.0],
            "sigma": [0.1],
            "unit": ["W"],
        }
    )
    with pytest.raises(InvalidParameterError) as e:
        measurements.load(fast, pmill_rs.Model.paper())
    assert e.value.field == "rpm" and "cannot run at this speed" in str(e.value)  # type: ignore[attr-defined]
