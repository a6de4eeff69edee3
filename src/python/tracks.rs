//! Track analysis from the engine: `departures_in_tracks`, the departure counter over
//! sampled tracks ([`crate::observe::departures_in_tracks`]), and
//! `free_flight_acceleration`, the model's acceleration of a free ball, and `frame_map`,
//! its frame terms as an affine map ([`crate::free_flight::FreeFlight`]).

use super::arrow::departures_batch;
use super::errors::{guard, invalid, to_pyerr, PmillError};
use super::model::PyModel;
use crate::free_flight::FreeFlight;
use crate::observe::{departures_in_tracks as core_departures, Tracks};
use nalgebra::Vector2;
use numpy::{PyArray1, PyReadonlyArray1};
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

/// Two arrays: x and y components.
type Components<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// The model's acceleration of free balls in the vial frame, from the engine's own frame
/// terms and body effects ([`crate::free_flight::FreeFlight`]): `x`, `y` (m), `vx`, `vy` (m/s),
/// `spin` (rad/s) and `t` (s), equal-length arrays. Returns `(ax, ay)` (m/s²); with
/// `body_only`, the body effects' part alone (without the pseudo-forces).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn free_flight_acceleration<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyModel>,
    x: PyReadonlyArray1<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    vx: PyReadonlyArray1<'py, f64>,
    vy: PyReadonlyArray1<'py, f64>,
    spin: PyReadonlyArray1<'py, f64>,
    t: PyReadonlyArray1<'py, f64>,
    body_only: bool,
) -> PyResult<Components<'py>> {
    guard(|| {
        let cols = [
            x.as_slice()?,
            y.as_slice()?,
            vx.as_slice()?,
            vy.as_slice()?,
            spin.as_slice()?,
            t.as_slice()?,
        ];
        let n = cols[0].len();
        for (name, c) in ["y", "vx", "vy", "spin", "t"].iter().zip(&cols[1..]) {
            if c.len() != n {
                return Err(invalid(
                    name,
                    format!("{} values", c.len()),
                    &format!("must have as many values as x ({n})"),
                ));
            }
        }
        let mut flight = FreeFlight::new(&model.get().inner).map_err(to_pyerr)?;
        let (ax, ay): (Vec<f64>, Vec<f64>) = py.detach(|| {
            (0..n)
                .map(|k| {
                    let (a, _) = flight.acceleration_of(
                        body_only,
                        Vector2::new(cols[0][k], cols[1][k]),
                        Vector2::new(cols[2][k], cols[3][k]),
                        cols[4][k],
                        cols[5][k],
                    );
                    (a.x, a.y)
                })
                .unzip()
        });
        Ok((PyArray1::from_vec(py, ax), PyArray1::from_vec(py, ay)))
    })
}

/// A 2 × 2 matrix as rows.
type Rows2 = [[f64; 2]; 2];

/// The vial frame's terms once the mill runs at speed, as the affine map they are in a
/// free ball's state ([`crate::free_flight::FreeFlight::frame_map`]): `(a0, jr, jv)` with
/// a = a0 + jr·r + jv·v (m/s², s⁻², s⁻¹; matrices as rows), from the resolved model (a
/// `mill_speed_factor` effect included).
#[pyfunction]
pub fn frame_map(model: &Bound<'_, PyModel>) -> PyResult<([f64; 2], Rows2, Rows2)> {
    guard(|| {
        let flight = FreeFlight::new(&model.get().inner).map_err(to_pyerr)?;
        let (a0, jr, jv) = flight.frame_map(f64::INFINITY);
        let rows = |j: nalgebra::Matrix2<f64>| [[j[(0, 0)], j[(0, 1)]], [j[(1, 0)], j[(1, 1)]]];
        Ok(([a0.x, a0.y], rows(jr), rows(jv)))
    })
}

/// The speeds the mill runs at once spun up, from the resolved model (a `mill_speed_factor`
/// effect included): `(arm speed Ω, wall speed in the arm frame (k − 1) Ω)` (rad/s).
#[pyfunction]
pub fn running_speeds(model: &Bound<'_, PyModel>) -> PyResult<(f64, f64)> {
    guard(|| {
        let physics = model.get().inner.physics().map_err(to_pyerr)?;
        let omega = physics.mill.omega(f64::INFINITY);
        Ok((omega, physics.mill.wall_speed_relative(f64::INFINITY)))
    })
}
