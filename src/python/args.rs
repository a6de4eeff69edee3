//! Argument conversion for the binding: numbers and counts from Python objects, refusing
//! bools and strings with an error that names the field, the value and what it must be.

use super::errors::invalid;
use super::model::unit_of;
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

pub(crate) fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|_| "?".into())
}
