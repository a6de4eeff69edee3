//! `pmill_rs._core.Batch`: a thin wrapper of [`crate::Batch`] (mills stepped together, one
//! SIMD lane each). `advance` releases the GIL in sub-chunks of about 50 ms and checks for
//! signals between them, so Ctrl-C raises `KeyboardInterrupt` promptly.

use super::errors::{guard, invalid, to_pyerr};
use super::simulation::PySimulation;
use crate::batch::{lane_refusal, lane_width, Batch, LanePlan};
use pyo3::prelude::*;
use std::time::Instant;

/// Wall time aimed at for one GIL-free sub-chunk of `advance` (s).
const SUBCHUNK_TARGET_S: f64 = 0.05;

/// Up to `Batch.lane_width()` simulations of one ball count and frame, stepped together
/// (one SIMD lane each); each gives, bit for bit, what it would give alone. Each follows
/// its plan (`set_plan`); `simulations()` returns them, each with the error it stopped
/// with (`SimulationDiverged`) or None.
#[pyclass(module = "pmill_rs._core", name = "Batch")]
pub struct PyBatch {
    inner: Option<Batch>,
    subchunk: u64,
}

impl PyBatch {
    fn batch(&mut self) -> PyResult<&mut Batch> {
        self.inner
            .as_mut()
            .ok_or_else(|| invalid("batch", "finished", "a batch whose simulations() were not yet taken"))
    }
}

#[pymethods]
impl PyBatch {
    /// A batch continuing from copies of `simulations` (the originals are left as they are).
    #[new]
    fn py_new(simulations: Vec<PyRef<'_, PySimulation>>) -> PyResult<Self> {
        guard(|| {
            let sims = simulations.iter().map(|s| s.core().clone()).collect();
            let inner = Batch::new(sims).map_err(to_pyerr)?;
            Ok(PyBatch {
                inner: Some(inner),
                subchunk: 2_000,
            })
        })
    }

    /// Lanes per batch on this CPU (8 with AVX-512, 4 with AVX2, else 1; `PMILL_LANES`
    /// lowers it).
    #[staticmethod]
    fn lane_width() -> usize {
        lane_width()
    }

    /// Why `simulation` cannot be a lane (None when it can).
    #[staticmethod]
    fn refusal(simulation: PyRef<'_, PySimulation>) -> Option<String> {
        lane_refusal(simulation.core())
    }

    /// Number of simulations.
    fn __len__(&mut self) -> PyResult<usize> {
        Ok(self.batch()?.len())
    }

    /// Simulation `k` resets its observers after absolute step `reset_at` (the end of its
    /// warm-up; None: never), keeps finished events from then on if `record_events`, and
    /// stops after absolute step `until`.
    #[pyo3(signature = (k, until, reset_at = None, record_events = false))]
    fn set_plan(&mut self, k: usize, until: u64, reset_at: Option<u64>, record_events: bool) -> PyResult<()> {
        guard(|| {
            let plan = LanePlan {
                reset_at,
                record_events_after_reset: record_events,
                until,
            };
            self.batch()?.set_plan(k, plan).map_err(to_pyerr)
        })
    }

    /// Step every live simulation toward its plan's end, at most `max_steps` steps, without
    /// the GIL. Returns whether some simulation is still live. Ctrl-C raises
    /// KeyboardInterrupt between sub-chunks of about 50 ms (the batch stays consistent at a
    /// step boundary and can be advanced further).
    fn advance(&mut self, py: Python<'_>, max_steps: u64) -> PyResult<bool> {
        guard(|| {
            let mut left = max_steps;
            let mut subchunk = self.subchunk;
            let batch = self.batch()?;
            let mut live = true;
            while left > 0 && live {
                let n = subchunk.min(left);
                let t0 = Instant::now();
                live = py.detach(|| batch.advance(n));
                left -= n;
                let elapsed = t0.elapsed().as_secs_f64();
                if n == subchunk {
                    if elapsed < 0.5 * SUBCHUNK_TARGET_S {
                        subchunk = (subchunk * 2).min(1_000_000);
                    } else if elapsed > 2.0 * SUBCHUNK_TARGET_S {
                        subchunk = (subchunk / 2).max(500);
                    }
                }
                py.check_signals()?;
            }
            self.subchunk = subchunk;
            Ok(live)
        })
    }

    /// Whether simulation `k` is still stepping.
    fn is_live(&mut self, k: usize) -> PyResult<bool> {
        Ok(self.batch()?.is_live(k))
    }

    /// The simulations, each as it stands, with the error it stopped with (an exception
    /// object, not raised) or None. The batch is finished afterwards.
    fn simulations(&mut self, py: Python<'_>) -> PyResult<Vec<(PySimulation, Option<Py<PyAny>>)>> {
        guard(|| {
            let batch = self
                .inner
                .take()
                .ok_or_else(|| invalid("batch", "finished", "a batch whose simulations() were not yet taken"))?;
            Ok(batch
                .into_simulations()
                .into_iter()
                .map(|(sim, err)| {
                    let err = err.map(|e| to_pyerr(e).into_value(py).into_any());
                    (PySimulation::from_core(sim), err)
                })
                .collect())
        })
    }
}
