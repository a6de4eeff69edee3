//! Many mills per step: a [`Batch`] steps up to [`lane_width`] mills of one ball count and
//! one frame together, one SIMD lane per mill (8 lanes of f64 with AVX-512, 4 with AVX2,
//! chosen when the program runs; 1 elsewhere).
//!
//! The mills may differ in every parameter, effect value, start, speed and time step. Each
//! lane gives, bit for bit, what [`Simulation`] gives for that mill alone: the same state,
//! events, energy books, departures, maps and histograms (`tests/batch.rs`). What users of
//! many-mill jobs (a diagnosis, an ensemble, a study) wait for is mills per second, and a
//! batch turns one mill's scalar arithmetic into vector arithmetic over the mills.
//!
//! A lane takes the paper's family of contact laws (volume Kelvin normal, Kelvin–Coulomb
//! tangential, with any parameters, as the catalog's wall damping and wall friction give)
//! and any body effects (drag, floor friction, a mill-speed factor); [`lane_refusal`] says
//! why a model cannot be a lane (Hertz, rolling resistance, cohesion, user expressions,
//! more than [`MAX_BALLS`] balls), and such a model runs as a plain [`Simulation`].
//!
//! Each lane follows a [`LanePlan`] (reset the observers after the warm-up, stop at a
//! step); lanes that stop early are written back into their simulations and the others go
//! on. A lane that diverges stops with the usual error naming its step and ball; the
//! others go on.

mod lanes;
mod simd;

pub use lanes::LanePlan;
use lanes::{lane_refusal as refusal, Lanes};

use crate::error::{invalid, PmillError, Result};
use crate::sim::Simulation;

/// Most balls a lane takes: every pair is tested every step (at most 171 pairs at 19
/// balls), which beats a neighbour list at these counts.
pub const MAX_BALLS: usize = 24;

/// Why `sim` cannot be a lane (`None` when it can).
pub fn lane_refusal(sim: &Simulation) -> Option<String> {
    refusal(sim)
}

/// Lanes per batch on this CPU: 8 with AVX-512, 4 with AVX2, else 1. `PMILL_LANES` (1, 4 or
/// 8) overrides it, within what the CPU has.
pub fn lane_width() -> usize {
    let best = best_width();
    match std::env::var("PMILL_LANES")
        .ok()
        .and_then(|s| s.trim().parse::<usize>().ok())
    {
        Some(w @ (1 | 4 | 8)) if w <= best => w,
        _ => best,
    }
}

fn best_width() -> usize {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return 8;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return 4;
        }
    }
    1
}

enum Group {
    W1(Box<Lanes<1>>),
    W4(Box<Lanes<4>>),
    W8(Box<Lanes<8>>),
}

/// Up to [`lane_width`] simulations stepped together (see the module docs).
pub struct Batch {
    group: Group,
}

macro_rules! each {
    ($g:expr, $x:ident => $body:expr) => {
        match $g {
            Group::W1($x) => $body,
            Group::W4($x) => $body,
            Group::W8($x) => $body,
        }
    };
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn advance_avx512(g: &mut Lanes<8>, steps: u64) -> bool {
    g.advance(steps)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn advance_avx2(g: &mut Lanes<4>, steps: u64) -> bool {
    g.advance(steps)
}

impl Batch {
    /// A batch of `sims` (one ball count, one frame, each accepted by [`lane_refusal`],
    /// at most [`lane_width`] of them), each continuing from its own state, with plans that
    /// stop at once (set them with [`Batch::set_plan`]).
    pub fn new(sims: Vec<Simulation>) -> Result<Self> {
        Self::with_width(sims, lane_width())
    }

    /// [`Batch::new`] with `width` lanes (rounded down to 1, 4 or 8, and to what the CPU
    /// has). Tests use it to compare widths.
    pub fn with_width(sims: Vec<Simulation>, width: usize) -> Result<Self> {
        // The widths there are kernels for, within what the CPU has.
        let width = match width.min(best_width()) {
            w if w >= 8 => 8,
            w if w >= 4 => 4,
            _ => 1,
        };
        if sims.is_empty() || sims.len() > width {
            return Err(invalid(
                "simulations",
                sims.len(),
                &format!("a batch takes 1 to {width} simulations on this CPU"),
            ));
        }
        let (n, frame) = (sims[0].balls.pos.len(), sims[0].physics().frame);
        for (k, s) in sims.iter().enumerate() {
            if s.balls.pos.len() != n || s.physics().frame != frame {
                return Err(invalid(
                    &format!("simulations[{k}]"),
                    format!("{} balls, {:?} frame", s.balls.pos.len(), s.physics().frame),
                    &format!("a batch's mills share one ball count and frame ({n} balls, {frame:?})"),
                ));
            }
            if let Some(why) = refusal(s) {
                return Err(invalid(
                    &format!("simulations[{k}]"),
                    why,
                    "a lane takes the paper's family of contact laws without expressions (run it alone)",
                ));
            }
        }
        let group = match width {
            8 => Group::W8(Box::new(Lanes::new(sims))),
            4 => Group::W4(Box::new(Lanes::new(sims))),
            _ => Group::W1(Box::new(Lanes::new(sims))),
        };
        Ok(Batch { group })
    }

    /// Number of simulations in the batch.
    pub fn len(&self) -> usize {
        each!(&self.group, g => g.real)
    }

    /// Whether the batch is empty (never: a batch holds at least one simulation).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Lanes of this batch's kernel.
    pub fn width(&self) -> usize {
        match self.group {
            Group::W1(_) => 1,
            Group::W4(_) => 4,
            Group::W8(_) => 8,
        }
    }

    /// Set simulation `k`'s plan. A reset or stop at the current step happens at once.
    pub fn set_plan(&mut self, k: usize, plan: LanePlan) -> Result<()> {
        each!(&mut self.group, g => {
            if k >= g.real {
                return Err(invalid("lane", k, &format!("must be below {}", g.real)));
            }
            if !g.live[k] {
                return Err(invalid("lane", k, "has stopped"));
            }
            let step = g.sims[k].step;
            if plan.until < step || plan.reset_at.is_some_and(|r| r < step || r > plan.until) {
                return Err(invalid(
                    "plan",
                    format!("{plan:?}"),
                    &format!("steps from the lane's step {step} on, reset_at ≤ until"),
                ));
            }
            g.plans[k] = plan;
            if plan.reset_at == Some(step) {
                g.sims[k].reset_observers();
                g.sims[k].set_record_events(plan.record_events_after_reset);
            }
            if plan.until == step {
                g.write_back(k);
                g.live[k] = false;
            }
            Ok(())
        })
    }

    /// Step every live lane toward its plan's end, at most `max_steps` steps. Returns
    /// whether some lane is still live.
    pub fn advance(&mut self, max_steps: u64) -> bool {
        match &mut self.group {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: a width-8 group exists only when the CPU has AVX-512 (`best_width`).
            Group::W8(g) => unsafe { advance_avx512(g, max_steps) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: a width-4 group exists only when the CPU has AVX2.
            Group::W4(g) => unsafe { advance_avx2(g, max_steps) },
            #[cfg(not(target_arch = "x86_64"))]
            Group::W8(g) => g.advance(max_steps),
            #[cfg(not(target_arch = "x86_64"))]
            Group::W4(g) => g.advance(max_steps),
            Group::W1(g) => g.advance(max_steps),
        }
    }

    /// Whether simulation `k` is still stepping.
    pub fn is_live(&self, k: usize) -> bool {
        each!(&self.group, g => k < g.real && g.live[k])
    }

    /// Simulation `k` as it stands: complete once it has stopped; while it is live its
    /// balls and contact map are those of when it joined (see [`Batch::is_live`]).
    pub fn simulation(&self, k: usize) -> &Simulation {
        each!(&self.group, g => &g.sims[k])
    }

    /// Take the finished events of simulation `k` kept so far.
    pub fn drain_events(&mut self, k: usize) -> Vec<crate::contact::CollisionEvent> {
        each!(&mut self.group, g => g.sims[k].drain_events())
    }

    /// The error simulation `k` stopped with, if any.
    pub fn error(&self, k: usize) -> Option<&PmillError> {
        each!(&self.group, g => g.errors[k].as_ref())
    }

    /// The simulations, each written back as it stands, with the error each stopped with.
    pub fn into_simulations(self) -> Vec<(Simulation, Option<PmillError>)> {
        each!(self.group, g => {
            let mut g = *g;
            for l in 0..g.real {
                if g.live[l] {
                    g.write_back(l);
                }
            }
            let errors = std::mem::take(&mut g.errors);
            g.sims.into_iter().zip(errors).take(g.real).collect()
        })
    }
}
