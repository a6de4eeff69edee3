//! An accuracy-controlled time step (`dt = "auto"` in Python).
//!
//! The step is chosen by what it must get right, not by a rule of thumb: the largest dt at
//! which
//!
//! 1. every drop test of the model's own laws and effects — ball on wall and ball on ball,
//!    at [`DROP_SPEEDS`] (the range of impact speeds in a planetary mill) — gives a
//!    restitution within [`RESTITUTION_TOLERANCE`] of its dt → 0 value (taken at
//!    [`REFERENCE_FRACTION`] of the stability limit, where the error is far below the
//!    tolerance: it shrinks as dt² for the velocity-Verlet step), and
//! 2. the energy audit of a short run of the model's mill closes: the work put in less the
//!    kinetic change, the dissipation and the change of stored spring energy, within
//!    [`AUDIT_TOLERANCE`] of the wall's work over [`AUDIT_REVOLUTIONS`] vial revolutions
//!    after one of warm-up.
//!
//! The candidates run down from the stability limit [`Model::max_time_step`] (ten steps in
//! the shortest contact) by factors of [`SHRINK`]; the first that passes both is chosen.
//!
//! What limits the step depends on the filling. With a few balls, mostly in flight, the
//! audit closes to 1e-5 even at the stability limit and the restitution would allow it: the
//! limit itself is chosen. In a bed (8–16 balls of the paper's model) the audit decides, for
//! two reasons that add. Its residual grows somewhat faster than dt² (at 8 balls 2.9e-4 of
//! the wall's work at 1e-6 s, 9.6e-4 at 1.5e-6 s). And the velocity-Verlet step treats the
//! tangential dashpot C_t explicitly: a ball held by several sticking contacts sees their
//! dashpots add. One contact's C_t dt / m_t is 0.19 at 1e-6 s for the paper's ball-ball
//! pair (m_t the mass a tangential force moves: m / 3.5 per ball with its spin), so a ball
//! with four or five contacts nears the explicit bound at 1.5e-6 s. At 16 balls that
//! dominates: the residual jumps from 4e-4 at 1e-6 s to 2e-2 at 1.5e-6 s and 5e-2 at 2e-6
//! s, and with C_t quartered it is 2e-3 at 2e-6 s (`tests/physics.rs`,
//! `tangential_dashpot_limits_the_step_in_a_bed`); at 8 balls quartering C_t changes
//! nothing at 1.5e-6 s and halves the residual at 2e-6 s (3.9e-3 → 1.7e-3). A step of 2e-6
//! s in a bed would need both an implicit tangential dashpot and a smaller integration
//! error: changes of the model's numerics.

use crate::droptest::{drop_test, Surface};
use crate::error::{PmillError, Result};
use crate::params::Model;
use crate::sim::Simulation;

/// Largest allowed departure of a drop-test restitution from its dt → 0 value.
pub const RESTITUTION_TOLERANCE: f64 = 0.003;
/// Largest allowed energy-audit residual, as a fraction of the wall's work.
pub const AUDIT_TOLERANCE: f64 = 1e-3;
/// Impact speeds of the drop tests (m/s).
pub const DROP_SPEEDS: [f64; 3] = [0.5, 2.0, 4.0];
/// The reference (dt → 0) drop tests run at this fraction of the stability limit.
pub const REFERENCE_FRACTION: f64 = 1.0 / 64.0;
/// Vial revolutions of the audit run (after one revolution of warm-up).
pub const AUDIT_REVOLUTIONS: f64 = 1.0;
/// Ratio of successive candidate steps.
pub const SHRINK: f64 = 0.85;
/// Candidates tried before giving up (the last is 0.85^24 ≈ 2 % of the stability limit).
const MAX_CANDIDATES: usize = 25;

/// The outcome of [`auto_time_step`]: the step chosen and what it was judged by.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeStepChoice {
    /// The chosen time step (s).
    pub dt: f64,
    /// The stability limit the search started from, [`Model::max_time_step`] (s).
    pub max_time_step: f64,
    /// Largest |e(dt) − e(dt → 0)| over the drop tests at the chosen step.
    pub restitution_error: f64,
    /// |audit residual| / wall work of the audit run at the chosen step.
    pub audit_error: f64,
    /// Every candidate tried: (dt, restitution error, audit error or NaN when the drop
    /// tests already failed).
    pub tried: Vec<(f64, f64, f64)>,
}

impl TimeStepChoice {
    /// What kept the step from being larger: [`LimitedBy::StabilityLimit`] when the first
    /// candidate passed, else the test the larger candidate just before the chosen one
    /// failed (its audit is NaN when it already failed the drop tests).
    pub fn limited_by(&self) -> LimitedBy {
        match self.tried.iter().rev().nth(1) {
            None => LimitedBy::StabilityLimit,
            Some((_, _, a)) if a.is_nan() => LimitedBy::Restitution,
            Some(_) => LimitedBy::EnergyAudit,
        }
    }
}

/// What kept an accuracy-controlled step from being larger (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitedBy {
    /// The first candidate, the stability limit itself, passed both tests.
    StabilityLimit,
    /// The next larger candidate failed the drop-test restitution tolerance.
    Restitution,
    /// The next larger candidate passed the drop tests but not the energy audit.
    EnergyAudit,
}

impl LimitedBy {
    /// Name used in reports ("stability limit", "restitution", "energy audit").
    pub fn name(self) -> &'static str {
        match self {
            LimitedBy::StabilityLimit => "stability limit",
            LimitedBy::Restitution => "restitution",
            LimitedBy::EnergyAudit => "energy audit",
        }
    }
}

/// Residual of the energy audit, input − ΔKE − dissipated − Δstored, as a fraction of the
/// wall's work, over `revolutions` vial revolutions after `warmup` of the model's mill.
pub fn audit_error(model: &Model, warmup: f64, revolutions: f64) -> Result<f64> {
    let mut sim = Simulation::new(model.clone())?;
    sim.run_steps(sim.steps_for_revolutions(warmup))?;
    let l0 = *sim.ledger();
    let (ke0, st0) = (sim.kinetic_energy(), sim.stored_energy());
    sim.run_steps(sim.steps_for_revolutions(revolutions))?;
    let l1 = *sim.ledger();
    let input = l1.work_input() - l0.work_input();
    let dissipated = l1.dissipated() - l0.dissipated();
    let residual = input - (sim.kinetic_energy() - ke0) - dissipated - (sim.stored_energy() - st0);
    let wall = l1.work_wall - l0.work_wall;
    if wall.abs() < 1e-12 {
        // A charge the wall does no work on (e.g. one ball at rest): judge by the input.
        return Ok(if input.abs() > 1e-12 {
            (residual / input).abs()
        } else {
            0.0
        });
    }
    Ok((residual / wall).abs())
}

fn restitutions(model: &Model) -> Result<Vec<f64>> {
    let mut out = Vec::with_capacity(2 * DROP_SPEEDS.len());
    for surface in [Surface::Wall, Surface::Ball] {
        for &v in &DROP_SPEEDS {
            out.push(drop_test(model, v, surface)?.restitution);
        }
    }
    Ok(out)
}

/// The largest time step that keeps the model's drop tests within `restitution_tolerance`
/// of their dt → 0 restitution and its energy audit within `audit_tolerance` of the wall's
/// work (see the module documentation). The model's own `dt` is ignored.
pub fn auto_time_step(model: &Model, restitution_tolerance: f64, audit_tolerance: f64) -> Result<TimeStepChoice> {
    crate::error::positive("restitution_tolerance", restitution_tolerance)?;
    crate::error::positive("audit_tolerance", audit_tolerance)?;
    // The model's own dt is ignored: validate the rest with a step far below any limit.
    let mut m = model.clone();
    m.dt = 1e-12;
    // The stability limit hangs on the resolved laws (a Hertz effect changes the contact
    // time), not on the model's base laws: the limit validation checks dt against.
    let limit = crate::physics::Physics::resolve(m.clone())?.max_time_step();
    m.dt = limit * REFERENCE_FRACTION;
    let reference = restitutions(&m)?;
    let mut tried = Vec::new();
    let mut dt = limit;
    for _ in 0..MAX_CANDIDATES {
        m.dt = dt;
        let e = restitutions(&m)?;
        let err = e.iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        if err > restitution_tolerance {
            tried.push((dt, err, f64::NAN));
            dt *= SHRINK;
            continue;
        }
        let audit = audit_error(&m, 1.0, AUDIT_REVOLUTIONS)?;
        tried.push((dt, err, audit));
        if audit <= audit_tolerance {
            return Ok(TimeStepChoice {
                dt,
                max_time_step: limit,
                restitution_error: err,
                audit_error: audit,
                tried,
            });
        }
        dt *= SHRINK;
    }
    Err(PmillError::InvalidParameter {
        field: "dt".into(),
        value: "auto".into(),
        expected: format!(
            "no time step down to {dt:.3e} s meets the restitution tolerance {restitution_tolerance} and the audit tolerance {audit_tolerance}: loosen them or set dt"
        ),
    })
}
