//! The field machinery of `pmill_rs.Model`: the [`model_class!`] generator that turns the
//! field table of `model.rs` into the field list, the generic get and set, and one getter
//! per field; and the keyword application every constructor and `replace` go through
//! (`rpm` for `arm_speed`, `dt="auto"`, `effect.param` paths), ending in the core's
//! validation so that errors name the field, the value and the valid range.

use super::args::{float_arg, repr, Val};
use super::effects::{effect_param_value, set_effect_param, set_effects, set_expressions};
use super::errors::{invalid, to_pyerr};
use super::model::{get, set_field, FIELDS};
use crate::error::PmillError as CoreError;
use crate::params::Model;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::f64::consts::PI;

/// `rpm` is accepted wherever `arm_speed` is (as an alternative, not together).
pub(crate) const RPM: &str = "rpm";

/// The unit of field `name` ("-" for dimensionless and unknown names).
pub(crate) fn unit_of(name: &str) -> &'static str {
    if name == RPM {
        return "rev/min";
    }
    FIELDS.iter().find(|(n, _)| *n == name).map(|(_, u)| *u).unwrap_or("-")
}

pub(crate) fn valid_names() -> String {
    let mut names: Vec<&str> = FIELDS.iter().map(|(n, _)| *n).collect();
    names.push(RPM);
    names.join(", ")
}

/// The field table and the class's methods: see the module docs. Each row is
/// `docs name: type [unit] get |model| value, set |model, name, value| statement;`.
macro_rules! model_class {
    (
        fields {
            $( $(#[doc = $doc:literal])* $field:ident : $ty:ty [$unit:literal]
               get |$gm:ident| $get:expr, set |$sm:ident, $sn:ident, $sv:ident| $set:expr; )*
        }
        derived {
            $( $(#[doc = $ddoc:literal])* $dname:ident : $dty:ty = |$dm:ident| $dget:expr; )*
        }
        methods { $($methods:tt)* }
    ) => {
        /// One settable field: name and unit (for docs, errors and tables).
        pub const FIELDS: &[(&str, &str)] = &[$((stringify!($field), $unit)),*];

        /// The value of field `name` (or `rpm`).
        pub(crate) fn get(m: &Model, name: &str) -> Option<Val> {
            match name {
                $(stringify!($field) => {
                    let $gm = m;
                    Some(Val::from($get))
                })*
                RPM => Some(Val::F(m.mill.arm_speed * 60.0 / (2.0 * PI))),
                _ => None,
            }
        }

        /// Set field `name` from a Python value; `Ok(false)` when it is not a field.
        pub(crate) fn set_field(m: &mut Model, name: &str, value: &Bound<'_, PyAny>) -> PyResult<bool> {
            match name {
                $(stringify!($field) => {
                    let ($sm, $sn, $sv) = (&mut *m, name, value);
                    $set;
                })*
                _ => return Ok(false),
            }
            Ok(true)
        }

        #[pymethods]
        impl PyModel {
            $(
                $(#[doc = $doc])*
                #[getter]
                fn $field(&self) -> $ty {
                    let $gm = &self.inner;
                    $get
                }
            )*
            $(
                $(#[doc = $ddoc])*
                #[getter]
                fn $dname(&self) -> $dty {
                    let $dm = &self.inner;
                    $dget
                }
            )*
            $($methods)*
        }
    };
}

/// A name (string) for field `name`, one of `valid`.
pub(crate) fn name_arg(name: &str, v: &Bound<'_, PyAny>, valid: &str) -> PyResult<String> {
    v.extract()
        .map_err(|_| invalid(name, repr(v), &format!("must be a string: one of {valid}")))
}

/// Set `name` (a field, `rpm`, `expressions`, `effects` or `effect.param`) from a Python value.
pub(crate) fn set(m: &mut Model, name: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    if set_field(m, name, v)? {
        return Ok(());
    }
    match name {
        RPM => m.mill.arm_speed = float_arg(name, v)? * 2.0 * PI / 60.0,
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
