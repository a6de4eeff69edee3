//! `pmill_rs._core.departures_in_tracks`: the engine's departure counter over sampled
//! tracks ([`crate::observe::departures_in_tracks`]).

use super::arrow::departures_batch;
use super::errors::{guard, to_pyerr, PmillError};
use super::model::PyModel;
use crate::observe::{departures_in_tracks as core_departures, Tracks};
use nalgebra::Vector2;
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3_arrow::PyRecordBatch;

/// Departures in sampled tracks of `n_balls` balls under `model`'s departure rule, counted
/// by the engine's own counter frame by frame: `times` (s, one per frame), `x`, `y` (m),
/// `vx`, `vy` (m/s) in the vial frame, `contacts` (contacts detected per sample) and
/// `touches_wall` (bool), each frame-major (frame k's ball i at k * n_balls + i). Returns
/// an Arrow record batch like `Simulation.departures()`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn departures_in_tracks(
    py: Python<'_>,
    model: &Bound<'_, PyModel>,
    n_balls: usize,
    times: PyReadonlyArray1<'_, f64>,
    x: PyReadonlyArray1<'_, f64>,
    y: PyReadonlyArray1<'_, f64>,
    vx: PyReadonlyArray1<'_, f64>,
    vy: PyReadonlyArray1<'_, f64>,
    contacts: PyReadonlyArray1<'_, u32>,
    touches_wall: PyReadonlyArray1<'_, bool>,
) -> PyResult<PyRecordBatch> {
    guard(|| {
        let (x, y, vx, vy) = (x.as_slice()?, y.as_slice()?, vx.as_slice()?, vy.as_slice()?);
        let pos: Vec<Vector2<f64>> = x.iter().zip(y).map(|(a, b)| Vector2::new(*a, *b)).collect();
        let vel: Vec<Vector2<f64>> = vx.iter().zip(vy).map(|(a, b)| Vector2::new(*a, *b)).collect();
        let (times, contacts, touches_wall) = (times.as_slice()?, contacts.as_slice()?, touches_wall.as_slice()?);
        let m = &model.get().inner;
        let deps = py
            .detach(|| {
                core_departures(
                    m,
                    &Tracks {
                        n_balls,
                        times,
                        pos: &pos,
                        vel: &vel,
                        contacts,
                        touches_wall,
                    },
                )
            })
            .map_err(to_pyerr)?;
        let batch = departures_batch(&deps)
            .map_err(|e| PmillError::new_err(format!("internal error building an Arrow batch: {e}")))?;
        Ok(PyRecordBatch::new(batch))
    })
}
