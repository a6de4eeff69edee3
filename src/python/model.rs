//! `pmill_rs.Model`: an immutable Python view of [`crate::Model`] with flat SI fields.
//!
//! The flat contact-law fields (`normal_stiffness`, …, `friction`) set the ball-ball and
//! the ball-wall law together (both are `ContactLaw::paper(...)`); reading them returns the
//! ball-ball law's value. Every change goes through [`Model::validate`], so errors name the
//! field, the value and the valid range.

use super::errors::{guard, invalid, to_pyerr};
use crate::error::PmillError as CoreError;
use crate::laws::{NormalModel, TangentialModel};
use crate::params::{
    DepartureRule, Frame, Model, PAPER_FRICTION, PAPER_TANGENTIAL_DAMPING, PAPER_TANGENTIAL_STIFFNESS,
};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyString, PyTuple};
use std::collections::hash_map::DefaultHasher;
use std::f64::consts::PI;
use std::hash::{Hash, Hasher};

/// One settable field: name and unit (for docs, errors and tables).
pub const FIELDS: &[(&str, &str)] = &[
    ("n_balls", "-"),
    ("ball_radius", "m"),
    ("ball_density", "kg/m^3"),
    ("arm_radius", "m"),
    ("arm_speed", "rad/s"),
    ("speed_ratio", "-"),
    ("vial_radius", "m"),
    ("spin_up_time", "s"),
    ("normal_stiffness", "N m^-3"),
    ("normal_damping", "N s m^-3"),
    ("tangential_stiffness", "N/m"),
    ("tangential_damping", "N s/m"),
    ("friction", "-"),
    ("dt", "s"),
    ("frame", "-"),
    ("departure_rule", "-"),
    ("departure_depth", "m"),
    ("departure_min_flight", "m"),
    ("departure_rearm_time", "s"),
    ("departure_rearm_angle", "rad"),
    ("map_bins", "-"),
    ("histogram_bin", "J"),
    ("histogram_bins", "-"),
    ("max_overlap_fraction", "-"),
    ("start", "-"),
];

/// `rpm` is accepted wherever `arm_speed` is (as an alternative, not together).
const RPM: &str = "rpm";

fn rpm_to_rad_s(rpm: f64) -> f64 {
    rpm * 2.0 * PI / 60.0
}

/// A field's value.
#[derive(Debug, Clone, Copy)]
enum Val {
    F(f64),
    U(usize),
    S(&'static str),
}

impl Val {
    fn to_py<'py>(self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(match self {
            Val::F(x) => x.into_pyobject(py)?.into_any(),
            Val::U(x) => x.into_pyobject(py)?.into_any(),
            Val::S(x) => x.into_pyobject(py)?.into_any(),
        })
    }
}

fn normal_parts(m: &Model) -> (f64, f64) {
    match m.ball_ball.normal {
        NormalModel::VolumeKelvin { stiffness, damping } => (stiffness, damping),
        // Base laws stay volume laws; Hertz comes in as an effect, resolved at run time.
        NormalModel::Hertz { .. } => (f64::NAN, f64::NAN),
    }
}

fn tangential_parts(m: &Model) -> (f64, f64, f64) {
    match m.ball_ball.tangential {
        TangentialModel::KelvinCoulomb {
            stiffness,
            damping,
            friction,
        } => (stiffness, damping, friction),
        TangentialModel::Frictionless => (PAPER_TANGENTIAL_STIFFNESS, PAPER_TANGENTIAL_DAMPING, 0.0),
    }
}

fn get(m: &Model, name: &str) -> Option<Val> {
    use Val::*;
    let (kn, cn) = normal_parts(m);
    let (kt, ct, mu) = tangential_parts(m);
    Some(match name {
        "n_balls" => U(m.balls.count),
        "ball_radius" => F(m.balls.radius),
        "ball_density" => F(m.balls.density),
        "arm_radius" => F(m.mill.arm_radius),
        "arm_speed" => F(m.mill.arm_speed),
        "rpm" => F(m.mill.arm_speed * 60.0 / (2.0 * PI)),
        "speed_ratio" => F(m.mill.speed_ratio),
        "vial_radius" => F(m.mill.vial_radius),
        "spin_up_time" => F(m.mill.spin_up_time),
        "normal_stiffness" => F(kn),
        "normal_damping" => F(cn),
        "tangential_stiffness" => F(kt),
        "tangential_damping" => F(ct),
        "friction" => F(mu),
        "dt" => F(m.dt),
        "frame" => S(m.frame.name()),
        "departure_rule" => S(m.recording.departure_rule.name()),
        "departure_depth" => F(m.recording.departure_depth),
        "departure_min_flight" => F(m.recording.departure_min_flight),
        "departure_rearm_time" => F(m.recording.departure_rearm_time),
        "departure_rearm_angle" => F(m.recording.departure_rearm_angle),
        "map_bins" => U(m.recording.map_bins),
        "histogram_bin" => F(m.recording.histogram_bin),
        "histogram_bins" => U(m.recording.histogram_bins),
        "max_overlap_fraction" => F(m.recording.max_overlap_fraction),
        "start" => U(m.start as usize),
        _ => return None,
    })
}

fn unit_of(name: &str) -> &'static str {
    if name == RPM {
        return "rev/min";
    }
    FIELDS.iter().find(|(n, _)| *n == name).map(|(_, u)| *u).unwrap_or("-")
}

fn is_bool(v: &Bound<'_, PyAny>) -> bool {
    if v.is_instance_of::<PyBool>() {
        return true;
    }
    // numpy.bool_ is not a Python bool but converts to a number silently.
    v.get_type()
        .name()
        .map(|n| n.to_string_lossy().starts_with("bool"))
        .unwrap_or(false)
}

fn repr(v: &Bound<'_, PyAny>) -> String {
    v.repr()
        .map(|r| r.to_string_lossy().into_owned())
        .unwrap_or_else(|_| "<unprintable>".into())
}

/// A real number for field `name`; bools and strings are refused (naming the field).
pub fn float_arg(name: &str, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    if is_bool(v) || v.is_instance_of::<PyString>() {
        return Err(invalid(
            name,
            repr(v),
            &format!("must be a real number ({}), not {}", unit_of(name), type_name(v)),
        ));
    }
    v.extract::<f64>().map_err(|_| {
        invalid(
            name,
            repr(v),
            &format!("must be a real number ({}), not {}", unit_of(name), type_name(v)),
        )
    })
}

/// A non-negative integer for field `name`.
pub fn count_arg(name: &str, v: &Bound<'_, PyAny>) -> PyResult<usize> {
    if is_bool(v) {
        return Err(invalid(
            name,
            repr(v),
            &format!("must be an integer, not {}", type_name(v)),
        ));
    }
    let i: i64 = v
        .extract()
        .map_err(|_| invalid(name, repr(v), &format!("must be an integer, not {}", type_name(v))))?;
    usize::try_from(i).map_err(|_| invalid(name, i, "must be a positive integer"))
}

fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|_| "?".into())
}

fn valid_names() -> String {
    let mut names: Vec<&str> = FIELDS.iter().map(|(n, _)| *n).collect();
    names.push(RPM);
    names.join(", ")
}

fn set_normal(m: &mut Model, k: Option<f64>, c: Option<f64>) {
    for law in [&mut m.ball_ball, &mut m.ball_wall] {
        if let NormalModel::VolumeKelvin { stiffness, damping } = &mut law.normal {
            if let Some(k) = k {
                *stiffness = k;
            }
            if let Some(c) = c {
                *damping = c;
            }
        }
    }
}

fn set_tangential(m: &mut Model, k: Option<f64>, c: Option<f64>, mu: Option<f64>) {
    for law in [&mut m.ball_ball, &mut m.ball_wall] {
        if law.tangential == TangentialModel::Frictionless {
            law.tangential = TangentialModel::KelvinCoulomb {
                stiffness: PAPER_TANGENTIAL_STIFFNESS,
                damping: PAPER_TANGENTIAL_DAMPING,
                friction: PAPER_FRICTION,
            };
        }
        if let TangentialModel::KelvinCoulomb {
            stiffness,
            damping,
            friction,
        } = &mut law.tangential
        {
            if let Some(k) = k {
                *stiffness = k;
            }
            if let Some(c) = c {
                *damping = c;
            }
            if let Some(mu) = mu {
                *friction = mu;
            }
        }
    }
}

/// `m` with effect `name` added (defaults overridden by `params`), not yet validated as a
/// whole.
fn effect_added(m: &Model, name: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<Model> {
    let mut values: Vec<(String, f64)> = Vec::new();
    if let Some(p) = params {
        for (k, v) in p.iter() {
            let pname: String = k
                .extract()
                .map_err(|_| invalid(name, repr(&k), "parameter names are strings"))?;
            let x = float_arg(&format!("{name}.{pname}"), &v)?;
            values.push((pname, x));
        }
    }
    let refs: Vec<(&str, f64)> = values.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    let spec = crate::catalog::spec(name, &refs).map_err(to_pyerr)?;
    let mut out = m.clone();
    out.effects.retain(|e| e.name != name);
    out.effects.push(spec);
    Ok(out)
}

/// Set parameter `param` of the model's effect `effect` (path `effect.param`).
fn set_effect_param(m: &mut Model, effect: &str, param: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    let path = format!("{effect}.{param}");
    let x = float_arg(&path, v)?;
    let Some(spec) = m.effects.iter().find(|e| e.name == effect) else {
        return Err(to_pyerr(CoreError::UnknownName {
            what: "effect of this model (add it with with_effect first)".into(),
            name: effect.into(),
            valid: m.effects.iter().map(|e| e.name.clone()).collect::<Vec<_>>().join(", "),
        }));
    };
    let mut values: Vec<(&str, f64)> = spec.params.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    match values.iter_mut().find(|(k, _)| *k == param) {
        Some(slot) => slot.1 = x,
        None => values.push((param, x)),
    }
    let new = crate::catalog::spec(effect, &values).map_err(to_pyerr)?;
    for e in m.effects.iter_mut() {
        if e.name == effect {
            *e = new.clone();
        }
    }
    Ok(())
}

/// The value at `path`: a field name or `effect.param`.
fn get_path(m: &Model, path: &str) -> PyResult<f64> {
    if let Some((e, p)) = path.split_once('.') {
        let spec = m.effects.iter().find(|s| s.name == e).ok_or_else(|| {
            to_pyerr(CoreError::UnknownName {
                what: "effect of this model".into(),
                name: e.into(),
                valid: m.effects.iter().map(|s| s.name.clone()).collect::<Vec<_>>().join(", "),
            })
        })?;
        return spec.get(p).ok_or_else(|| {
            to_pyerr(CoreError::UnknownName {
                what: format!("parameter of effect `{e}`"),
                name: p.into(),
                valid: spec
                    .params
                    .iter()
                    .map(|(k, _)| k.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
        });
    }
    match get(m, path) {
        Some(Val::F(x)) => Ok(x),
        Some(Val::U(x)) => Ok(x as f64),
        Some(Val::S(_)) => Err(invalid(
            path,
            "(a string field)",
            "get() returns numbers; read the attribute instead",
        )),
        None => Err(to_pyerr(CoreError::UnknownName {
            what: "Model field".into(),
            name: path.into(),
            valid: valid_names(),
        })),
    }
}

fn expressions_dict<'py>(py: Python<'py>, m: &Model) -> PyResult<Bound<'py, PyDict>> {
    use crate::expr::ExpressionKind;
    let d = PyDict::new(py);
    for e in &m.expressions {
        let x = PyDict::new(py);
        let names: &[&str] = match e.kind {
            ExpressionKind::Body => &["fx", "fy", "torque"],
            ExpressionKind::Contact => &["normal", "tangential"],
        };
        x.set_item(
            "kind",
            if e.kind == ExpressionKind::Body {
                "body"
            } else {
                "contact"
            },
        )?;
        for (n, t) in names.iter().zip(&e.terms) {
            x.set_item(*n, t)?;
        }
        let p = PyDict::new(py);
        for (k, v) in &e.params {
            p.set_item(k, *v)?;
        }
        x.set_item("params", p)?;
        d.set_item(&e.name, x)?;
    }
    Ok(d)
}

/// An expression spec from its parts; the kind follows from the terms given.
fn expression_spec(
    name: &str,
    body: [Option<String>; 3],
    contact: [Option<String>; 2],
    params: Option<&Bound<'_, PyDict>>,
) -> PyResult<crate::expr::ExpressionSpec> {
    use crate::expr::{ExpressionKind, ExpressionSpec};
    let is_body = body.iter().any(Option::is_some);
    let is_contact = contact.iter().any(Option::is_some);
    if is_body == is_contact {
        return Err(invalid(
            name,
            "(terms)",
            "give body terms (fx, fy, torque: N, N, N m) or contact terms (normal, tangential: N), not both or neither",
        ));
    }
    let terms: Vec<String> = if is_body {
        body.into_iter().map(|t| t.unwrap_or_else(|| "0".into())).collect()
    } else {
        contact.into_iter().map(|t| t.unwrap_or_else(|| "0".into())).collect()
    };
    let mut ps = Vec::new();
    if let Some(p) = params {
        for (k, v) in p.iter() {
            let pname: String = k.extract()?;
            ps.push((pname.clone(), float_arg(&format!("{name}.{pname}"), &v)?));
        }
    }
    Ok(ExpressionSpec {
        name: name.to_string(),
        kind: if is_body {
            ExpressionKind::Body
        } else {
            ExpressionKind::Contact
        },
        terms,
        params: ps,
    })
}

fn effects_dict<'py>(py: Python<'py>, m: &Model) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for e in &m.effects {
        let p = PyDict::new(py);
        for (k, v) in &e.params {
            p.set_item(k, *v)?;
        }
        d.set_item(&e.name, p)?;
    }
    Ok(d)
}

fn set(m: &mut Model, name: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    let f = |n: &str| float_arg(n, v);
    match name {
        "n_balls" => m.balls.count = count_arg(name, v)?,
        "ball_radius" => m.balls.radius = f(name)?,
        "ball_density" => m.balls.density = f(name)?,
        "arm_radius" => m.mill.arm_radius = f(name)?,
        "arm_speed" => m.mill.arm_speed = f(name)?,
        "rpm" => m.mill.arm_speed = rpm_to_rad_s(f(name)?),
        "speed_ratio" => m.mill.speed_ratio = f(name)?,
        "vial_radius" => m.mill.vial_radius = f(name)?,
        "spin_up_time" => m.mill.spin_up_time = f(name)?,
        "normal_stiffness" => set_normal(m, Some(f(name)?), None),
        "normal_damping" => set_normal(m, None, Some(f(name)?)),
        "tangential_stiffness" => set_tangential(m, Some(f(name)?), None, None),
        "tangential_damping" => set_tangential(m, None, Some(f(name)?), None),
        "friction" => set_tangential(m, None, None, Some(f(name)?)),
        "dt" => m.dt = f(name)?,
        "frame" => {
            let s: String = v
                .extract()
                .map_err(|_| invalid(name, repr(v), "must be a string: one of rotating, lab"))?;
            m.frame = Frame::from_name(&s).map_err(to_pyerr)?;
        }
        "departure_rule" => {
            let s: String = v
                .extract()
                .map_err(|_| invalid(name, repr(v), "must be a string: one of flight, radial"))?;
            m.recording.departure_rule = DepartureRule::from_name(&s).map_err(to_pyerr)?;
        }
        "departure_depth" => m.recording.departure_depth = f(name)?,
        "departure_min_flight" => m.recording.departure_min_flight = f(name)?,
        "departure_rearm_time" => m.recording.departure_rearm_time = f(name)?,
        "departure_rearm_angle" => m.recording.departure_rearm_angle = f(name)?,
        "map_bins" => m.recording.map_bins = count_arg(name, v)?,
        "histogram_bin" => m.recording.histogram_bin = f(name)?,
        "histogram_bins" => m.recording.histogram_bins = count_arg(name, v)?,
        "max_overlap_fraction" => m.recording.max_overlap_fraction = f(name)?,
        "start" => {
            let k = count_arg(name, v)?;
            m.start = u32::try_from(k).map_err(|_| invalid(name, k, "must be a start index from 0 to 4294967295"))?;
        }
        "expressions" => {
            let d = v
                .cast::<PyDict>()
                .map_err(|_| invalid(name, repr(v), "must be a dict {name: {kind, terms..., params}}"))?;
            m.expressions.clear();
            for (k, x) in d.iter() {
                let ename: String = k.extract()?;
                let x = x
                    .cast::<PyDict>()
                    .map_err(|_| invalid(&ename, repr(&x), "must be a dict"))?;
                let term = |key: &str| -> PyResult<Option<String>> {
                    match x.get_item(key)? {
                        Some(t) => Ok(Some(t.extract()?)),
                        None => Ok(None),
                    }
                };
                let params = match x.get_item("params")? {
                    Some(p) => Some(
                        p.cast_into::<PyDict>()
                            .map_err(|_| invalid(&ename, "params", "must be a dict"))?,
                    ),
                    None => None,
                };
                let spec = expression_spec(
                    &ename,
                    [term("fx")?, term("fy")?, term("torque")?],
                    [term("normal")?, term("tangential")?],
                    params.as_ref(),
                )?;
                m.expressions.push(spec);
            }
        }
        "effects" => {
            let d = v
                .cast::<PyDict>()
                .map_err(|_| invalid(name, repr(v), "must be a dict {effect name: {parameter: value}}"))?;
            m.effects.clear();
            for (k, params) in d.iter() {
                let ename: String = k
                    .extract()
                    .map_err(|_| invalid(name, repr(&k), "effect names are strings"))?;
                *m = effect_added(
                    m,
                    &ename,
                    Some(
                        params
                            .cast::<PyDict>()
                            .map_err(|_| invalid(&ename, repr(&params), "must be a dict {parameter: value}"))?,
                    ),
                )?;
            }
        }
        _ => {
            if let Some((e, p)) = name.split_once('.') {
                return set_effect_param(m, e, p, v);
            }
            return Err(to_pyerr(CoreError::UnknownName {
                what: "Model field".into(),
                name: name.into(),
                valid: valid_names(),
            }));
        }
    }
    Ok(())
}

/// The core's validation, with the per-law prefix (`ball_ball.`, `ball_wall.`) dropped
/// from field names: the flat Python fields set both laws.
fn validate(m: &Model) -> PyResult<()> {
    m.validate().map_err(|e| match e {
        CoreError::InvalidParameter { field, value, expected } => {
            let field = field
                .strip_prefix("ball_ball.")
                .or_else(|| field.strip_prefix("ball_wall."))
                .map(str::to_string)
                .unwrap_or(field);
            to_pyerr(CoreError::InvalidParameter { field, value, expected })
        }
        other => to_pyerr(other),
    })
}

/// `base` with the keyword overrides applied, validated.
fn apply(base: &Model, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Model> {
    let mut m = base.clone();
    if let Some(kw) = overrides {
        if kw.contains("rpm")? && kw.contains("arm_speed")? {
            return Err(invalid(
                "rpm",
                "(given with arm_speed)",
                "give either arm_speed (rad/s) or rpm (rev/min), not both",
            ));
        }
        let mut auto_dt = false;
        for (k, v) in kw.iter() {
            let name: String = k.extract()?;
            if name == "dt" {
                if let Ok(s) = v.extract::<String>() {
                    if s != "auto" {
                        return Err(invalid("dt", repr(&v), "must be a time step in s or \"auto\""));
                    }
                    auto_dt = true;
                    continue;
                }
            }
            set(&mut m, &name, &v)?;
        }
        if auto_dt {
            // Chosen for the model as it stands once every other field is set.
            m.dt = crate::timestep::auto_time_step(
                &m,
                crate::timestep::RESTITUTION_TOLERANCE,
                crate::timestep::AUDIT_TOLERANCE,
            )
            .map_err(to_pyerr)?
            .dt;
        }
    }
    validate(&m)?;
    Ok(m)
}

fn paper_base(restitution: f64) -> PyResult<Model> {
    // One ball always fits the paper's vial; the requested count is set (and checked) after
    // the overrides, so that e.g. a smaller ball allows more balls.
    Model::paper(1, restitution).map_err(to_pyerr)
}

/// An immutable planetary-mill model: the mill, the balls, the contact laws, the frame, the
/// time step and the observers' settings, all in SI units.
///
/// `Model(**fields)` is the paper's Fritsch Pulverisette 5 preset (8 balls, e = 0.5) with
/// the given fields changed; `Model.paper(n_balls, restitution, **fields)` selects the
/// paper's damping by restitution (0.5 → Ĉn = 700e6, 0.3 → 1800e6 N s m^-3). `replace`
/// returns a validated changed copy. `rpm` may be given instead of `arm_speed`.
/// `dt="auto"` chooses the accuracy-controlled time step for the model as the other fields
/// make it (see `auto_time_step`); the default is the paper's 1e-6 s.
#[pyclass(module = "pmill_rs", name = "Model", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyModel {
    pub(crate) inner: Model,
}

impl PyModel {
    pub(crate) fn new(inner: Model) -> Self {
        PyModel { inner }
    }
}

impl PyModel {
    fn float(&self, name: &str) -> f64 {
        match get(&self.inner, name) {
            Some(Val::F(x)) => x,
            _ => f64::NAN,
        }
    }
}

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (**fields))]
    fn py_new(fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        guard(|| {
            let mut base = paper_base(0.5)?;
            base.balls.count = 8;
            Ok(PyModel::new(apply(&base, fields)?))
        })
    }

    /// The paper's Fritsch Pulverisette 5 at 300 rpm with `n_balls` 12.7 mm chrome-steel
    /// balls; `restitution` picks the paper's normal damping (0.5 → Ĉn = 700e6 N s m^-3,
    /// 0.3 → 1800e6). Further keyword arguments override fields.
    #[classmethod]
    #[pyo3(signature = (n_balls = None, restitution = None, **overrides))]
    fn paper(
        _cls: &Bound<'_, pyo3::types::PyType>,
        n_balls: Option<&Bound<'_, PyAny>>,
        restitution: Option<&Bound<'_, PyAny>>,
        overrides: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        guard(|| {
            let e = match restitution {
                Some(v) => float_arg("restitution", v)?,
                None => 0.5,
            };
            let mut base = paper_base(e)?;
            base.balls.count = match n_balls {
                Some(v) => count_arg("n_balls", v)?,
                None => 8,
            };
            Ok(PyModel::new(apply(&base, overrides)?))
        })
    }

    /// A model from a dict of fields (as returned by `to_dict`).
    #[classmethod]
    fn from_dict(_cls: &Bound<'_, pyo3::types::PyType>, fields: &Bound<'_, PyDict>) -> PyResult<Self> {
        Self::py_new(Some(fields))
    }

    /// A validated copy with the given fields changed.
    #[pyo3(signature = (**fields))]
    fn replace(&self, fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        guard(|| Ok(PyModel::new(apply(&self.inner, fields)?)))
    }

    /// The settable fields as a dict (SI units); `Model(**m.to_dict()) == m`.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, _) in FIELDS {
            d.set_item(*name, get(&self.inner, name).expect("listed field").to_py(py)?)?;
        }
        d.set_item("effects", effects_dict(py, &self.inner)?)?;
        d.set_item("expressions", expressions_dict(py, &self.inner)?)?;
        Ok(d)
    }

    /// A validated copy with a user-defined effect given as expressions, evaluated inside the
    /// step (compiled once, no Python per step). Body effect: `fx`, `fy` (N) and `torque`
    /// (N m) in the body variables x, y, r, vx, vy, ux, uy, spin, mass, radius, t, g0.
    /// Contact effect: extra `normal` (N, repulsive positive) and `tangential` (N) force in
    /// the contact variables overlap, vn, vt, fn, area, radius, mass, wall, t. Other names
    /// are parameters, given as keyword arguments (SI). Missing terms are 0.
    #[pyo3(signature = (name, *, fx = None, fy = None, torque = None, normal = None, tangential = None, **params))]
    #[allow(clippy::too_many_arguments)]
    fn with_expression(
        &self,
        name: &str,
        fx: Option<String>,
        fy: Option<String>,
        torque: Option<String>,
        normal: Option<String>,
        tangential: Option<String>,
        params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        guard(|| {
            let spec = expression_spec(name, [fx, fy, torque], [normal, tangential], params)?;
            Ok(PyModel::new(self.inner.with_expression(spec).map_err(to_pyerr)?))
        })
    }

    /// The user-defined expression effects, `{name: {kind, terms, params}}`.
    #[getter]
    fn expressions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        expressions_dict(py, &self.inner)
    }

    /// A validated copy with effect `name` of the catalog (`pmill_rs.effects.catalog()`)
    /// added, or replaced if present; parameters not given take their catalog defaults (SI).
    #[pyo3(signature = (name, **params))]
    fn with_effect(&self, name: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        guard(|| {
            let m = effect_added(&self.inner, name, params)?;
            validate(&m)?;
            Ok(PyModel::new(m))
        })
    }

    /// A copy without effect `name`.
    fn without_effect(&self, name: &str) -> PyResult<Self> {
        guard(|| Ok(PyModel::new(self.inner.without_effect(name).map_err(to_pyerr)?)))
    }

    /// The model's effects, `{name: {parameter: value}}` (SI), in the order they apply.
    #[getter]
    fn effects<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        effects_dict(py, &self.inner)
    }

    /// The number at `path`: a field name (e.g. "normal_damping") or "effect.param"
    /// (e.g. "rolling_resistance.coefficient").
    fn get(&self, path: &str) -> PyResult<f64> {
        get_path(&self.inner, path)
    }

    /// A validated copy with several paths (fields or "effect.param") changed at once.
    fn with_params(&self, params: &Bound<'_, PyDict>) -> PyResult<Self> {
        guard(|| Ok(PyModel::new(apply(&self.inner, Some(params))?)))
    }

    /// Units of the settable fields, `{name: unit}` ("-" for dimensionless).
    #[staticmethod]
    fn field_units<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, unit) in FIELDS {
            d.set_item(*name, *unit)?;
        }
        d.set_item(RPM, "rev/min")?;
        d.set_item("effects", "{effect: {param: SI value}}")?;
        d.set_item("expressions", "{name: {kind, terms, params}}")?;
        Ok(d)
    }

    /// Ball radius R (m). Paper: 6.35e-3.
    #[getter]
    fn ball_radius(&self) -> f64 {
        self.float("ball_radius")
    }

    /// Ball density (kg/m^3). Paper: 7800.
    #[getter]
    fn ball_density(&self) -> f64 {
        self.float("ball_density")
    }

    /// Planetary arm radius L (m): mill axis to vial axis. Paper: 0.122.
    #[getter]
    fn arm_radius(&self) -> f64 {
        self.float("arm_radius")
    }

    /// Arm angular velocity Ω (rad/s). Paper: 31.416 (300 rpm).
    #[getter]
    fn arm_speed(&self) -> f64 {
        self.float("arm_speed")
    }

    /// Arm speed in revolutions per minute (derived from `arm_speed`).
    #[getter]
    fn rpm(&self) -> f64 {
        self.float("rpm")
    }

    /// Speed ratio k: the vial turns at k·Ω absolute. Paper: -1.25.
    #[getter]
    fn speed_ratio(&self) -> f64 {
        self.float("speed_ratio")
    }

    /// Internal vial radius R_v (m). Paper: 0.032.
    #[getter]
    fn vial_radius(&self) -> f64 {
        self.float("vial_radius")
    }

    /// Linear ramp time of Ω from 0 to `arm_speed` (s); 0 = start at full speed.
    #[getter]
    fn spin_up_time(&self) -> f64 {
        self.float("spin_up_time")
    }

    /// Normal spring coefficient K̂n on overlap volume (N m^-3). Paper: 3250e10.
    #[getter]
    fn normal_stiffness(&self) -> f64 {
        self.float("normal_stiffness")
    }

    /// Normal dashpot coefficient Ĉn on contact area (N s m^-3). Paper: 700e6 (e = 0.5).
    #[getter]
    fn normal_damping(&self) -> f64 {
        self.float("normal_damping")
    }

    /// Tangential spring K_t (N/m). Paper: 17.3e6.
    #[getter]
    fn tangential_stiffness(&self) -> f64 {
        self.float("tangential_stiffness")
    }

    /// Tangential dashpot C_t (N s/m). Paper: 460.
    #[getter]
    fn tangential_damping(&self) -> f64 {
        self.float("tangential_damping")
    }

    /// Coulomb friction coefficient μ (-). Paper: 0.65.
    #[getter]
    fn friction(&self) -> f64 {
        self.float("friction")
    }

    /// Time step (s). Paper: 1e-6.
    #[getter]
    fn dt(&self) -> f64 {
        self.float("dt")
    }

    /// What counts as a departure: "flight" (a contact-free flight of
    /// `departure_min_flight`, re-armed by `departure_rearm_angle`; the default) or
    /// "radial" (after a wall contact, the centre moves more than `departure_depth` inward
    /// from the wall-contact circle before the next wall contact; `departure_rearm_angle`
    /// 0 for no re-arm).
    #[getter]
    fn departure_rule(&self) -> &'static str {
        self.inner.recording.departure_rule.name()
    }

    /// Radial rule: inward distance from the wall-contact circle R_v − R that makes a
    /// departure (m). Default: one ball radius.
    #[getter]
    fn departure_depth(&self) -> f64 {
        self.float("departure_depth")
    }

    /// Ensemble start: 0 the lattice at rest (the paper); k ≥ 1 the lattice turned by k
    /// golden angles with 0.05 m/s per ball in directions drawn from k.
    #[getter]
    fn start(&self) -> usize {
        self.inner.start as usize
    }

    /// Minimum free-flight distance for a departure (m). Default: one ball radius.
    #[getter]
    fn departure_min_flight(&self) -> f64 {
        self.float("departure_min_flight")
    }

    /// Time in contact after a departure before the next flight can count (s).
    #[getter]
    fn departure_rearm_time(&self) -> f64 {
        self.float("departure_rearm_time")
    }

    /// Net angle (rad) a ball must be carried round the vial centre, in contact and in the
    /// wall's direction, after a departure before its next flight can count. Default π/2.
    #[getter]
    fn departure_rearm_angle(&self) -> f64 {
        self.float("departure_rearm_angle")
    }

    /// Width of the impact-energy histogram bins (J). Paper: 1e-3.
    #[getter]
    fn histogram_bin(&self) -> f64 {
        self.float("histogram_bin")
    }

    /// Divergence guard: overlap beyond this fraction of R stops the run (-).
    #[getter]
    fn max_overlap_fraction(&self) -> f64 {
        self.float("max_overlap_fraction")
    }

    /// Number of balls N_b.
    #[getter]
    fn n_balls(&self) -> usize {
        self.inner.balls.count
    }

    /// Integration frame: "rotating" (the paper's, with the arm) or "lab" (inertial).
    #[getter]
    fn frame(&self) -> &'static str {
        self.inner.frame.name()
    }

    /// Cells per side of the square impact and energy maps. Paper: 41.
    #[getter]
    fn map_bins(&self) -> usize {
        self.inner.recording.map_bins
    }

    /// Number of impact-energy histogram bins (the last collects everything above).
    #[getter]
    fn histogram_bins(&self) -> usize {
        self.inner.recording.histogram_bins
    }

    /// N_b,max: balls that fit in the vial on a hexagonal close-packed layer (19 for the paper).
    #[getter]
    fn max_balls(&self) -> usize {
        guard(|| Ok(self.inner.max_balls())).unwrap_or(0)
    }

    /// Filling fraction n_v = N_b / N_b,max (-).
    #[getter]
    fn filling_fraction(&self) -> f64 {
        self.inner.filling_fraction()
    }

    /// Largest time step the contact laws accept (s), for the laws the effects resolve to
    /// (a Hertz effect's contact time, not the base law's).
    #[getter]
    fn max_time_step(&self) -> f64 {
        match crate::catalog::resolve(&self.inner) {
            Ok(p) => p.max_time_step().min(self.inner.max_time_step()),
            Err(_) => self.inner.max_time_step(),
        }
    }

    /// The accuracy-controlled time step (what `dt="auto"` sets): the largest dt, from the
    /// stability limit down by factors of 0.85, at which every drop test of the model's
    /// laws and effects (wall and ball, 0.5 / 2 / 4 m/s) gives a restitution within
    /// `restitution_tolerance` of its dt → 0 value and the energy audit of one vial
    /// revolution of its mill closes within `audit_tolerance` of the wall's work. Returns
    /// a dict: `dt` (s), `max_time_step` (s), `restitution_error`, `audit_error` and
    /// `tried` (a list of (dt, restitution error, audit error) per candidate; the audit is
    /// NaN where the drop tests already failed). The model's own `dt` is ignored. An
    /// effect added later keeps the step chosen here: choose it once the model is complete.
    #[pyo3(signature = (restitution_tolerance = 0.003, audit_tolerance = 1e-3))]
    fn auto_time_step<'py>(
        &self,
        py: Python<'py>,
        restitution_tolerance: f64,
        audit_tolerance: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let c = guard(|| {
            crate::timestep::auto_time_step(&self.inner, restitution_tolerance, audit_tolerance).map_err(to_pyerr)
        })?;
        let d = PyDict::new(py);
        d.set_item("dt", c.dt)?;
        d.set_item("max_time_step", c.max_time_step)?;
        d.set_item("restitution_error", c.restitution_error)?;
        d.set_item("audit_error", c.audit_error)?;
        d.set_item("tried", c.tried)?;
        Ok(d)
    }

    /// One vial revolution in the rotating frame, 2π / |(k − 1)Ω| (s), at the speed the
    /// mill runs at (a `mill_speed_factor` effect included).
    #[getter]
    fn revolution_period(&self) -> f64 {
        match crate::catalog::resolve(&self.inner) {
            Ok(p) => p.mill.revolution_period(),
            Err(_) => self.inner.mill.revolution_period(),
        }
    }

    /// Ball mass m (kg).
    #[getter]
    fn ball_mass(&self) -> f64 {
        self.inner.ball_mass()
    }

    fn __repr__(&self) -> String {
        let parts: Vec<String> = FIELDS
            .iter()
            .map(|(name, _)| {
                let v = match get(&self.inner, name).expect("listed field") {
                    Val::F(x) => format_float(x),
                    Val::U(x) => x.to_string(),
                    Val::S(x) => format!("'{x}'"),
                };
                format!("{name}={v}")
            })
            .collect();
        let mut out = format!("Model({}", parts.join(", "));
        if !self.inner.effects.is_empty() {
            let effs: Vec<String> = self
                .inner
                .effects
                .iter()
                .map(|e| {
                    let ps: Vec<String> = e
                        .params
                        .iter()
                        .map(|(k, v)| format!("'{k}': {}", format_float(*v)))
                        .collect();
                    format!("'{}': {{{}}}", e.name, ps.join(", "))
                })
                .collect();
            out.push_str(&format!(", effects={{{}}}", effs.join(", ")));
        }
        out.push(')');
        out
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        match other.cast::<PyModel>() {
            Ok(o) => o.get().inner == self.inner,
            Err(_) => false,
        }
    }

    fn __hash__(&self) -> u64 {
        let mut h = DefaultHasher::new();
        for (name, _) in FIELDS {
            match get(&self.inner, name).expect("listed field") {
                // + 0.0 maps -0.0 to 0.0, which compare equal.
                Val::F(x) => (x + 0.0).to_bits().hash(&mut h),
                Val::U(x) => x.hash(&mut h),
                Val::S(x) => x.hash(&mut h),
            }
        }
        for e in &self.inner.effects {
            e.name.hash(&mut h);
            for (k, v) in &e.params {
                k.hash(&mut h);
                (v + 0.0).to_bits().hash(&mut h);
            }
        }
        h.finish()
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let ctor = slf.get_type().getattr("from_dict")?;
        let d = slf.get().to_dict(py)?;
        Ok((ctor, PyTuple::new(py, [d])?))
    }
}

/// Shortest decimal that reads back to the same f64 (Python's float repr).
fn format_float(x: f64) -> String {
    let s = format!("{x:?}");
    s
}
