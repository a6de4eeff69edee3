//! The Python face of the crate (feature `python`), compiled into `pmill_rs._core`. A thin
//! layer: argument conversion, error mapping, GIL release and Arrow/numpy export. No
//! physics lives here; the Python package `python/pmill_rs/` builds the user API on top.

mod args;
mod arrow;
mod batch;
mod catalog;
mod droptest;
mod effects;
mod errors;
#[macro_use]
mod fields;
mod model;
mod simulation;
mod tracks;

use pyo3::prelude::*;

/// The compiled core of pmill_rs (PMILL, a 2D distinct-element model of grinding balls in
/// a planetary ball mill). Use the `pmill_rs` package rather than this module directly.
#[pymodule]
#[pyo3(name = "_core")]
fn core_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<simulation::PySimulation>()?;
    m.add_class::<batch::PyBatch>()?;
    m.add_function(wrap_pyfunction!(droptest::drop_test, m)?)?;
    m.add_function(wrap_pyfunction!(catalog::effect_catalog, m)?)?;
    m.add_function(wrap_pyfunction!(catalog::effect_search, m)?)?;
    m.add_function(wrap_pyfunction!(catalog::paper_damping, m)?)?;
    m.add_function(wrap_pyfunction!(catalog::batch_estimate, m)?)?;
    m.add_function(wrap_pyfunction!(arrow::event_columns, m)?)?;
    m.add_function(wrap_pyfunction!(tracks::departures_in_tracks, m)?)?;
    m.add_function(wrap_pyfunction!(tracks::free_flight_acceleration, m)?)?;
    m.add_function(wrap_pyfunction!(tracks::frame_map, m)?)?;
    m.add_function(wrap_pyfunction!(tracks::running_speeds, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    Ok(())
}

/// Panics inside the guard, with and without the GIL: tests check that this arrives as a
/// `PmillError`, never as a `PanicException`.
#[pyfunction]
fn _panic_for_tests(py: Python<'_>, detached: bool) -> PyResult<()> {
    errors::guard(|| {
        if detached {
            py.detach(|| panic!("deliberate panic (detached) for the tests"))
        } else {
            panic!("deliberate panic for the tests")
        }
    })
}
