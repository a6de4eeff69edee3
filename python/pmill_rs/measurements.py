"""Measurements of a real mill, in one long-form Polars table, validated.

One row is one measured number: which ``observable`` it is, the conditions it was measured
at, its ``value``, its standard uncertainty ``sigma`` (one standard deviation, same unit) and
its ``unit``. :func:`load` reads such a table from CSV, Parquet or a DataFrame and checks
every row; it raises :class:`~pmill_rs.errors.InvalidParameterError` (a ``ValueError``)
naming the row, the column, the value and what would be valid, and never drops a row.

Observables (canonical unit; conditions, ``*`` = required)

================== ======= =================================================================
observable         unit    meaning (conditions)
================== ======= =================================================================
restitution        ``-``   drop test: rebound speed / impact speed (impact_speed*, surface)
contact_duration   ``s``   drop test: duration of the contact (impact_speed*, surface)
peak_force         ``N``   drop test: largest normal force (impact_speed*, surface)
slip_factor        ``-``   f_s = 1 - D_actual / D_no_slip, the paper's Eqn 3 (mill)
power_normal       ``W``   energy dissipated in the normal dashpots per second (mill)
power_tangential   ``W``   energy dissipated tangentially per second (mill)
power_total        ``W``   total dissipated power (mill)
power_input        ``W``   work rate of the vial on the charge: a power meter's reading
                           above the mill's idle draw (Iasonna & Magini) (mill)
impacts_per_rev    1/rev   collision events per vial revolution (mill)
impact_histogram   1/rev   impacts per vial revolution whose *normal* dissipated energy
                           falls in the 1 mJ bin [k, k+1) mJ, k = ``energy_bin_mj``*
                           (the paper's Fig 6) (mill + energy_bin_mj*)
departure_angle    ``deg`` mean point where balls leave the wall: elevation up the wall at
                           the vial centre from the bottom of the charge (0°, the direction
                           away from the mill axis) to the top (180°), either side, as
                           ``study.shoulder_angle`` (mill)
reaction_fraction  ``-``   remaining Ni fraction f_Ni after milling ``time_s``* seconds with
                           ``powder_mass_kg``* of powder (the paper's Fig 1) (mill)
arm_speed          rad/s   the arm's angular speed Ω the mill actually ran at, read from
                           camera tracks (:func:`pmill_rs.tracks.observables`) (mill)
wall_speed         rad/s   the vial wall's angular speed in the arm frame, (k − 1) Ω (k the
                           speed ratio), read from camera tracks with spin (mill)
================== ======= =================================================================

"mill" conditions: ``n_balls``* (N_b, balls in the vial), ``rpm`` (arm speed, rev/min,
default 300) and ``restitution_preset`` (0.5 or 0.3, default 0.5: the paper's e = 0.5
characterisation or its e = 0.3 sensitivity case, see :func:`pmill_rs.comparison.mill_model`).
Drop-test conditions: ``impact_speed``* (m/s) and ``surface`` (``wall``: the paper's flat
plate; ``ball``: an identical free ball head on; default ``wall``).

Counting rules: ``slip_factor`` and ``departure_angle`` depend on what counts as a
departure, which the paper leaves open; the optional condition ``counting_rule`` states the
rule the measurement used (:data:`COUNTING_RULES`): ``flight`` (a contact-free flight of one
ball radius, re-armed after a quarter turn with the wall: the project's default), ``radial``
(after a wall contact, the centre moves more than one ball radius inward from the
wall-contact circle, |r| < R_v − 2R, before the next wall contact; no re-arm) or
``radial_rearm`` (the same with the quarter-turn re-arm). Empty: the model's own rule
(``Model.departure_rule``). Stating a rule on any other observable is an error: impacts per
revolution count every contact episode that ends (ball–ball and ball–wall), and the other
observables do not count anything.

Condition columns carry fixed SI units: ``impact_speed`` m/s, ``rpm`` rev/min, ``time_s``
s, ``powder_mass_kg`` kg, ``energy_bin_mj`` the bin's lower edge in mJ (an integer).
A condition an observable does not use may be present (e.g. ``rpm`` on a drop-test row); it
is kept and ignored.

``reaction_fraction`` is linked to the model by a kinetic law documented in
:mod:`pmill_rs.comparison`: f = exp(-k E), E = power_total x time_s / powder_mass_kg the energy
dissipated per kilogram of powder (J/kg) and k (kg/J) a rate constant fitted in the
comparison (a parameter of the chemistry, not of the DEM model).

Units: ``unit`` must name the observable's canonical unit or one it converts from exactly
(``ms``/``us``/``µs`` for s, ``mW``/``kW`` for W, ``kN`` for N, ``rad`` for deg; ``-``,
``1`` or ``dimensionless`` for ``-``; ``1/rev``, ``/rev``, ``rev^-1`` for 1/rev). The loaded
table holds values and sigmas in the canonical unit.

>>> import polars as pl
>>> from pmill_rs import measurements
>>> df = pl.DataFrame({"observable": ["restitution", "power_total"],
...                    "impact_speed": [2.0, None], "n_balls": [None, 8],
...                    "value": [0.5, 5.1], "sigma": [0.01, 0.3], "unit": ["-", "W"]})
>>> measurements.load(df).select("row", "observable", "surface", "rpm").rows()
[(0, 'restitution', 'wall', None), (1, 'power_total', None, 300.0)]
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Union

import polars as pl

from .errors import InvalidParameterError

__all__ = [
    "Observable",
    "template",
    "check_against",
    "OBSERVABLES",
    "CONDITIONS",
    "DROP_CONDITIONS",
    "MILL_CONDITIONS",
    "COUNTING_RULES",
    "COLUMNS",
    "load",
    "write",
    "validate",
    "empty",
]

Source = Union[str, os.PathLike, pl.DataFrame]

#: Mill conditions: one simulation per distinct combination.
MILL_CONDITIONS: tuple[str, ...] = ("n_balls", "rpm", "restitution_preset")
#: Observables whose value depends on what counts as a departure (``counting_rule``).
RULED: tuple[str, ...] = ("slip_factor", "departure_angle")

#: ``counting_rule`` values and the model fields each sets (see the module docstring);
#: ``None`` in a field means "the model's own value".
COUNTING_RULES: dict[str, dict[str, Any]] = {
    "flight": {"departure_rule": "flight"},
    "radial": {"departure_rule": "radial", "departure_rearm_angle": 0.0},
    "radial_rearm": {"departure_rule": "radial", "departure_rearm_angle": math.pi / 2},
}

#: Drop-test conditions: one drop test per distinct combination.
DROP_CONDITIONS: tuple[str, ...] = ("impact_speed", "surface")


@dataclass(frozen=True)
class Observable:
    """One observable the comparison knows."""

    name: str
    unit: str
    """Canonical unit (values are held in it)."""
    kind: str
    """``"drop"`` (a drop test) or ``"mill"`` (a mill simulation)."""
    conditions: tuple[str, ...]
    """The condition columns that identify a row of this observable."""
    required: tuple[str, ...]
    """The conditions that must be given (the others have defaults)."""
    description: str


def _obs(name: str, unit: str, kind: str, extra: tuple[str, ...], description: str) -> Observable:
    base = DROP_CONDITIONS if kind == "drop" else MILL_CONDITIONS
    req = ("impact_speed",) if kind == "drop" else ("n_balls",)
    ruled = ("counting_rule",) if name in RULED else ()
    return Observable(name, unit, kind, base + extra + ruled, req + extra, description)


#: Every observable, by name.
OBSERVABLES: dict[str, Observable] = {
    o.name: o
    for o in (
        _obs("restitution", "-", "drop", (), "drop test: coefficient of restitution e"),
        _obs("contact_duration", "s", "drop", (), "drop test: contact duration"),
        _obs("peak_force", "N", "drop", (), "drop test: peak normal force"),
        _obs("slip_factor", "-", "mill", (), "slip factor f_s = 1 - D_actual / D_no_slip (Eqn 3)"),
        _obs("power_normal", "W", "mill", (), "normal dissipated power"),
        _obs("power_tangential", "W", "mill", (), "tangential dissipated power"),
        _obs("power_total", "W", "mill", (), "total dissipated power"),
        _obs("power_input", "W", "mill", (), "work rate of the vial on the charge (power meter above idle)"),
        _obs("impacts_per_rev", "1/rev", "mill", (), "collision events per vial revolution"),
        _obs(
            "impact_histogram",
            "1/rev",
            "mill",
            ("energy_bin_mj",),
            "impacts per vial revolution with normal dissipated energy in [k, k+1) mJ, k = energy_bin_mj",
        ),
        _obs(
            "departure_angle",
            "deg",
            "mill",
            (),
            "mean departure point, elevation up the wall (0° bottom, 180° top)",
        ),
        _obs("arm_speed", "rad/s", "mill", (), "arm angular speed the mill ran at, from camera tracks"),
        _obs(
            "wall_speed",
            "rad/s",
            "mill",
            (),
            "vial wall's angular speed in the arm frame, (k - 1) Ω, from camera tracks",
        ),
        _obs(
            "reaction_fraction",
            "-",
            "mill",
            ("time_s", "powder_mass_kg"),
            "remaining Ni fraction after time_s of milling powder_mass_kg of powder (f = exp(-k E))",
        ),
    )
}


@dataclass(frozen=True)
class _Condition:
    name: str
    dtype: Any
    unit: str
    default: Any
    parse: Callable[[Any], Any]
    """Returns the parsed value or raises ValueError with what is valid."""


def _real(x: Any) -> float:
    if isinstance(x, bool):
        raise ValueError("a real number")
    if isinstance(x, str):
        x = x.strip()
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError("a real number") from None
    return v


def _positive(unit: str) -> Callable[[Any], float]:
    def parse(x: Any) -> float:
        try:
            v = _real(x)
        except ValueError:
            raise ValueError(f"must be a finite real number > 0 ({unit})") from None
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"must be finite and > 0 ({unit})")
        return v

    return parse


def _count(minimum: int, what: str) -> Callable[[Any], int]:
    def parse(x: Any) -> int:
        try:
            v = _real(x)
        except ValueError:
            raise ValueError(f"must be an integer >= {minimum} ({what})") from None
        if not (math.isfinite(v) and v == int(v) and v >= minimum):
            raise ValueError(f"must be an integer >= {minimum} ({what})")
        return int(v)

    return parse


def _preset(x: Any) -> float:
    try:
        v = _real(x)
    except ValueError:
        raise ValueError("must be 0.5 or 0.3 (the paper's restitution presets)") from None
    for p in (0.5, 0.3):
        if abs(v - p) < 1e-9:
            return p
    raise ValueError("must be 0.5 or 0.3 (the paper's restitution presets)")


def _rule(x: Any) -> str:
    s = str(x).strip().lower() if isinstance(x, str) else None
    if s not in COUNTING_RULES:
        raise ValueError(
            f"must be one of {', '.join(COUNTING_RULES)} (what counts as a departure), "
            "or empty for the model's own rule"
        )
    return s


def _surface(x: Any) -> str:
    s = str(x).strip().lower() if isinstance(x, str) else None
    if s not in ("wall", "ball"):
        raise ValueError('must be "wall" (flat plate) or "ball" (an identical free ball)')
    return s


#: Every condition column: name -> (Polars dtype, unit, default).
CONDITIONS: dict[str, _Condition] = {
    c.name: c
    for c in (
        _Condition("n_balls", pl.Int64, "-", None, _count(1, "number of balls N_b")),
        _Condition("rpm", pl.Float64, "rev/min", 300.0, _positive("rev/min, the arm speed")),
        _Condition("restitution_preset", pl.Float64, "-", 0.5, _preset),
        _Condition("impact_speed", pl.Float64, "m/s", None, _positive("m/s")),
        _Condition("surface", pl.Utf8, "-", "wall", _surface),
        _Condition("time_s", pl.Float64, "s", None, _positive("s, milling time")),
        _Condition("powder_mass_kg", pl.Float64, "kg", None, _positive("kg, powder mass")),
        _Condition("energy_bin_mj", pl.Int64, "mJ", None, _count(0, "lower edge of the 1 mJ bin, in mJ")),
        _Condition("counting_rule", pl.Utf8, "-", None, _rule),
    )
}

#: The canonical columns of a loaded table, in order (extra user columns follow).
COLUMNS: tuple[str, ...] = ("row", "observable", *CONDITIONS, "value", "sigma", "unit")

_DIMENSIONLESS = {"-": 1.0, "–": 1.0, "—": 1.0, "1": 1.0, "dimensionless": 1.0}
#: Accepted spellings of each canonical unit and their factor to it.
UNIT_ALIASES: dict[str, dict[str, float]] = {
    "-": _DIMENSIONLESS,
    "s": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "μs": 1e-6},
    "N": {"N": 1.0, "kN": 1e3},
    "W": {"W": 1.0, "mW": 1e-3, "kW": 1e3},
    "1/rev": {"1/rev": 1.0, "/rev": 1.0, "rev^-1": 1.0, "rev-1": 1.0, "impacts/rev": 1.0},
    "deg": {"deg": 1.0, "°": 1.0, "degree": 1.0, "degrees": 1.0, "rad": 180.0 / math.pi},
    "rad/s": {"rad/s": 1.0, "1/s": 1.0, "rpm": 2.0 * math.pi / 60.0, "rev/min": 2.0 * math.pi / 60.0},
}


class _Problems:
    """Collects every problem of a table, raises one error naming the first ones."""

    def __init__(self, where: str, line_offset: int | None) -> None:
        self.where = where
        self.line_offset = line_offset
        self.items: list[tuple[int | None, str | None, str, Any, str]] = []

    def add(self, row: int | None, observable: Any, column: str, value: Any, expected: str) -> None:
        self.items.append((row, observable, column, value, expected))

    def _text(self, row: int | None, observable: Any, column: str, value: Any, expected: str) -> str:
        if row is None:
            at = self.where
        else:
            line = f", line {row + self.line_offset}" if self.line_offset is not None else ""
            obs = f" (observable {observable!r})" if observable is not None else ""
            at = f"{self.where} row {row}{line}{obs}"
        return f"{at}: invalid `{column}` = {value!r}: {expected}"

    def raise_if_any(self) -> None:
        if not self.items:
            return
        lines = [self._text(*it) for it in self.items[:20]]
        more = len(self.items) - len(lines)
        msg = lines[0]
        if len(self.items) > 1:
            msg += (
                f"\n({len(self.items)} problems in all"
                + (", first 20 shown" if more > 0 else "")
                + "):\n  "
                + "\n  ".join(lines)
            )
        row, _, column, value, expected = self.items[0]
        err = InvalidParameterError(msg)
        err.field = column
        err.value = repr(value)
        err.expected = expected
        err.row = row  # type: ignore[attr-defined]
        err.problems = [self._text(*it) for it in self.items]  # type: ignore[attr-defined]
        raise err


def _missing(x: Any) -> bool:
    if x is None:
        return True
    if isinstance(x, str) and x.strip() == "":
        return True
    return False


def _read(source: Source) -> tuple[pl.DataFrame, str, int | None]:
    if isinstance(source, pl.DataFrame):
        return source, "measurements", None
    if isinstance(source, pl.LazyFrame):
        return source.collect(), "measurements", None
    if not isinstance(source, (str, os.PathLike)):
        err = InvalidParameterError(
            f"invalid parameter `measurements` = {type(source).__name__}: must be a path to a CSV or "
            "Parquet file or a polars DataFrame"
        )
        err.field, err.value, err.expected = (
            "measurements",
            type(source).__name__,
            "a path (.csv, .parquet) or a polars DataFrame",
        )
        raise err
    path = Path(source)
    suffix = path.suffix.lower()
    if not path.exists():
        raise FileNotFoundError(f"measurement file {str(path)!r} does not exist")
    if suffix == ".csv":
        # Read every cell as text so that a bad cell is reported by row, not by the CSV
        # reader's type inference (and so that "1e9" and "8" parse the same everywhere).
        # Leading lines starting with '#' are comments (the template's key to the columns).
        with open(path, encoding="utf-8", errors="replace") as fh:
            lead = 0
            for line in fh:
                if not line.startswith("#"):
                    break
                lead += 1
        df = pl.read_csv(path, infer_schema=False, null_values=[""], skip_rows=lead)
        return df, path.name, 2 + lead  # the header follows the comments
    if suffix in (".parquet", ".pq"):
        return pl.read_parquet(path), path.name, None
    err = InvalidParameterError(
        f"invalid parameter `measurements` = {str(path)!r}: the file must end in .csv or .parquet"
    )
    err.field, err.value, err.expected = "measurements", repr(str(path)), "a .csv or .parquet file"
    raise err


def load(source: Source, model: Any = None) -> pl.DataFrame:
    """Read and validate a measurement table (CSV or Parquet path, or a DataFrame); with
    ``model``, also check its conditions against that model (:func:`check_against`).

    Returns a new DataFrame with the columns :data:`COLUMNS` (``row`` is the row's position
    in the source, 0-based, unless the source has its own integer ``row`` column), followed
    by any extra columns of the source, kept unchanged. Defaults are filled in (``rpm`` 300
    and ``restitution_preset`` 0.5 on mill rows, ``surface`` "wall" on drop-test rows) and
    values and sigmas are converted to the observable's canonical unit.

    Raises ``InvalidParameterError`` for an unknown observable, a missing, zero, negative
    or non-finite ``sigma``, a missing or non-finite ``value``, a missing condition the
    observable needs or a condition outside its range, and a missing or wrong ``unit``. All
    problems are listed in the message (``err.problems``); ``err.row``, ``err.field``,
    ``err.value`` and ``err.expected`` describe the first one. No row is ever dropped.
    """
    df, where, line_offset = _read(source)
    out = _validate(df, where, line_offset)
    if model is not None:
        check_against(out, model, where=where, line_offset=line_offset)
    return out


def check_against(
    meas: pl.DataFrame, model: Any, *, where: str = "measurements", line_offset: int | None = None
) -> None:
    """Check the conditions of a loaded table against the model it will be compared with,
    before anything runs: every mill row's ``n_balls`` must fit the model's vial (at most
    ``Model.max_balls`` balls of the model's radius, 19 for the paper's P5), and the model
    at the row's ``rpm`` must be a valid model (its time step short enough for the harder
    impacts of a faster mill). Raises ``InvalidParameterError`` naming each row, the
    column, the value and the range."""
    if not (hasattr(model, "replace") and hasattr(model, "max_balls")):
        return  # not an engine model (e.g. the kinematic baseline): no vial to fill
    probs = _Problems(where, line_offset)
    mill = [o for o, ob in OBSERVABLES.items() if ob.kind == "mill"]
    rows = meas.filter(pl.col("observable").is_in(mill) & pl.col("n_balls").is_not_null())
    if rows.height:
        most = int(model.replace(n_balls=1).max_balls)
        verdicts: dict[float, str | None] = {}
        for r in rows.iter_rows(named=True):
            if int(r["n_balls"]) > most:
                probs.add(
                    int(r["row"]),
                    r["observable"],
                    "n_balls",
                    int(r["n_balls"]),
                    f"the model's vial (R_v = {model.vial_radius:g} m) holds 1 to {most} balls of radius "
                    f"{model.ball_radius:g} m",
                )
                continue
            rpm = r.get("rpm")
            if rpm is None:
                continue
            if rpm not in verdicts:
                try:
                    model.replace(n_balls=1, rpm=float(rpm))
                    verdicts[rpm] = None
                except InvalidParameterError as e:
                    verdicts[rpm] = f"the model cannot run at this speed: {getattr(e, 'expected', None) or e}"
            if verdicts[rpm] is not None:
                probs.add(int(r["row"]), r["observable"], "rpm", rpm, verdicts[rpm])
    probs.raise_if_any()


def validate(df: pl.DataFrame) -> pl.DataFrame:
    """:func:`load` for a DataFrame (the same checks and result)."""
    return load(df)


def _add_conditions(
    i: int, rec: dict[str, Any], obs: Any, probs: _Problems, out: dict[str, list[Any]]
) -> None:
    """Record ``i``'s conditions into ``out``: parsed, the observable's default where it
    uses one and the record leaves it empty, None where it does not use it."""
    oname = obs.name if obs else None
    for cname, cond in CONDITIONS.items():
        raw = rec.get(cname)
        needed = obs is not None and cname in obs.conditions
        if _missing(raw) or (isinstance(raw, float) and math.isnan(raw) and not needed):
            if needed and cname in obs.required:
                probs.add(i, oname, cname, None, f"`{oname}` needs the condition `{cname}` ({cond.unit})")
                out[cname].append(None)
            elif needed:
                out[cname].append(cond.default)
            else:
                out[cname].append(None)
            continue
        if cname == "counting_rule" and obs is not None and not needed:
            probs.add(
                i,
                oname,
                cname,
                raw,
                f"`{oname}` has no counting rule: only {', '.join(RULED)} depend on what counts as a "
                "departure (impacts per revolution count every contact episode that ends); leave it empty",
            )
            out[cname].append(None)
            continue
        try:
            out[cname].append(cond.parse(raw))
        except ValueError as e:
            if needed:
                probs.add(i, oname, cname, raw, str(e))
                out[cname].append(None)
            else:
                # A condition this observable does not use is kept as given, but it
                # must still be readable so that the column has one type.
                probs.add(i, oname, cname, raw, f"{e} (or empty: `{oname}` does not use it)")
                out[cname].append(None)


def _add_measured(i: int, rec: dict[str, Any], obs: Any, probs: _Problems, out: dict[str, list[Any]]) -> None:
    """Record ``i``'s unit, value and sigma into ``out``, converted to the observable's
    unit (SI)."""
    oname = obs.name if obs else None
    unit = rec["unit"]
    factor = 1.0
    if _missing(unit):
        probs.add(i, oname, "unit", unit, f"missing: `{oname}` is in {obs.unit!r}" if obs else "missing")
        out["unit"].append(None)
    else:
        u = str(unit).strip()
        if obs is not None:
            aliases = UNIT_ALIASES[obs.unit]
            if u in aliases:
                factor = aliases[u]
            else:
                probs.add(
                    i,
                    oname,
                    "unit",
                    unit,
                    f"`{oname}` is in {obs.unit!r} (accepted: {', '.join(repr(a) for a in aliases)})",
                )
        out["unit"].append(obs.unit if obs is not None else u)
    for col in ("value", "sigma"):
        raw = rec[col]
        v: float | None
        if _missing(raw):
            probs.add(
                i,
                oname,
                col,
                raw,
                "missing"
                + (": every measurement needs a standard uncertainty > 0" if col == "sigma" else ""),
            )
            v = None
        else:
            try:
                v = _real(raw)
            except ValueError:
                probs.add(i, oname, col, raw, "must be a real number")
                v = None
            else:
                if not math.isfinite(v):
                    probs.add(i, oname, col, raw, "must be finite")
                elif col == "sigma" and v <= 0:
                    probs.add(
                        i,
                        oname,
                        col,
                        raw,
                        "must be > 0 (a standard uncertainty; zero would make the row infinitely certain)",
                    )
                v = v * factor
        out[col].append(v)


def _validate(df: pl.DataFrame, where: str, line_offset: int | None) -> pl.DataFrame:
    probs = _Problems(where, line_offset)
    for col in ("observable", "value", "sigma", "unit"):
        if col not in df.columns:
            probs.add(
                None,
                None,
                col,
                None,
                f"the column `{col}` is missing (columns: {', '.join(df.columns) or 'none'})",
            )
    probs.raise_if_any()
    known = set(COLUMNS)
    extra = [c for c in df.columns if c not in known]
    has_row = "row" in df.columns
    records = df.to_dicts()
    out: dict[str, list[Any]] = {c: [] for c in COLUMNS}
    seen_rows: set[int] = set()
    for i, rec in enumerate(records):
        # Row id.
        rid = i
        if has_row:
            r = rec["row"]
            try:
                rv = _real(r)
                if not (math.isfinite(rv) and rv == int(rv) and rv >= 0):
                    raise ValueError
                rid = int(rv)
            except (ValueError, TypeError):
                probs.add(i, rec.get("observable"), "row", r, "must be a non-negative integer (the row's id)")
            if rid in seen_rows:
                probs.add(i, rec.get("observable"), "row", r, "row ids must be unique")
            seen_rows.add(rid)
        out["row"].append(rid)

        # Observable.
        name = rec["observable"]
        obs = OBSERVABLES.get(name.strip()) if isinstance(name, str) else None
        if obs is None:
            probs.add(i, None, "observable", name, f"must be one of: {', '.join(OBSERVABLES)}")
        out["observable"].append(obs.name if obs else name)
        _add_conditions(i, rec, obs, probs, out)
        _add_measured(i, rec, obs, probs, out)
    probs.raise_if_any()
    schema: dict[str, Any] = {"row": pl.Int64, "observable": pl.Utf8}
    schema.update({c: cond.dtype for c, cond in CONDITIONS.items()})
    schema.update({"value": pl.Float64, "sigma": pl.Float64, "unit": pl.Utf8})
    table = pl.DataFrame(out, schema=schema)
    if extra:
        table = pl.concat([table, df.select(extra)], how="horizontal")
    return table


def empty() -> pl.DataFrame:
    """An empty table with the canonical columns and types."""
    return load(
        pl.DataFrame(
            {"observable": [], "value": [], "sigma": [], "unit": []},
            schema={"observable": pl.Utf8, "value": pl.Float64, "sigma": pl.Float64, "unit": pl.Utf8},
        )
    )


def write(measurements: pl.DataFrame, path: str | os.PathLike) -> Path:
    """Validate ``measurements`` (as :func:`load`) and write them to ``path``: CSV if it
    ends in ``.csv``, Parquet if in ``.parquet``. :func:`load` reads the file back to the
    same table. Returns the path."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".csv", ".parquet", ".pq"):
        err = InvalidParameterError(f"invalid parameter `path` = {str(p)!r}: must end in .csv or .parquet")
        err.field, err.value, err.expected = "path", repr(str(p)), "a .csv or .parquet file name"
        raise err
    table = load(measurements)
    p.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".csv":
        table.write_csv(p)
    else:
        table.write_parquet(p)
    return p


def _is_number(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


#: One plausible example row per observable for :func:`template` (conditions, value, sigma,
#: unit): the paper's P5 at 300 rpm, e = 0.5.
_EXAMPLES: dict[str, tuple[dict[str, Any], float, float, str]] = {
    "restitution": ({"impact_speed": 2.0, "surface": "wall"}, 0.506, 0.01, "-"),
    "contact_duration": ({"impact_speed": 2.0, "surface": "wall"}, 62.5, 1.0, "us"),
    "peak_force": ({"impact_speed": 2.0, "surface": "wall"}, 1750.0, 50.0, "N"),
    "slip_factor": ({"n_balls": 8, "rpm": 300.0}, 0.45, 0.02, "-"),
    "power_normal": ({"n_balls": 8, "rpm": 300.0}, 8.0, 0.3, "W"),
    "power_tangential": ({"n_balls": 8, "rpm": 300.0}, 4.0, 0.2, "W"),
    "power_total": ({"n_balls": 8, "rpm": 300.0}, 12.0, 0.4, "W"),
    "power_input": ({"n_balls": 8, "rpm": 300.0}, 12.0, 0.4, "W"),
    "impacts_per_rev": ({"n_balls": 8, "rpm": 300.0}, 40.0, 2.0, "1/rev"),
    "impact_histogram": ({"n_balls": 8, "rpm": 300.0, "energy_bin_mj": 2}, 3.0, 0.5, "1/rev"),
    "departure_angle": ({"n_balls": 8, "rpm": 300.0}, 110.0, 5.0, "deg"),
    "arm_speed": ({"n_balls": 8, "rpm": 300.0}, 31.4, 0.1, "rad/s"),
    "wall_speed": ({"n_balls": 8, "rpm": 300.0}, -70.7, 0.3, "rad/s"),
    "reaction_fraction": (
        {"n_balls": 8, "rpm": 300.0, "time_s": 3600.0, "powder_mass_kg": 0.01},
        0.5,
        0.05,
        "-",
    ),
}


def template() -> str:
    """A measurement table template as CSV text: a comment block naming every observable,
    its canonical unit, the units accepted for it and its conditions (``*`` required),
    then one example row per observable. :func:`load` reads it back as it stands; replace
    the example rows by measured ones (``pmill template > mine.csv``)."""
    conds = [c for c in CONDITIONS]
    lines = [
        "# pmill_rs measurement table: one row per measured number (SI units unless the unit column "
        "says otherwise).",
        "# Columns: row (an id), observable, the conditions, value, sigma (one standard uncertainty, "
        "same unit), unit.",
        "# Condition units: " + ", ".join(f"{c} [{CONDITIONS[c].unit}]" for c in conds) + ".",
        "# Observables (unit; accepted units; conditions, * required):",
    ]
    for name, o in OBSERVABLES.items():
        accepted = ", ".join(UNIT_ALIASES.get(o.unit, {o.unit: 1.0}))
        cs = ", ".join(c + ("*" if c in o.required else "") for c in o.conditions)
        lines.append(f"#   {name}: {o.unit}; {accepted}; {cs}. {o.description}")
    header = ["row", "observable", *conds, "value", "sigma", "unit"]
    lines.append(",".join(header))
    for k, name in enumerate(OBSERVABLES, start=1):
        cond, value, sigma, unit = _EXAMPLES[name]
        cells = (
            [str(k), name]
            + [("" if cond.get(c) is None else str(cond[c])) for c in conds]
            + [repr(value), repr(sigma), unit]
        )
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"
