//! Argument conversion for the binding: numbers and counts from Python objects, refusing
//! bools and strings with an error that names the field, the value and what it must be.
//!
//! The bottom of the binding's value handling: it imports nothing from `fields`, `effects`
//! or `model`, which build on it. An argument's unit, for the messages, comes with its name
//! ([`Arg`]); the model's field table hands its fields' units down this way.

use super::errors::invalid;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyString};

pub(crate) fn is_bool(v: &Bound<'_, PyAny>) -> bool {
    if v.is_instance_of::<PyBool>() {
        return true;
    }
    // numpy.bool_ is not a Python bool but converts to a number silently.
    v.get_type()
        .name()
        .map(|n| n.to_string_lossy().starts_with("bool"))
        .unwrap_or(false)
}

pub(crate) fn repr(v: &Bound<'_, PyAny>) -> String {
    v.repr()
        .map(|r| r.to_string_lossy().into_owned())
        .unwrap_or_else(|_| "<unprintable>".into())
}

/// An argument's name and unit ("-" for dimensionless and unnamed units), for messages.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Arg<'a> {
    /// The field or argument name.
    pub(crate) name: &'a str,
    /// Its unit.
    pub(crate) unit: &'a str,
}

impl<'a> Arg<'a> {
    pub(crate) fn new(name: &'a str, unit: &'a str) -> Self {
        Arg { name, unit }
    }
}

/// A bare name: an argument outside the model's field table, unit "-".
impl<'a> From<&'a str> for Arg<'a> {
    fn from(name: &'a str) -> Self {
        Arg { name, unit: "-" }
    }
}

impl<'a> From<&'a String> for Arg<'a> {
    fn from(name: &'a String) -> Self {
        Arg::from(name.as_str())
    }
}

/// A real number for field `arg` (a name, or a name and unit); bools and strings are
/// refused (naming the field and its unit).
pub(crate) fn float_arg<'a>(arg: impl Into<Arg<'a>>, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    let Arg { name, unit } = arg.into();
    if is_bool(v) || v.is_instance_of::<PyString>() {
        return Err(invalid(
            name,
            repr(v),
            &format!("must be a real number ({}), not {}", unit, type_name(v)),
        ));
    }
    v.extract::<f64>().map_err(|_| {
        invalid(
            name,
            repr(v),
            &format!("must be a real number ({}), not {}", unit, type_name(v)),
        )
    })
}

/// A non-negative integer for field `arg`.
pub(crate) fn count_arg<'a>(arg: impl Into<Arg<'a>>, v: &Bound<'_, PyAny>) -> PyResult<usize> {
    let name = arg.into().name;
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

pub(crate) fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|_| "?".into())
}

/// A field's value.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Val {
    F(f64),
    U(usize),
    S(&'static str),
}

impl Val {
    pub(crate) fn to_py<'py>(self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(match self {
            Val::F(x) => x.into_pyobject(py)?.into_any(),
            Val::U(x) => x.into_pyobject(py)?.into_any(),
            Val::S(x) => x.into_pyobject(py)?.into_any(),
        })
    }
}

impl From<f64> for Val {
    fn from(x: f64) -> Self {
        Val::F(x)
    }
}
impl From<usize> for Val {
    fn from(x: usize) -> Self {
        Val::U(x)
    }
}
impl From<&'static str> for Val {
    fn from(x: &'static str) -> Self {
        Val::S(x)
    }
}

/// Shortest decimal that reads back to the same f64 (Python's float repr).
pub(crate) fn format_float(x: f64) -> String {
    format!("{x:?}")
}
