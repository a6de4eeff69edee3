//! `pmill_rs.Model`: an immutable Python view of [`crate::Model`] with flat SI fields.
//!
//! The flat contact-law fields (`normal_stiffness`, …, `friction`) set the ball-ball and
//! the ball-wall law together (both are `ContactLaw::paper(...)`); reading them returns the
//! ball-ball law's value. Every change goes through [`Model::validate`], so errors name the
//! field, the value and the valid range.
//!
//! Each field is written once, in the table of `model_class!` (`fields.rs`): its name, unit, docs,
//! how it is read and how it is set. The table generates the field list, the generic get
//! and set used by keywords, `replace`, `to_dict`, `__repr__` and `__hash__`, and one
//! documented getter per field; `tests/python/test_stubs.py` checks the stub against it.
//! The keyword application every constructor and `replace` go through is at the end, beside
//! the table whose generated get and set it uses.

use super::args::{count_arg, float_arg, format_float, repr, Arg, Val};
use super::effects::{effect_added, effect_param_value, effects_dict, effects_repr, expression_spec, expressions_dict};
use super::effects::{set_effect_param, set_effects, set_expressions};
use super::errors::{guard, invalid, to_pyerr};
use super::fields::{name_arg, RPM};
use crate::error::PmillError as CoreError;
use crate::params::{DepartureRule, Frame, Model};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::collections::hash_map::DefaultHasher;
use std::f64::consts::PI;
use std::hash::{Hash, Hasher};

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

model_class! {
    fields {
        /// Number of balls N_b.
        n_balls: usize ["-"] get |m| m.balls.count, set |m, n, v| m.balls.count = count_arg(n, v)?;
        /// Ball radius R (m). Paper: 6.35e-3.
        ball_radius: f64 ["m"] get |m| m.balls.radius, set |m, n, v| m.balls.radius = float_arg(n, v)?;
        /// Ball density (kg/m^3). Paper: 7800.
        ball_density: f64 ["kg/m^3"] get |m| m.balls.density, set |m, n, v| m.balls.density = float_arg(n, v)?;
        /// Planetary arm radius L (m): mill axis to vial axis. Paper: 0.122.
        arm_radius: f64 ["m"] get |m| m.mill.arm_radius, set |m, n, v| m.mill.arm_radius = float_arg(n, v)?;
        /// Arm angular velocity Ω (rad/s). Paper: 31.416 (300 rpm). Negative: the mill turns
        /// the other way (vial too, k unchanged): the motion is the mirror image, y → −y.
        arm_speed: f64 ["rad/s"] get |m| m.mill.arm_speed, set |m, n, v| m.mill.arm_speed = float_arg(n, v)?;
        /// Speed ratio k: the vial turns at k·Ω absolute. Paper: -1.25.
        speed_ratio: f64 ["-"] get |m| m.mill.speed_ratio, set |m, n, v| m.mill.speed_ratio = float_arg(n, v)?;
        /// Internal vial radius R_v (m). Paper: 0.032.
        vial_radius: f64 ["m"] get |m| m.mill.vial_radius, set |m, n, v| m.mill.vial_radius = float_arg(n, v)?;
        /// Linear ramp time of Ω from 0 to `arm_speed` (s); 0 = start at full speed.
        spin_up_time: f64 ["s"] get |m| m.mill.spin_up_time, set |m, n, v| m.mill.spin_up_time = float_arg(n, v)?;
        /// Normal spring coefficient K̂n on overlap volume (N m^-3). Paper: 3250e10.
        normal_stiffness: f64 ["N m^-3"] get |m| m.flat_normal().0, set |m, n, v| m.set_flat_normal(Some(float_arg(n, v)?), None);
        /// Normal dashpot coefficient Ĉn on contact area (N s m^-3). Paper: 700e6 (e = 0.5).
        normal_damping: f64 ["N s m^-3"] get |m| m.flat_normal().1, set |m, n, v| m.set_flat_normal(None, Some(float_arg(n, v)?));
        /// Tangential spring K_t (N/m). Paper: 17.3e6.
        tangential_stiffness: f64 ["N/m"] get |m| m.flat_tangential().0,
            set |m, n, v| m.set_flat_tangential(Some(float_arg(n, v)?), None, None);
        /// Tangential dashpot C_t (N s/m). Paper: 460.
        tangential_damping: f64 ["N s/m"] get |m| m.flat_tangential().1,
            set |m, n, v| m.set_flat_tangential(None, Some(float_arg(n, v)?), None);
        /// Coulomb friction coefficient μ (-). Paper: 0.65.
        friction: f64 ["-"] get |m| m.flat_tangential().2, set |m, n, v| m.set_flat_tangential(None, None, Some(float_arg(n, v)?));
        /// Time step (s). Paper: 1e-6.
        dt: f64 ["s"] get |m| m.dt, set |m, n, v| m.dt = float_arg(n, v)?;
        /// Integration frame: "rotating" (the paper's, with the arm) or "lab" (inertial).
        frame: &'static str ["-"] get |m| m.frame.name(),
            set |m, n, v| m.frame = Frame::from_name(&name_arg(n, v, "rotating, lab")?).map_err(to_pyerr)?;
        /// What counts as a departure: "flight" (a contact-free flight of
        /// `departure_min_flight`, re-armed by `departure_rearm_angle`; the default) or
        /// "radial" (after a wall contact, the centre moves more than `departure_depth` inward
        /// from the wall-contact circle before the next wall contact; `departure_rearm_angle`
        /// 0 for no re-arm).
        departure_rule: &'static str ["-"] get |m| m.recording.departure_rule.name(),
            set |m, n, v| m.recording.departure_rule = DepartureRule::from_name(&name_arg(n, v, "flight, radial")?).map_err(to_pyerr)?;
        /// Radial rule: inward distance from the wall-contact circle R_v − R that makes a
        /// departure (m). Default: one ball radius.
        departure_depth: f64 ["m"] get |m| m.recording.departure_depth, set |m, n, v| m.recording.departure_depth = float_arg(n, v)?;
        /// Minimum free-flight distance for a departure (m). Default: one ball radius.
        departure_min_flight: f64 ["m"] get |m| m.recording.departure_min_flight, set |m, n, v| m.recording.departure_min_flight = float_arg(n, v)?;
        /// Time in contact after a departure before the next flight can count (s).
        departure_rearm_time: f64 ["s"] get |m| m.recording.departure_rearm_time, set |m, n, v| m.recording.departure_rearm_time = float_arg(n, v)?;
        /// Net angle (rad) a ball must be carried round the vial centre, in contact and in the
        /// wall's direction, after a departure before its next flight can count. Default π/2.
        departure_rearm_angle: f64 ["rad"] get |m| m.recording.departure_rearm_angle, set |m, n, v| m.recording.departure_rearm_angle = float_arg(n, v)?;
        /// Cells per side of the square impact and energy maps. Paper: 41.
        map_bins: usize ["-"] get |m| m.recording.map_bins, set |m, n, v| m.recording.map_bins = count_arg(n, v)?;
        /// Width of the impact-energy histogram bins (J). Paper: 1e-3.
        histogram_bin: f64 ["J"] get |m| m.recording.histogram_bin, set |m, n, v| m.recording.histogram_bin = float_arg(n, v)?;
        /// Number of impact-energy histogram bins (the last collects everything above).
        histogram_bins: usize ["-"] get |m| m.recording.histogram_bins, set |m, n, v| m.recording.histogram_bins = count_arg(n, v)?;
        /// Divergence guard: overlap beyond this fraction of R stops the run (-).
        max_overlap_fraction: f64 ["-"] get |m| m.recording.max_overlap_fraction, set |m, n, v| m.recording.max_overlap_fraction = float_arg(n, v)?;
        /// Ensemble start: 0 the lattice at rest (the paper); k ≥ 1 the lattice turned by k
        /// golden angles with 0.05 m/s per ball in directions drawn from k.
        start: usize ["-"] get |m| m.start as usize,
            set |m, n, v| m.start = u32::try_from(count_arg(n, v)?).map_err(|_| invalid(n.name, repr(v), "must be a start index from 0 to 4294967295"))?;
    }
    derived {
        /// Arm speed in revolutions per minute (derived from `arm_speed`).
        rpm: f64 = |m| m.mill.arm_speed * 60.0 / (2.0 * PI);
        /// N_b,max: balls that fit in the vial on a hexagonal close-packed layer (19 for the paper).
        max_balls: usize = |m| guard(|| Ok(m.max_balls())).unwrap_or(0);
        /// Filling fraction n_v = N_b / N_b,max (-).
        filling_fraction: f64 = |m| m.filling_fraction();
        /// Largest time step the contact laws accept (s), for the laws the effects resolve to
        /// (a Hertz effect's contact time, not the base law's).
        max_time_step: f64 = |m| m.physics().map(|p| p.max_time_step()).unwrap_or_else(|_| m.max_time_step());
        /// One vial revolution in the rotating frame, 2π / |(k − 1)Ω| (s), at the speed the
        /// mill runs at (a `mill_speed_factor` effect included).
        revolution_period: f64 = |m| m.physics().map(|p| p.revolution_period()).unwrap_or_else(|_| m.mill.revolution_period());
        /// Ball mass m (kg).
        ball_mass: f64 = |m| m.ball_mass();
    }
    methods {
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

    /// A model from a TOML mill description: a path (str or os.PathLike) or the TOML text
    /// itself (see `pmill_rs.millfile`); errors name the key and its line.
    #[classmethod]
    fn from_toml<'py>(cls: &Bound<'py, pyo3::types::PyType>, source: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        cls.py().import("pmill_rs.millfile")?.call_method1("from_source", (source,))
    }

    /// This model as a TOML mill description (`Model.from_toml` reads it back equal); with
    /// `path`, also written to that file.
    #[pyo3(signature = (path = None))]
    fn to_toml<'py>(slf: &Bound<'py, Self>, path: Option<&Bound<'py, PyAny>>) -> PyResult<String> {
        let millfile = slf.py().import("pmill_rs.millfile")?;
        if let Some(p) = path {
            millfile.call_method1("dump", (slf, p))?;
        }
        millfile.call_method1("dumps", (slf,))?.extract()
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

    /// The accuracy-controlled time step (what `dt="auto"` sets): the largest dt, from the
    /// stability limit down by factors of 0.85, at which every drop test of the model's
    /// laws and effects (wall and ball, 0.5 / 2 / 4 m/s) gives a restitution within
    /// `restitution_tolerance` of its dt → 0 value and the energy audit of one vial
    /// revolution of its mill closes within `audit_tolerance` of the wall's work. Returns
    /// a dict: `dt` (s), `max_time_step` (s), `restitution_error`, `audit_error` and
    /// `tried` (a list of (dt, restitution error, audit error) per candidate; the audit is
    /// NaN where the drop tests already failed) and `limited_by` ("stability limit",
    /// "restitution" or "energy audit": what the next larger candidate failed; at 8–16 balls
    /// of the paper's model the audit, whose residual grows faster than dt² in a bed and,
    /// at 16 balls, jumps with the explicit tangential dashpot of many sticking contacts).
    /// The model's own `dt` is ignored. An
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
        d.set_item("limited_by", c.limited_by().name())?;
        d.set_item("tried", c.tried)?;
        Ok(d)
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
        format!("Model({}{})", parts.join(", "), effects_repr(&self.inner))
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
}

// ---------------------------------------------------------------------------------------
// The keyword application every constructor and `replace` go through (`rpm` for
// `arm_speed`, `dt="auto"`, `effect.param` paths), ending in the core's validation so that
// errors name the field, the value and the valid range.
// ---------------------------------------------------------------------------------------

/// The settable names, for the unknown-name error.
pub(crate) fn valid_names() -> String {
    let mut names: Vec<&str> = FIELDS.iter().map(|(n, _)| *n).collect();
    names.push(RPM);
    names.join(", ")
}

/// Set `name` (a field, `rpm`, `expressions`, `effects` or `effect.param`) from a Python value.
pub(crate) fn set(m: &mut Model, name: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    if set_field(m, name, v)? {
        return Ok(());
    }
    match name {
        RPM => m.mill.arm_speed = float_arg(Arg::new(name, "rev/min"), v)? * 2.0 * PI / 60.0,
        "expressions" => set_expressions(m, name, v)?,
        "effects" => set_effects(m, name, v)?,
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

/// The value at `path`: a field name or `effect.param`.
pub(crate) fn get_path(m: &Model, path: &str) -> PyResult<f64> {
    if let Some((e, p)) = path.split_once('.') {
        return effect_param_value(m, e, p);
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

/// The core's validation, with the per-law prefix (`ball_ball.`, `ball_wall.`) dropped
/// from field names: the flat Python fields set both laws.
pub(crate) fn validate(m: &Model) -> PyResult<()> {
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
pub(crate) fn apply(base: &Model, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Model> {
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

pub(crate) fn paper_base(restitution: f64) -> PyResult<Model> {
    // One ball always fits the paper's vial; the requested count is set (and checked) after
    // the overrides, so that e.g. a smaller ball allows more balls.
    Model::paper(1, restitution).map_err(to_pyerr)
}
