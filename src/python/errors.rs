//! The Python exceptions, defined in this one place, and the one conversion from the
//! core's [`PmillError`] to a Python exception ([`to_pyerr`]).
//!
//! ```text
//! PmillError(Exception)
//! ├── InvalidParameterError(PmillError, ValueError)   .field .value .expected
//! ├── SimulationDiverged(PmillError, RuntimeError)    .step .ball .time .reason
//! └── CheckpointError(PmillError)
//! ```
//!
//! `create_exception!` takes a single base class, so the two exceptions that also derive
//! from a builtin (`ValueError`, `RuntimeError`) are created once per interpreter with
//! `type(name, bases, namespace)` and cached in a `PyOnceLock`.
//!
//! No Rust panic may reach Python: [`guard`] wraps every entry point and turns a panic into
//! a [`PmillError`] that asks for a bug report.

use crate::error::PmillError as CoreError;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
use std::panic::{catch_unwind, AssertUnwindSafe};

create_exception!(
    pmill_rs,
    PmillError,
    PyException,
    "Base class of every error raised by pmill_rs."
);
create_exception!(
    pmill_rs,
    CheckpointError,
    PmillError,
    "A checkpoint could not be written or read (bad header, other format version, corrupt data)."
);

static INVALID_PARAMETER: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static SIMULATION_DIVERGED: PyOnceLock<Py<PyType>> = PyOnceLock::new();

const INVALID_DOC: &str = "A parameter or argument is outside its valid range, has the wrong type, or is an \
unknown name. A ValueError. Attributes: `field` (the parameter as the user spells it), `value` \
(the offending value, formatted) and `expected` (the valid range or the valid names).";

const DIVERGED_DOC: &str = "The integration produced a non-physical state (non-finite numbers, or an overlap \
beyond `max_overlap_fraction` of the ball radius). A RuntimeError. Attributes: `step` (step \
index), `ball` (index of the first offending ball), `time` (simulated time, s) and `reason`. \
Events emitted before that step are valid.";

fn new_exception_type(
    py: Python<'_>,
    name: &str,
    doc: &str,
    bases: Bound<'_, PyTuple>,
    attributes: &[&str],
) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "pmill_rs")?;
    ns.set_item("__doc__", doc)?;
    for a in attributes {
        ns.set_item(*a, py.None())?;
    }
    let ty = py.get_type::<PyType>().call1((name, bases, ns))?;
    Ok(ty.cast_into::<PyType>()?.unbind())
}

/// The `InvalidParameterError` class (a subclass of `PmillError` and `ValueError`).
pub fn invalid_parameter_error(py: Python<'_>) -> &Bound<'_, PyType> {
    INVALID_PARAMETER
        .get_or_init(py, || {
            let bases = PyTuple::new(py, [py.get_type::<PmillError>(), py.get_type::<PyValueError>()])
                .expect("a tuple of two types");
            new_exception_type(
                py,
                "InvalidParameterError",
                INVALID_DOC,
                bases,
                &["field", "value", "expected"],
            )
            .expect("creating InvalidParameterError")
        })
        .bind(py)
}

/// The `SimulationDiverged` class (a subclass of `PmillError` and `RuntimeError`).
pub fn simulation_diverged(py: Python<'_>) -> &Bound<'_, PyType> {
    SIMULATION_DIVERGED
        .get_or_init(py, || {
            let bases = PyTuple::new(py, [py.get_type::<PmillError>(), py.get_type::<PyRuntimeError>()])
                .expect("a tuple of two types");
            new_exception_type(
                py,
                "SimulationDiverged",
                DIVERGED_DOC,
                bases,
                &["step", "ball", "time", "reason"],
            )
            .expect("creating SimulationDiverged")
        })
        .bind(py)
}

/// An instance of `ty` with message `msg` and the given attributes.
fn raise_with<'py>(ty: &Bound<'py, PyType>, msg: String, attrs: &[(&str, Bound<'py, PyAny>)]) -> PyErr {
    match ty.call1((msg,)) {
        Ok(inst) => {
            for (k, v) in attrs {
                if let Err(e) = inst.setattr(*k, v) {
                    return e;
                }
            }
            PyErr::from_value(inst)
        }
        Err(e) => e,
    }
}

/// Convert a core error into the matching Python exception. The message is the core's
/// (it names the field, the value and what would be valid).
pub fn to_pyerr(e: CoreError) -> PyErr {
    Python::attach(|py| {
        let msg = e.to_string();
        let s = |x: &str| x.into_pyobject(py).expect("str").into_any();
        match e {
            CoreError::InvalidParameter { field, value, expected } => raise_with(
                invalid_parameter_error(py),
                msg,
                &[("field", s(&field)), ("value", s(&value)), ("expected", s(&expected))],
            ),
            CoreError::TimeStepTooLarge { dt, dt_max, .. } => raise_with(
                invalid_parameter_error(py),
                msg,
                &[
                    ("field", s("dt")),
                    ("value", s(&format!("{dt:e}"))),
                    (
                        "expected",
                        s(&format!("dt <= {dt_max:.3e} s (stable for the contact law)")),
                    ),
                ],
            ),
            CoreError::UnknownName { what, name, valid } => raise_with(
                invalid_parameter_error(py),
                msg,
                &[
                    ("field", s(&what)),
                    ("value", s(&name)),
                    ("expected", s(&format!("one of: {valid}"))),
                ],
            ),
            CoreError::Diverged {
                step,
                time,
                ball,
                reason,
            } => raise_with(
                simulation_diverged(py),
                msg,
                &[
                    ("step", step.into_pyobject(py).expect("int").into_any()),
                    ("ball", ball.into_pyobject(py).expect("int").into_any()),
                    ("time", time.into_pyobject(py).expect("float").into_any()),
                    ("reason", s(&reason)),
                ],
            ),
            CoreError::Checkpoint(_) => CheckpointError::new_err(msg),
        }
    })
}

/// An `InvalidParameterError` raised by the binding itself (argument types and ranges that
/// the core cannot see, e.g. a string where a number belongs).
pub fn invalid(field: &str, value: impl std::fmt::Display, expected: &str) -> PyErr {
    to_pyerr(CoreError::InvalidParameter {
        field: field.into(),
        value: value.to_string(),
        expected: expected.into(),
    })
}

/// Run `f`, turning a Rust panic into a `PmillError` (never a `PanicException`).
pub fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = if let Some(s) = payload.downcast_ref::<&str>() {
                (*s).to_string()
            } else if let Some(s) = payload.downcast_ref::<String>() {
                s.clone()
            } else {
                "unknown panic".to_string()
            };
            Err(PmillError::new_err(format!(
                "internal error in pmill_rs: {what}. This is a bug; please report it with the model and \
                 the call that triggered it"
            )))
        }
    }
}

/// Add the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("PmillError", py.get_type::<PmillError>())?;
    m.add("InvalidParameterError", invalid_parameter_error(py))?;
    m.add("SimulationDiverged", simulation_diverged(py))?;
    m.add("CheckpointError", py.get_type::<CheckpointError>())?;
    Ok(())
}
