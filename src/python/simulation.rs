//! `pmill_rs.Simulation`: a thin wrapper of [`crate::Simulation`]. `run` releases the GIL
//! in sub-chunks of about 50 ms and checks for signals between them, so Ctrl-C raises
//! `KeyboardInterrupt` promptly.

use super::args::float_arg;
use super::arrow::{departures_batch, events_batch, trajectory_batch};
use super::errors::{guard, invalid, to_pyerr, CheckpointError, PmillError};
use super::model::PyModel;
use crate::contact::CollisionEvent;
use crate::observe::Estimate;
use crate::params::Frame;
use crate::sim::Simulation;
use nalgebra::Vector2;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use pyo3_arrow::PyRecordBatch;
use std::collections::VecDeque;
use std::time::Instant;

/// Wall time aimed at for one GIL-free sub-chunk of `run` (s).
const SUBCHUNK_TARGET_S: f64 = 0.05;
const SUBCHUNK_MIN: u64 = 1_000;
const SUBCHUNK_MAX: u64 = 4_000_000;

pub(crate) fn vec2_array<'py>(py: Python<'py>, v: &[Vector2<f64>]) -> Bound<'py, numpy::PyArray2<f64>> {
    Array2::from_shape_fn((v.len(), 2), |(i, k)| v[i][k]).into_pyarray(py)
}

fn arrow_err(e: arrow_schema::ArrowError) -> PyErr {
    PmillError::new_err(format!("internal error building an Arrow batch: {e}"))
}

/// A running planetary-mill simulation: model, ball state, contact map with its spring
/// states, energy ledger and the on-line observers (departures, energies, maps,
/// histograms). Everything is SI. `checkpoint()` saves all of it; `Simulation.restore`
/// continues bit for bit.
#[pyclass(module = "pmill_rs", name = "Simulation")]
pub struct PySimulation {
    sim: Simulation,
    /// Events drained from the core but not yet handed out (by `drain_events(max_events)`).
    carry: VecDeque<CollisionEvent>,
    subchunk: u64,
}

impl PySimulation {
    /// The core simulation.
    pub(crate) fn core(&self) -> &Simulation {
        &self.sim
    }

    /// Wrap a core simulation (a batch's lane handed back).
    pub(crate) fn from_core(sim: Simulation) -> Self {
        Self::wrap(sim)
    }

    fn wrap(sim: Simulation) -> Self {
        PySimulation {
            sim,
            carry: VecDeque::new(),
            subchunk: 10_000,
        }
    }
}

fn put_estimate(d: &Bound<'_, PyDict>, name: &str, e: Estimate) -> PyResult<()> {
    d.set_item(name, e.value)?;
    d.set_item(format!("{name}_stderr"), e.stderr)
}

#[pymethods]
impl PySimulation {
    /// A new simulation of `model`: balls at rest in the vial frame on the hexagonal
    /// close-packed sites nearest the vial centre, t = 0. With `record_events` on, finished
    /// collision events are kept for `drain_events` (the observers see every event either way).
    #[new]
    #[pyo3(signature = (model, record_events = false))]
    fn py_new(model: &Bound<'_, PyModel>, record_events: bool) -> PyResult<Self> {
        guard(|| {
            let mut sim = Simulation::new(model.get().inner.clone()).map_err(to_pyerr)?;
            sim.set_record_events(record_events);
            Ok(Self::wrap(sim))
        })
    }

    /// Advance `steps` time steps, without the GIL. Raises `SimulationDiverged` (naming the
    /// step and the ball) if the state becomes non-physical, `KeyboardInterrupt` on Ctrl-C
    /// (between sub-chunks of about 50 ms; the state is then consistent at a step boundary).
    fn run(&mut self, py: Python<'_>, steps: i64) -> PyResult<()> {
        guard(|| {
            if steps < 0 {
                return Err(invalid("steps", steps, "must be an integer >= 0"));
            }
            let mut left = steps as u64;
            while left > 0 {
                let n = self.subchunk.min(left);
                let t0 = Instant::now();
                let sim = &mut self.sim;
                py.detach(|| sim.run_steps(n)).map_err(to_pyerr)?;
                left -= n;
                let elapsed = t0.elapsed().as_secs_f64();
                if n == self.subchunk {
                    if elapsed < 0.5 * SUBCHUNK_TARGET_S {
                        self.subchunk = (self.subchunk * 2).min(SUBCHUNK_MAX);
                    } else if elapsed > 2.0 * SUBCHUNK_TARGET_S {
                        self.subchunk = (self.subchunk / 2).max(SUBCHUNK_MIN);
                    }
                }
                py.check_signals()?;
            }
            Ok(())
        })
    }

    /// The model (immutable).
    #[getter]
    fn model(&self) -> PyModel {
        PyModel::new(self.sim.model().clone())
    }

    /// Simulated time t (s).
    #[getter]
    fn time(&self) -> f64 {
        self.sim.time
    }

    /// Steps taken since t = 0.
    #[getter]
    fn step(&self) -> u64 {
        self.sim.step
    }

    /// Number of balls.
    #[getter]
    fn n_balls(&self) -> usize {
        self.sim.balls.pos.len()
    }

    /// Number of contacts in progress.
    #[getter]
    fn n_contacts(&self) -> usize {
        self.sim.contacts().len()
    }

    /// Number of steps that cover `revolutions` vial revolutions (rotating frame), rounded
    /// to the nearest step.
    fn steps_for_revolutions(&self, revolutions: &Bound<'_, PyAny>) -> PyResult<u64> {
        let r = float_arg("revolutions", revolutions)?;
        if !(r.is_finite() && r >= 0.0) {
            return Err(invalid("revolutions", r, "must be finite and >= 0"));
        }
        guard(|| Ok(self.sim.steps_for_revolutions(r)))
    }

    /// Restart the observers' records at the current time (end of a warm-up). Flights in
    /// progress are kept, so a departure straddling the restart is counted once.
    fn reset_observers(&mut self) -> PyResult<()> {
        guard(|| {
            self.sim.reset_observers();
            Ok(())
        })
    }

    /// Turn event recording on or off (off discards events not yet drained).
    fn set_record_events(&mut self, on: bool) {
        self.sim.set_record_events(on);
        if !on {
            self.carry.clear();
        }
    }

    /// Number of finished events waiting to be drained.
    fn pending_events(&self) -> usize {
        self.carry.len() + self.sim.pending_events()
    }

    /// Take finished events (oldest first) as an Arrow record batch (columns in SI units,
    /// unit in each field's metadata); at most `max_events` if given, the rest stay pending.
    /// `polars.DataFrame(batch)` or `pyarrow.record_batch(batch)` reads it.
    #[pyo3(signature = (max_events = None))]
    fn drain_events(&mut self, max_events: Option<i64>) -> PyResult<PyRecordBatch> {
        guard(|| {
            let max = match max_events {
                None => usize::MAX,
                Some(m) if m >= 1 => m as usize,
                Some(m) => return Err(invalid("max_events", m, "must be an integer >= 1 (or None for all)")),
            };
            self.carry.extend(self.sim.drain_events());
            let k = max.min(self.carry.len());
            let taken: Vec<CollisionEvent> = self.carry.drain(..k).collect();
            Ok(PyRecordBatch::new(events_batch(&taken).map_err(arrow_err)?))
        })
    }

    /// Sample every ball's vial-frame position, velocity and spin every `every_steps` steps
    /// (0 turns sampling off and discards samples not yet drained).
    fn set_trajectory_sampling(&mut self, every_steps: i64) -> PyResult<()> {
        if every_steps < 0 {
            return Err(invalid("every_steps", every_steps, "must be an integer >= 0 (0 = off)"));
        }
        self.sim.set_trajectory_sampling(every_steps as u64);
        Ok(())
    }

    /// Take the trajectory samples recorded so far as an Arrow record batch: time (s),
    /// ball, x, y (m), vx, vy (m/s), spin (rad/s), all in the vial frame.
    fn drain_trajectory(&mut self) -> PyResult<PyRecordBatch> {
        guard(|| {
            let samples = self.sim.drain_trajectory();
            Ok(PyRecordBatch::new(trajectory_batch(&samples).map_err(arrow_err)?))
        })
    }

    /// Departures recorded since the last observer reset, as an Arrow record batch
    /// (ball, time s, x m, y m, vx m/s, vy m/s, angle rad, from_wall), vial frame.
    fn departures(&self) -> PyResult<PyRecordBatch> {
        guard(|| {
            let deps = &self.sim.observers().departures.departures;
            Ok(PyRecordBatch::new(departures_batch(deps).map_err(arrow_err)?))
        })
    }

    /// The run-level figures over completed revolutions: revolutions, period (s), n_balls,
    /// departures, slip_factor (-), energy_normal / energy_tangential / energy_total (J per
    /// revolution), power_normal / power_tangential / power_total / power_input (W),
    /// impacts_per_rev; each estimate also as `<name>_stderr` (NaN below two revolutions).
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            let s = self.sim.summary();
            let d = PyDict::new(py);
            d.set_item("revolutions", s.revolutions)?;
            d.set_item("period", s.period)?;
            d.set_item("n_balls", s.n_balls)?;
            d.set_item("departures", s.departures)?;
            put_estimate(&d, "slip_factor", s.slip_factor)?;
            put_estimate(&d, "energy_normal", s.energy_normal)?;
            put_estimate(&d, "energy_tangential", s.energy_tangential)?;
            put_estimate(&d, "energy_total", s.energy_total)?;
            put_estimate(&d, "power_normal", s.power_normal)?;
            put_estimate(&d, "power_tangential", s.power_tangential)?;
            put_estimate(&d, "power_total", s.power_total)?;
            put_estimate(&d, "power_input", s.power_input)?;
            put_estimate(&d, "impacts_per_rev", s.impacts_per_rev)?;
            Ok(d)
        })
    }

    /// Impact maps over the vial square [-R_v, R_v]^2 by impact point: `count`, `e_normal`
    /// (J), `e_tangential` (J), each a float64 array of shape (bins, bins) indexed
    /// [row = y, col = x] (row 0 at y = -R_v: use `origin="lower"` with imshow), plus `bins`,
    /// `half_width` (m) and `extent` (x0, x1, y0, y1) in m.
    fn maps<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            let m = &self.sim.observers().maps;
            let b = m.bins;
            let d = PyDict::new(py);
            for (name, v) in [
                ("count", &m.count),
                ("e_normal", &m.e_normal),
                ("e_tangential", &m.e_tangential),
            ] {
                let a = Array2::from_shape_vec((b, b), v.clone())
                    .map_err(|e| PmillError::new_err(format!("internal error: map shape: {e}")))?;
                d.set_item(name, a.into_pyarray(py))?;
            }
            d.set_item("bins", b)?;
            d.set_item("half_width", m.half_width)?;
            d.set_item("extent", (-m.half_width, m.half_width, -m.half_width, m.half_width))?;
            Ok(d)
        })
    }

    /// Histograms of impacts by energy dissipated per impact: `bin_width` (J), `edges` (J,
    /// bins + 1 values; the last bin also holds everything above), `normal` and
    /// `tangential` (uint64 counts per bin).
    fn histograms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            let h = &self.sim.observers().histograms;
            let d = PyDict::new(py);
            d.set_item("bin_width", h.bin_width)?;
            let edges: Vec<f64> = (0..=h.normal.len()).map(|k| k as f64 * h.bin_width).collect();
            d.set_item("edges", PyArray1::from_vec(py, edges))?;
            d.set_item("normal", PyArray1::from_slice(py, &h.normal))?;
            d.set_item("tangential", PyArray1::from_slice(py, &h.tangential))?;
            Ok(d)
        })
    }

    /// Cumulative energy flows since t = 0 (J): work_wall, work_pseudo, work_body,
    /// dissipated_normal, dissipated_tangential_dashpot, dissipated_tangential_slider,
    /// dissipated_rolling, dissipated_cohesion, dissipated_body (body effects and body
    /// expressions), dissipated_other (contact expressions), and the totals work_input and
    /// dissipated.
    fn ledger<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            let l = self.sim.ledger();
            let d = PyDict::new(py);
            d.set_item("work_wall", l.work_wall)?;
            d.set_item("work_pseudo", l.work_pseudo)?;
            d.set_item("work_body", l.work_body)?;
            d.set_item("dissipated_normal", l.dissipated_normal)?;
            d.set_item("dissipated_tangential_dashpot", l.dissipated_tangential_dashpot)?;
            d.set_item("dissipated_tangential_slider", l.dissipated_tangential_slider)?;
            d.set_item("dissipated_rolling", l.dissipated_rolling)?;
            d.set_item("dissipated_cohesion", l.dissipated_cohesion)?;
            d.set_item("dissipated_body", l.dissipated_body)?;
            d.set_item("dissipated_other", l.dissipated_other)?;
            d.set_item("work_input", l.work_input())?;
            d.set_item("dissipated", l.dissipated())?;
            Ok(d)
        })
    }

    /// Kinetic energy of the balls in the integration frame, translation + rotation (J).
    fn kinetic_energy(&self) -> PyResult<f64> {
        guard(|| Ok(self.sim.kinetic_energy()))
    }

    /// Elastic energy stored in the springs of the contacts in progress (J).
    fn stored_energy(&self) -> PyResult<f64> {
        guard(|| Ok(self.sim.stored_energy()))
    }

    /// The ball state as numpy arrays: `positions` (m) and `velocities` (m/s), shape (N, 2),
    /// in the vial frame (origin at the vial centre, axes turning with the arm); `spin`
    /// (rad/s, N) relative to the arm frame; and the integration-frame arrays
    /// `raw_positions`, `raw_velocities`, `raw_spin`, `raw_accelerations` (m/s^2),
    /// `raw_angular_accelerations` (rad/s^2); plus `time` (s), `step` and `frame`.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            let (p, v) = self.sim.vial_frame_state();
            let b = &self.sim.balls;
            // The physics the step runs (a speed-factor effect changes Ω), not the model.
            let m = self.sim.physics();
            // Lab-frame spins are absolute; the arm frame turns at Ω(t).
            let offset = match m.frame {
                Frame::Rotating => 0.0,
                Frame::Lab => m.mill.omega(self.sim.time),
            };
            let spin: Vec<f64> = b.spin.iter().map(|w| w - offset).collect();
            let d = PyDict::new(py);
            d.set_item("time", self.sim.time)?;
            d.set_item("step", self.sim.step)?;
            d.set_item("frame", m.frame.name())?;
            d.set_item("positions", vec2_array(py, &p))?;
            d.set_item("velocities", vec2_array(py, &v))?;
            d.set_item("spin", PyArray1::from_vec(py, spin))?;
            d.set_item("raw_positions", vec2_array(py, &b.pos))?;
            d.set_item("raw_velocities", vec2_array(py, &b.vel))?;
            d.set_item("raw_spin", PyArray1::from_slice(py, &b.spin))?;
            d.set_item("raw_accelerations", vec2_array(py, &b.acc))?;
            d.set_item("raw_angular_accelerations", PyArray1::from_slice(py, &b.alpha))?;
            Ok(d)
        })
    }

    /// The complete state (model, balls, contact map with spring states, time, ledger,
    /// observers, undrained events) as bytes; `Simulation.restore` continues bit for bit.
    fn checkpoint<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        guard(|| {
            if !self.carry.is_empty() {
                return Err(CheckpointError::new_err(format!(
                    "{} events were drained from the core but not yet handed out; call drain_events() \
                     before checkpoint()",
                    self.carry.len()
                )));
            }
            let bytes = self.sim.checkpoint().map_err(to_pyerr)?;
            Ok(PyBytes::new(py, &bytes))
        })
    }

    /// A simulation restored from `checkpoint()` bytes. Raises `CheckpointError` for data
    /// that is not a checkpoint of this format version.
    #[staticmethod]
    fn restore(data: &[u8]) -> PyResult<Self> {
        guard(|| {
            let sim = Simulation::restore(data).map_err(|e| match e {
                crate::error::PmillError::Checkpoint(_) => to_pyerr(e),
                other => CheckpointError::new_err(format!("checkpoint holds an invalid model: {other}")),
            })?;
            Ok(Self::wrap(sim))
        })
    }

    /// Pickling (and `copy.deepcopy`) through the checkpoint.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let py = slf.py();
        let restore = slf.get_type().getattr("restore")?;
        let data = slf.borrow().checkpoint(py)?;
        Ok((restore, (data,)))
    }

    fn __repr__(&self) -> String {
        format!(
            "Simulation(n_balls={}, step={}, time={:.6} s, frame='{}', contacts={})",
            self.sim.balls.pos.len(),
            self.sim.step,
            self.sim.time,
            self.sim.model().frame.name(),
            self.sim.contacts().len()
        )
    }
}
