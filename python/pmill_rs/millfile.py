"""Mill description files: a :class:`~pmill_rs.Model` as TOML (SI units).

A file names the mill, the balls, the contact law, the counting rules and the effects, in
sections whose keys are the model's fields::

    [mill]                     # the planetary mill
    arm_radius = 0.122         # m, mill axis to vial axis
    rpm = 300                  # or arm_speed in rad/s
    speed_ratio = -1.25        # vial turns at k·Ω absolute
    vial_radius = 0.032        # m
    spin_up_time = 0.0         # s

    [balls]
    count = 8
    radius = 0.00635           # m
    density = 7800.0           # kg/m^3

    [contact]                  # the paper's law, ball-ball and ball-wall alike
    normal_stiffness = 3.25e13 # N m^-3 (on overlap volume)
    normal_damping = 7e8       # N s m^-3 (on contact area)
    tangential_stiffness = 1.73e7
    tangential_damping = 460.0
    friction = 0.65

    [effects.wall_damping]     # any effect of pmill_rs.effects.catalog(), its parameters
    normal_damping = 1.3e9

Sections ``[run]`` (dt, frame, start), ``[counting]`` (departure_rule, departure_depth,
departure_min_flight, departure_rearm_time, departure_rearm_angle), ``[recording]``
(map_bins, histogram_bin, histogram_bins, max_overlap_fraction) and
``[expressions.NAME]`` (``kind`` "body" with ``fx``, ``fy``, ``torque``, or "contact" with
``normal``, ``tangential``; ``params`` an inline table) complete it. A key left out keeps the paper's
value. ``dumps`` writes every field, so that ``loads(dumps(m)) == m`` exactly (floats are
written with the shortest digits that read back to the same bits).

Errors are :class:`~pmill_rs.InvalidParameterError` naming the key as ``section.key``, the
value, what is valid and the line of the file. ``mills/p5.toml`` in the package is the
paper's Fritsch Pulverisette 5 (:func:`preset`).
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

from ._core import InvalidParameterError, Model
from .errors import invalid

__all__ = ["loads", "load", "dumps", "dump", "from_source", "preset", "SECTIONS", "PRESETS"]

#: Section → {key in the file: Model field}.
SECTIONS: dict[str, dict[str, str]] = {
    "mill": {
        "arm_radius": "arm_radius",
        "arm_speed": "arm_speed",
        "rpm": "rpm",
        "speed_ratio": "speed_ratio",
        "vial_radius": "vial_radius",
        "spin_up_time": "spin_up_time",
    },
    "balls": {"count": "n_balls", "radius": "ball_radius", "density": "ball_density"},
    "contact": {
        k: k
        for k in (
            "normal_stiffness",
            "normal_damping",
            "tangential_stiffness",
            "tangential_damping",
            "friction",
        )
    },
    "run": {"dt": "dt", "frame": "frame", "start": "start"},
    "counting": {
        k: k
        for k in (
            "departure_rule",
            "departure_depth",
            "departure_min_flight",
            "departure_rearm_time",
            "departure_rearm_angle",
        )
    },
    "recording": {k: k for k in ("map_bins", "histogram_bin", "histogram_bins", "max_overlap_fraction")},
}
_TABLES = ("effects", "expressions")

#: Shipped mill descriptions, by name: only mills whose geometry a cited source documents.
PRESETS: dict[str, str] = {"p5": "Fritsch Pulverisette 5 as in Dallimore & McCormick (the paper's Table 1)"}

_MILLS = Path(__file__).parent / "mills"


def _line_of(text: str, section: str, key: str | None) -> int | None:
    """The 1-based line of ``key`` in ``[section]`` (or of the section header)."""
    current = None
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        head = re.fullmatch(r"\[\s*([^\]]+?)\s*\]", line)
        if head:
            current = head.group(1).replace(" ", "")
            if key is None and current == section:
                return n
            continue
        if current == section and key is not None and re.match(rf"^\"?{re.escape(key)}\"?\s*=", line):
            return n
    return None


def _where(text: str, source: str, section: str, key: str | None) -> str:
    n = _line_of(text, section, key)
    return f" ({source}, line {n})" if n is not None else f" ({source})"


def loads(text: str, *, source: str = "<string>") -> Model:
    """The model a TOML mill description ``text`` gives (see the module docs)."""
    if not isinstance(text, str):
        raise invalid("mill file", type(text).__name__, "must be TOML text (str)")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise invalid("mill file", source, f"is not valid TOML: {e}") from None
    fields: dict[str, Any] = {}
    where: dict[str, tuple[str, str | None]] = {}
    for section, body in doc.items():
        if section in _TABLES:
            if not isinstance(body, dict) or not all(isinstance(v, dict) for v in body.values()):
                raise invalid(
                    section, body, f"must be tables [{section}.NAME]{_where(text, source, section, None)}"
                )
            continue
        keys = SECTIONS.get(section)
        if keys is None:
            raise invalid(
                "mill file",
                f"[{section}]",
                "is not a section; valid: "
                f"{', '.join(['[' + s + ']' for s in SECTIONS] + ['[effects.NAME]', '[expressions.NAME]'])}"
                f"{_where(text, source, section, None)}",
            )
        if not isinstance(body, dict):
            raise invalid(section, body, f"must be a table [{section}]{_where(text, source, section, None)}")
        for key, value in body.items():
            field = keys.get(key)
            if field is None:
                raise invalid(
                    f"{section}.{key}",
                    value,
                    f"is not a key of [{section}]; valid: "
                    f"{', '.join(keys)}{_where(text, source, section, key)}",
                )
            fields[field] = value
            where[field] = (section, key)
    if "rpm" in fields and "arm_speed" in fields:
        raise invalid(
            "mill.rpm",
            fields["rpm"],
            "give either mill.arm_speed (rad/s) or mill.rpm (rev/min), not "
            f"both{_where(text, source, 'mill', 'rpm')}",
        )
    effects = {name: dict(params) for name, params in doc.get("effects", {}).items()}
    expressions = {name: dict(spec) for name, spec in doc.get("expressions", {}).items()}
    try:
        m = Model(**fields)
    except InvalidParameterError as e:
        culprit, err = getattr(e, "field", ""), e
        if culprit not in where:
            # The core names what it checked ("departure rule"): find the key that fails alone.
            for f, v in fields.items():
                try:
                    Model(**{f: v})
                except InvalidParameterError as e1:
                    culprit, err = f, e1
                    break
        if culprit not in where:
            raise invalid("mill file", source, f"{getattr(e, 'expected', None) or e}") from None
        section, key = where[culprit]
        raise invalid(
            f"{section}.{key}",
            fields[culprit],
            f"{getattr(err, 'expected', None) or err}{_where(text, source, section, key)}",
        ) from None
    for name, params in effects.items():
        try:
            m = m.with_effect(name, **params)
        except (InvalidParameterError, TypeError) as e:
            raise invalid(
                f"effects.{name}",
                params,
                f"{getattr(e, 'expected', None) or e}{_where(text, source, 'effects.' + name, None)}",
            ) from None
    if expressions:
        try:
            m = m.replace(expressions=expressions)
        except InvalidParameterError as e:
            raise invalid(
                "expressions",
                getattr(e, "value", expressions),
                f"{getattr(e, 'expected', None) or e}"
                f"{_where(text, source, 'expressions.' + next(iter(expressions)), None)}",
            ) from None
    return m


def load(path: str | Path) -> Model:
    """The model a TOML mill description file gives (see :func:`loads`)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise invalid("mill file", str(p), f"cannot be read: {e.strerror or e}") from None
    return loads(text, source=str(p))


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _value(k)


def dumps(model: Model) -> str:
    """The TOML mill description of ``model``: every field, its effects and expressions,
    with units in comments; ``loads(dumps(m)) == m``."""
    d = model.to_dict()
    units = Model.field_units()
    out = ["# pmill_rs mill description (SI units); pmill_rs.millfile documents the keys.", ""]
    for section, keys in SECTIONS.items():
        out.append(f"[{section}]")
        for key, field in keys.items():
            if field == "rpm":
                continue  # arm_speed is written: it reads back to the same bits
            unit = units.get(field, "-")
            out.append(f"{key} = {_value(d[field])}" + (f"  # {unit}" if unit != "-" else ""))
        out.append("")
    for name, params in d["effects"].items():
        out.append(f"[effects.{_key(name)}]")
        out += [f"{_key(k)} = {_value(float(v))}" for k, v in params.items()]
        out.append("")
    for name, spec in d["expressions"].items():
        out.append(f"[expressions.{_key(name)}]")
        out += [f"{_key(k)} = {_value(v)}" for k, v in spec.items() if k != "params"]
        params = spec.get("params") or {}
        out.append(
            "params = {" + ", ".join(f"{_key(k)} = {_value(float(v))}" for k, v in params.items()) + "}"
        )
        out.append("")
    return "\n".join(out)


def dump(model: Model, path: str | Path) -> Path:
    """Write :func:`dumps` of ``model`` to ``path``; returns the path."""
    p = Path(path)
    p.write_text(dumps(model), encoding="utf-8")
    return p


def from_source(source: Any) -> Model:
    """``Model.from_toml``: a path (``str`` or ``os.PathLike``) or TOML text (a ``str``
    holding a line break, ``=`` or ``[``)."""
    if isinstance(source, str) and any(c in source for c in "\n=["):
        return loads(source)
    if isinstance(source, (str, Path)) or hasattr(source, "__fspath__"):
        return load(source)
    raise invalid("source", type(source).__name__, "must be a path to a .toml file or TOML text")


def preset(name: str = "p5") -> Model:
    """A shipped mill description (:data:`PRESETS`)."""
    if name not in PRESETS:
        raise invalid("mill", name, f"is not a shipped preset; valid: {', '.join(PRESETS)}")
    return load(_MILLS / f"{name}.toml")
