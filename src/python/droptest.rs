//! `pmill_rs._core.drop_test`: the paper's calibration experiment through the core's
//! [`crate::droptest::drop_test`].

use super::args::float_arg;
use super::errors::{guard, invalid, to_pyerr};
use super::model::PyModel;
use crate::droptest::{drop_test as core_drop_test, Surface};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A normal impact of one ball of `model` at `impact_speed` (m/s) on `surface`: "wall" (a
/// flat plate of the vial material, the ball-wall law, the paper's experiment) or "ball"
/// (an identical free ball head on, the ball-ball law, `impact_speed` the relative speed),
/// integrated with the model's law and time step. Returns a dict: `restitution` (-),
/// `contact_duration` (s), `peak_force` (N), `max_overlap` (m), `dissipated` (J),
/// `impact_speed` (m/s), `surface`, and the curve `time` (s), `force` (N), `overlap` (m)
/// as float64 arrays.
#[pyfunction]
#[pyo3(signature = (model, impact_speed, surface = None))]
pub fn drop_test<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyModel>,
    impact_speed: &Bound<'py, PyAny>,
    surface: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        let v = float_arg("impact_speed", impact_speed)?;
        let name: String = match surface {
            None => "wall".to_string(),
            Some(obj) => obj.extract().map_err(|_| {
                let shown = obj.repr().map(|r| r.to_string()).unwrap_or_default();
                invalid("surface", shown, "must be a string: one of wall, ball")
            })?,
        };
        let s = Surface::from_name(&name).map_err(to_pyerr)?;
        let r = core_drop_test(&model.get().inner, v, s).map_err(to_pyerr)?;
        let d = PyDict::new(py);
        d.set_item("impact_speed", r.impact_speed)?;
        d.set_item("surface", name)?;
        d.set_item("restitution", r.restitution)?;
        d.set_item("contact_duration", r.contact_duration)?;
        d.set_item("peak_force", r.peak_force)?;
        d.set_item("max_overlap", r.max_overlap)?;
        d.set_item("dissipated", r.dissipated)?;
        d.set_item("time", PyArray1::from_vec(py, r.time))?;
        d.set_item("force", PyArray1::from_vec(py, r.force))?;
        d.set_item("overlap", PyArray1::from_vec(py, r.overlap))?;
        Ok(d)
    })
}
