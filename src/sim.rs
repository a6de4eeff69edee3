//! The step pipeline. One step reads top to bottom:
//!
//! 1. **kick–drift**: v ← v + ½ a dt, x ← x + v dt (half-step velocity, new positions);
//! 2. **predict**: v* = v + ½ a_old dt, the full-step velocity estimate the velocity-dependent
//!    forces (dashpots, Coriolis, tangential slip) are evaluated with;
//! 3. **detect and respond**: ball-wall contacts (exact circle test), ball-ball contacts
//!    (broad phase, then parry's ball-ball narrow phase); each contact's law updates its
//!    history in the persistent contact map and returns forces and this step's energy;
//! 4. **body forces**: the frame's pseudo-forces (rotating frame) and effect forces;
//! 5. **kick**: a ← F/m, v ← v + ½ a dt (and the same for spins);
//! 6. **bookkeeping**: contacts not seen this step cease and become events; observers see
//!    the events and each ball; the divergence guard checks the state.
//!
//! This is velocity Verlet with a predicted velocity for the velocity-dependent forces.
//! At dt = 1e-6 s it reproduces the drop-test restitution e = 0.506 at 2 m/s (MODEL.md),
//! where symplectic Euler gives 0.496, and it holds e to 0.001 at dt = 2e-6 s.
//!
//! Energy ledger: the work the wall, the pseudo-forces and effects do on the balls is booked
//! as power × dt at the force evaluation; dissipation is booked by the laws. The audit
//! `input = ΔKE + dissipated + Δstored` is then closed only up to the integrator's error,
//! which shrinks with dt (see tests/physics.rs).

use crate::contact::{CollisionEvent, ContactKind, ContactMap, ContactRecord, WALL};
use crate::effects::BodyContext;
use crate::error::{PmillError, Result};
use crate::laws::{ContactKinematics, ContactState, OverlapShape};
use crate::observe::{BallView, Observers, StepFlows, Summary};
use crate::params::{hex_sites, Frame, Model};
use nalgebra::{Isometry2, Vector2};
use parry2d_f64::query::details::contact_ball_ball;
use parry2d_f64::shape::Ball;
use serde::{Deserialize, Serialize};

/// Above this many balls the neighbour list is built by sort-and-sweep along x instead of all pairs.
const SWEEP_THRESHOLD: usize = 48;
/// Skin of the neighbour list, in ball radii: pairs closer than 2R + skin are listed.
const VERLET_SKIN: f64 = 0.2;

#[inline]
fn perp(v: Vector2<f64>) -> Vector2<f64> {
    // ẑ × v
    Vector2::new(-v.y, v.x)
}

#[inline]
fn rotate(v: Vector2<f64>, angle: f64) -> Vector2<f64> {
    let (s, c) = angle.sin_cos();
    Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// Kinematic state of the balls (structure of arrays), in the integration frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BallState {
    /// Centre positions (m). Rotating frame: relative to the vial centre. Lab frame:
    /// relative to the mill axis.
    pub pos: Vec<Vector2<f64>>,
    /// Velocities (m/s).
    pub vel: Vec<Vector2<f64>>,
    /// Spins about +z (rad/s).
    pub spin: Vec<f64>,
    /// Accelerations from the last force evaluation (m/s²).
    pub acc: Vec<Vector2<f64>>,
    /// Angular accelerations from the last force evaluation (rad/s²).
    pub alpha: Vec<f64>,
}

/// One ball's state at one sampled instant, in the vial frame (origin at the vial centre,
/// axes turning with the arm, +x away from the mill axis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySample {
    /// Time (s).
    pub time: f64,
    /// Ball index.
    pub ball: u32,
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Velocity x (m/s), relative to the vial frame.
    pub vx: f64,
    /// Velocity y (m/s).
    pub vy: f64,
    /// Spin about +z relative to the vial frame (rad/s).
    pub spin: f64,
}

/// Cumulative energy flows since t = 0 (J).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyLedger {
    /// Work done on the balls by the vial wall.
    pub work_wall: f64,
    /// Work done by the pseudo-forces (rotating frame).
    pub work_pseudo: f64,
    /// Work done by body-force effects.
    pub work_body: f64,
    /// Dissipated in normal dashpots.
    pub dissipated_normal: f64,
    /// Dissipated in tangential dashpots.
    pub dissipated_tangential_dashpot: f64,
    /// Dissipated in Coulomb sliders.
    pub dissipated_tangential_slider: f64,
    /// Dissipated by other contact-law parts.
    pub dissipated_other: f64,
}

impl EnergyLedger {
    /// Total work input (J).
    pub fn work_input(&self) -> f64 {
        self.work_wall + self.work_pseudo + self.work_body
    }
    /// Total dissipated (J).
    pub fn dissipated(&self) -> f64 {
        self.dissipated_normal
            + self.dissipated_tangential_dashpot
            + self.dissipated_tangential_slider
            + self.dissipated_other
    }
}

/// Quantities derived from the model once (not saved: rebuilt from the model).
#[derive(Debug, Clone, Copy, Default)]
struct Derived {
    mass: f64,
    inertia: f64,
    radius: f64,
    vial_radius: f64,
    arm_radius: f64,
    max_overlap: f64,
    relax_wall: f64,
    relax_ball: f64,
}

impl Derived {
    fn new(m: &Model) -> Self {
        Derived {
            mass: m.ball_mass(),
            inertia: m.balls.inertia(),
            radius: m.balls.radius,
            vial_radius: m.mill.vial_radius,
            arm_radius: m.mill.arm_radius,
            max_overlap: m.recording.max_overlap_fraction * m.balls.radius,
            relax_wall: m.ball_wall.tangential.relaxation(m.dt),
            relax_ball: m.ball_ball.tangential.relaxation(m.dt),
        }
    }
}

/// Where the vial is and how its wall moves, in the integration frame, at one instant.
#[derive(Debug, Clone, Copy)]
struct WallKinematics {
    /// Vial centre (m).
    centre: Vector2<f64>,
    /// Vial centre velocity (m/s).
    centre_vel: Vector2<f64>,
    /// Wall angular velocity (rad/s).
    wall_spin: f64,
    /// Rotation taking integration-frame axes to vial-frame (arm) axes (rad).
    to_vial: f64,
    /// Arm angular velocity Ω (rad/s), for mapping velocities into the vial frame.
    omega: f64,
    /// dΩ/dt (rad/s²).
    omega_dot: f64,
}

/// A planetary-mill simulation: the model, the state, the contact map, the energy ledger
/// and the observers. Everything needed to continue a run bit for bit is in here and is
/// saved by [`Simulation::checkpoint`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Simulation {
    model: Model,
    /// The model with its effects resolved into laws, body forces and kinematics: what the
    /// step loop runs. Derived from `model` (saved too, and checked on restore).
    physics: Model,
    /// Ball state.
    pub balls: BallState,
    /// Simulated time (s).
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    contacts: ContactMap,
    ledger: EnergyLedger,
    observers: Observers,
    /// Finished events not yet drained (only when `record_events` is on).
    pending: Vec<CollisionEvent>,
    record_events: bool,
    /// Sample every ball's vial-frame state every this many steps (0 = off).
    trajectory_every: u64,
    /// Trajectory samples not yet drained.
    trajectory: Vec<TrajectorySample>,
    #[serde(skip)]
    scratch: Scratch,
}

#[derive(Debug, Clone, Default)]
struct Scratch {
    derived: Derived,
    exprs: crate::expr::CompiledExpressions,
    vpred: Vec<Vector2<f64>>,
    wpred: Vec<f64>,
    force: Vec<Vector2<f64>>,
    torque: Vec<f64>,
    contacts: Vec<u32>,
    touches_wall: Vec<bool>,
    order: Vec<u32>,
    candidates: Vec<(u32, u32)>,
    verlet: VerletList,
}

/// Neighbour list of the broad phase. Scratch: not saved, rebuilt after a restore. Its
/// pairs are kept in canonical (i, j) order, so the contacts found and the order their
/// forces are summed in do not depend on when it was built.
#[derive(Debug, Clone, Default)]
struct VerletList {
    valid: bool,
    pairs: Vec<(u32, u32)>,
    reference: Vec<Vector2<f64>>,
}

impl VerletList {
    fn rebuild(&mut self, pos: &[Vector2<f64>], cutoff: f64, order: &mut [u32]) {
        let n = pos.len();
        let c2 = cutoff * cutoff;
        self.pairs.clear();
        if n <= SWEEP_THRESHOLD {
            for i in 0..n {
                for j in i + 1..n {
                    if (pos[j] - pos[i]).norm_squared() < c2 {
                        self.pairs.push((i as u32, j as u32));
                    }
                }
            }
        } else {
            // Sort-and-sweep along x with a total order (x, then index).
            order.sort_unstable_by(|&a, &c| pos[a as usize].x.total_cmp(&pos[c as usize].x).then(a.cmp(&c)));
            for a in 0..n {
                let i = order[a] as usize;
                for &jj in &order[a + 1..] {
                    let j = jj as usize;
                    if pos[j].x - pos[i].x >= cutoff {
                        break;
                    }
                    if (pos[j] - pos[i]).norm_squared() < c2 {
                        self.pairs.push((i.min(j) as u32, i.max(j) as u32));
                    }
                }
            }
            self.pairs.sort_unstable();
        }
        self.reference.clear();
        self.reference.extend_from_slice(pos);
        self.valid = true;
    }
}

impl Scratch {
    fn new(physics: &Model) -> Result<Self> {
        let n = physics.balls.count;
        Ok(Scratch {
            derived: Derived::new(physics),
            exprs: crate::expr::CompiledExpressions::new(&physics.expressions)?,
            vpred: vec![Vector2::zeros(); n],
            wpred: vec![0.0; n],
            force: vec![Vector2::zeros(); n],
            torque: vec![0.0; n],
            contacts: vec![0; n],
            touches_wall: vec![false; n],
            order: (0..n as u32).collect(),
            candidates: Vec::with_capacity(4 * n),
            verlet: VerletList::default(),
        })
    }
}

impl Simulation {
    /// A new simulation: the model is validated; balls start at rest in the vial frame on
    /// the hexagonal close-packed sites nearest the vial centre (spacing 2R × 1.001).
    pub fn new(model: Model) -> Result<Self> {
        model.validate()?;
        let physics = crate::catalog::resolve(&model)?;
        let n = model.balls.count;
        let sites = hex_sites(model.balls.radius, model.mill.vial_radius, 1.001);
        let sites = if sites.len() >= n {
            sites
        } else {
            hex_sites(model.balls.radius, model.mill.vial_radius, 1.0)
        };
        let pos_vial: Vec<Vector2<f64>> = sites.iter().take(n).map(|p| Vector2::new(p[0], p[1])).collect();
        let (pos_vial, vel_vial) = ensemble_start(pos_vial, model.start);
        let mut sim = Simulation {
            observers: Observers::new(
                n,
                physics.mill.vial_radius,
                physics.mill.revolution_period(),
                physics.dt,
                (physics.mill.speed_ratio - 1.0).signum() * physics.mill.arm_speed.signum(),
                physics.balls.radius,
                &physics.recording,
            ),
            balls: BallState {
                pos: pos_vial.clone(),
                vel: vel_vial.clone(),
                spin: vec![0.0; n],
                acc: vec![Vector2::zeros(); n],
                alpha: vec![0.0; n],
            },
            time: 0.0,
            step: 0,
            contacts: ContactMap::new(n),
            ledger: EnergyLedger::default(),
            pending: Vec::new(),
            record_events: false,
            trajectory_every: 0,
            trajectory: Vec::new(),
            scratch: Scratch::new(&physics)?,
            model,
            physics,
        };
        if sim.physics.frame == Frame::Lab {
            // At rest in the arm frame: lab velocity Ω ẑ × x, lab spin Ω.
            let w = sim.wall_kinematics(0.0);
            for (i, p) in pos_vial.iter().enumerate() {
                let x = w.centre + rotate(*p, -w.to_vial);
                sim.balls.pos[i] = x;
                sim.balls.vel[i] = perp(x) * w.omega + rotate(vel_vial[i], -w.to_vial);
                sim.balls.spin[i] = w.omega;
            }
        }
        // Initial accelerations, so that the first half kick is consistent.
        sim.refresh_accelerations()?;
        Ok(sim)
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The energy ledger since t = 0.
    pub fn ledger(&self) -> &EnergyLedger {
        &self.ledger
    }

    /// The observers.
    pub fn observers(&self) -> &Observers {
        &self.observers
    }

    /// The contact map.
    pub fn contacts(&self) -> &ContactMap {
        &self.contacts
    }

    /// Summary of what the observers recorded.
    pub fn summary(&self) -> Summary {
        self.observers.summary()
    }

    /// Keep finished events for [`Simulation::drain_events`] (off by default: the observers see
    /// every event either way).
    pub fn set_record_events(&mut self, on: bool) {
        self.record_events = on;
        if !on {
            self.pending.clear();
        }
    }

    /// Take the finished events recorded so far.
    pub fn drain_events(&mut self) -> Vec<CollisionEvent> {
        std::mem::take(&mut self.pending)
    }

    /// Sample every ball's position, velocity and spin in the vial frame every `every_steps`
    /// steps (0 turns sampling off), as a high-speed camera over the vial would.
    pub fn set_trajectory_sampling(&mut self, every_steps: u64) {
        self.trajectory_every = every_steps;
        if every_steps == 0 {
            self.trajectory.clear();
        }
    }

    /// Take the trajectory samples recorded so far.
    pub fn drain_trajectory(&mut self) -> Vec<TrajectorySample> {
        std::mem::take(&mut self.trajectory)
    }

    /// Take at most `max` of the oldest finished events.
    pub fn drain_events_up_to(&mut self, max: usize) -> Vec<CollisionEvent> {
        let k = max.min(self.pending.len());
        self.pending.drain(..k).collect()
    }

    /// Whether finished events are kept for draining.
    pub fn records_events(&self) -> bool {
        self.record_events
    }

    /// The physics the step loop runs: the model with its effects resolved.
    pub fn physics(&self) -> &Model {
        &self.physics
    }

    /// Number of finished events waiting to be drained.
    pub fn pending_events(&self) -> usize {
        self.pending.len()
    }

    /// Restart the observers' records at the current time (end of warm-up).
    pub fn reset_observers(&mut self) {
        self.observers.reset(self.time);
    }

    /// Number of steps that cover `revolutions` vial revolutions (rotating frame).
    pub fn steps_for_revolutions(&self, revolutions: f64) -> u64 {
        (revolutions * self.physics.mill.revolution_period() / self.physics.dt).round() as u64
    }

    /// Kinetic energy of the balls in the integration frame (J).
    pub fn kinetic_energy(&self) -> f64 {
        let d = Derived::new(&self.physics);
        let b = &self.balls;
        (0..b.pos.len())
            .map(|i| 0.5 * d.mass * b.vel[i].norm_squared() + 0.5 * d.inertia * b.spin[i] * b.spin[i])
            .sum()
    }

    /// Energy stored in the springs of all contacts in progress (J).
    pub fn stored_energy(&self) -> f64 {
        let r = self.physics.balls.radius;
        self.contacts
            .records()
            .iter()
            .map(|c| {
                let law = if c.j == WALL {
                    &self.physics.ball_wall
                } else {
                    &self.physics.ball_ball
                };
                law.stored_energy(c.overlap, r, c.shape, &c.state)
            })
            .sum()
    }

    /// Positions (m) and velocities (m/s) of the balls in the vial frame (origin at the vial
    /// centre, axes turning with the arm), whatever the integration frame.
    pub fn vial_frame_state(&self) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
        let w = self.wall_kinematics(self.time);
        let n = self.balls.pos.len();
        let mut p = Vec::with_capacity(n);
        let mut v = Vec::with_capacity(n);
        for i in 0..n {
            let (pi, vi) = self.to_vial_frame(&w, self.balls.pos[i], self.balls.vel[i]);
            p.push(pi);
            v.push(vi);
        }
        (p, v)
    }

    #[inline]
    fn to_vial_frame(&self, w: &WallKinematics, x: Vector2<f64>, v: Vector2<f64>) -> (Vector2<f64>, Vector2<f64>) {
        match self.physics.frame {
            Frame::Rotating => (x, v),
            Frame::Lab => {
                // Velocity relative to the arm frame: subtract the frame's rigid rotation about
                // the mill axis, then turn the axes with the arm.
                let v_rel = v - perp(x) * w.omega;
                (rotate(x - w.centre, w.to_vial), rotate(v_rel, w.to_vial))
            }
        }
    }

    #[inline]
    fn wall_kinematics(&self, t: f64) -> WallKinematics {
        let mill = &self.physics.mill;
        let omega = mill.omega(t);
        let omega_dot = mill.omega_dot(t);
        match self.physics.frame {
            Frame::Rotating => WallKinematics {
                centre: Vector2::zeros(),
                centre_vel: Vector2::zeros(),
                wall_spin: mill.wall_speed_relative(t),
                to_vial: 0.0,
                omega,
                omega_dot,
            },
            Frame::Lab => {
                let theta = mill.arm_angle(t);
                let c = Vector2::new(theta.cos(), theta.sin()) * mill.arm_radius;
                WallKinematics {
                    centre: c,
                    centre_vel: perp(c) * omega,
                    wall_spin: mill.speed_ratio * omega,
                    to_vial: -theta,
                    omega,
                    omega_dot,
                }
            }
        }
    }

    /// Replace the ball state (integration frame: see [`BallState`]) and recompute the
    /// accelerations. Contacts in progress are kept; a contact whose overlap vanished ceases
    /// at the next step.
    pub fn set_state(&mut self, pos: &[Vector2<f64>], vel: &[Vector2<f64>], spin: &[f64]) -> Result<()> {
        let n = self.balls.pos.len();
        if pos.len() != n || vel.len() != n || spin.len() != n {
            return Err(crate::error::invalid(
                "state",
                format!(
                    "{} positions, {} velocities, {} spins",
                    pos.len(),
                    vel.len(),
                    spin.len()
                ),
                &format!("must give {n} of each"),
            ));
        }
        self.balls.pos.copy_from_slice(pos);
        self.balls.vel.copy_from_slice(vel);
        self.balls.spin.copy_from_slice(spin);
        self.refresh_accelerations()
    }

    /// Evaluate the forces at the current state to set the accelerations the next half kick
    /// uses, without changing the contact map or booking anything.
    fn refresh_accelerations(&mut self) -> Result<()> {
        let saved = self.contacts.clone();
        let r = self.evaluate_forces(false);
        self.contacts = saved;
        r
    }

    /// Advance `n` steps. On divergence the error names the step and ball; the state is
    /// left at the diverged step (events already drained stay valid).
    pub fn run_steps(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Advance one time step.
    pub fn step(&mut self) -> Result<()> {
        let dt = self.physics.dt;
        // 1. kick–drift.
        {
            let b = &mut self.balls;
            for i in 0..b.pos.len() {
                b.vel[i] += b.acc[i] * (0.5 * dt);
                b.pos[i] += b.vel[i] * dt;
                b.spin[i] += b.alpha[i] * (0.5 * dt);
            }
        }
        self.time = (self.step + 1) as f64 * dt;
        self.step += 1;
        // 2.–5.
        self.evaluate_forces(true)?;
        // 6. bookkeeping.
        self.finish_step()
    }

    /// Steps 2–5 of the pipeline. With `book` off (initialisation) nothing is recorded.
    fn evaluate_forces(&mut self, book: bool) -> Result<()> {
        let d = self.scratch.derived;
        let dt = self.physics.dt;
        let t = self.time;
        let step = self.step;
        let w = self.wall_kinematics(t);
        let n = self.balls.pos.len();
        let r = d.radius;
        let half_dt = 0.5 * dt;

        let Scratch {
            derived: _,
            exprs,
            vpred,
            wpred,
            force,
            torque,
            contacts,
            touches_wall,
            order,
            candidates,
            verlet,
        } = &mut self.scratch;
        let b = &self.balls;
        // 2. predict.
        for i in 0..n {
            vpred[i] = b.vel[i] + b.acc[i] * half_dt;
            wpred[i] = b.spin[i] + b.alpha[i] * half_dt;
            force[i] = Vector2::zeros();
            torque[i] = 0.0;
            contacts[i] = 0;
            touches_wall[i] = false;
        }

        let mut work_wall = 0.0;
        let mut diverged: Option<(usize, String)> = None;
        let contact_map = &mut self.contacts;
        let ledger = &mut self.ledger;
        let frame = self.physics.frame;
        let to_vial = w.to_vial;
        let vial_point = |p: Vector2<f64>| -> Vector2<f64> {
            match frame {
                Frame::Rotating => p,
                Frame::Lab => rotate(p - w.centre, to_vial),
            }
        };
        // This step's dissipation, summed locally and added to the ledger once.
        let mut step_ledger = EnergyLedger::default();
        let book_response = |l: &mut EnergyLedger, resp: &crate::laws::ContactResponse| {
            l.dissipated_normal += resp.e_normal;
            l.dissipated_tangential_dashpot += resp.e_tangential_dashpot;
            l.dissipated_tangential_slider += resp.e_tangential_slider;
            l.dissipated_other += resp.e_other;
        };

        // 3a. ball-wall contacts: exact test against the inside of the circle.
        let law_w = self.physics.ball_wall;
        let reach = d.vial_radius - r;
        for i in 0..n {
            let rel = b.pos[i] - w.centre;
            let dist2 = rel.norm_squared();
            if dist2 <= reach * reach {
                continue;
            }
            let dist = dist2.sqrt();
            let overlap = dist - reach;
            let nrm = rel / dist;
            let tng = perp(nrm);
            // Both surfaces' velocities are taken at one point, the middle of the overlap
            // (lever arms R − δ/2 and R_v + δ/2), so the slip speed is the same in every frame.
            let lever = r - 0.5 * overlap;
            let v_wall = w.centre_vel + tng * (w.wall_spin * (d.vial_radius + 0.5 * overlap));
            let v_rel = vpred[i] + tng * (lever * wpred[i]) - v_wall;
            let kin = ContactKinematics {
                overlap,
                v_n: v_rel.dot(&nrm),
                v_t: v_rel.dot(&tng),
                rolling_rate: wpred[i] - w.wall_spin,
                radius: r,
                shape: OverlapShape::Cap,
                eff_mass: d.mass,
                relax: d.relax_wall,
            };
            if overlap > d.max_overlap && diverged.is_none() {
                diverged = Some((
                    i,
                    format!("ball-wall overlap {overlap:.3e} m exceeds {:.3e} m", d.max_overlap),
                ));
            }
            let (rec, _new) = contact_map.touch(i as u32, WALL, || {
                new_record(i as u32, WALL, t, vial_point(w.centre + nrm * d.vial_radius), &kin)
            });
            let mut resp = law_w.respond(&kin, &mut rec.state, dt);
            if !exprs.contact.is_empty() {
                contact_expressions(&mut exprs.contact, &kin, &mut resp, 1.0, t, dt);
            }
            rec.last_step = step;
            rec.accumulate(overlap, &resp);
            let f = -nrm * resp.f_n + tng * resp.f_t;
            force[i] += f;
            torque[i] += lever * resp.f_t + resp.torque_i;
            contacts[i] += 1;
            touches_wall[i] = true;
            // The wall's power: its surface velocity times the force, and its spin times the
            // rolling-resistance torque it exerts.
            work_wall += (f.dot(&v_wall) + resp.torque_i * w.wall_spin) * dt;
            book_response(&mut step_ledger, &resp);
        }

        // 3b. ball-ball contacts: broad phase, then parry's narrow phase.
        let law_b = self.physics.ball_ball;
        let ball = Ball::new(r);
        let reach2 = 4.0 * r * r;
        // Broad phase: a Verlet neighbour list (pairs closer than 2R + skin), rebuilt only
        // when some ball has moved more than half the skin since the last build; then the
        // pairs of the list whose centres are closer than 2R.
        let skin = VERLET_SKIN * r;
        let stale = !verlet.valid
            || verlet.reference.len() != n
            || b.pos
                .iter()
                .zip(&verlet.reference)
                .any(|(p, q)| (p - q).norm_squared() > 0.25 * skin * skin);
        if stale {
            verlet.rebuild(&b.pos, 2.0 * r + skin, order);
        }
        candidates.clear();
        for &(i, j) in &verlet.pairs {
            if (b.pos[j as usize] - b.pos[i as usize]).norm_squared() < reach2 {
                candidates.push((i, j));
            }
        }
        // Narrow phase (parry) and response.
        for &(i, j) in candidates.iter() {
            let (i, j) = (i as usize, j as usize);
            let dx = b.pos[j] - b.pos[i];
            let pos12 = Isometry2::translation(dx.x, dx.y);
            let Some(c) = contact_ball_ball(&pos12, &ball, &ball, 0.0) else {
                continue;
            };
            let overlap = -c.dist;
            if overlap <= 0.0 {
                continue;
            }
            let nrm = c.normal1.into_inner();
            let tng = perp(nrm);
            // Contact point at the middle of the lens: lever arm R − δ/2 for both balls, which
            // makes the slip speed frame-independent.
            let lever = r - 0.5 * overlap;
            let v_rel = vpred[i] - vpred[j] + tng * (lever * (wpred[i] + wpred[j]));
            let kin = ContactKinematics {
                overlap,
                v_n: v_rel.dot(&nrm),
                v_t: v_rel.dot(&tng),
                rolling_rate: wpred[i] - wpred[j],
                radius: r,
                shape: OverlapShape::Lens,
                eff_mass: 0.5 * d.mass,
                relax: d.relax_ball,
            };
            if overlap > d.max_overlap && diverged.is_none() {
                diverged = Some((
                    i,
                    format!("overlap {overlap:.3e} m with ball {j} exceeds {:.3e} m", d.max_overlap),
                ));
            }
            let point = b.pos[i] + nrm * lever;
            let (rec, _new) = contact_map.touch(i as u32, j as u32, || {
                new_record(i as u32, j as u32, t, vial_point(point), &kin)
            });
            let mut resp = law_b.respond(&kin, &mut rec.state, dt);
            if !exprs.contact.is_empty() {
                contact_expressions(&mut exprs.contact, &kin, &mut resp, 0.0, t, dt);
            }
            rec.last_step = step;
            rec.accumulate(overlap, &resp);
            let f = -nrm * resp.f_n + tng * resp.f_t;
            force[i] += f;
            force[j] -= f;
            torque[i] += lever * resp.f_t + resp.torque_i;
            torque[j] += lever * resp.f_t + resp.torque_j;
            contacts[i] += 1;
            contacts[j] += 1;
            book_response(&mut step_ledger, &resp);
        }

        // 4. body forces: the frame's pseudo-forces and effects.
        let mut work_pseudo = 0.0;
        let mut work_body = 0.0;
        let effects = &self.physics.body_forces;
        for i in 0..n {
            let rel = b.pos[i] - w.centre;
            if frame == Frame::Rotating {
                // Position relative to the mill axis, which sits at (−L, 0) in the vial frame.
                let s = b.pos[i] + Vector2::new(d.arm_radius, 0.0);
                let a = s * (w.omega * w.omega) - perp(vpred[i]) * (2.0 * w.omega) - perp(s) * w.omega_dot;
                let f = a * d.mass;
                force[i] += f;
                work_pseudo += f.dot(&vpred[i]) * dt;
            }
            if !effects.is_empty() {
                let ctx = BodyContext {
                    r: rel,
                    v: vpred[i],
                    spin: wpred[i],
                    v_vial: w.centre_vel + perp(rel) * w.wall_spin,
                    mass: d.mass,
                    radius: r,
                    t,
                };
                for e in effects {
                    let (f, tq) = e.apply(&ctx);
                    force[i] += f;
                    torque[i] += tq;
                    // Body effects act through the vial's medium (floor, air): its motion does
                    // work F·v_vial on the ball, and −F·(v − v_vial) is dissipated.
                    work_body += f.dot(&ctx.v_vial) * dt;
                    step_ledger.dissipated_other += -(f.dot(&(vpred[i] - ctx.v_vial)) + tq * wpred[i]) * dt;
                }
            }
            if !exprs.body.is_empty() {
                let v_vial = w.centre_vel + perp(rel) * w.wall_spin;
                let u = vpred[i] - v_vial;
                let vars = [
                    rel.x,
                    rel.y,
                    rel.norm(),
                    vpred[i].x,
                    vpred[i].y,
                    u.x,
                    u.y,
                    wpred[i],
                    d.mass,
                    r,
                    t,
                    9.80665,
                ];
                for e in exprs.body.iter_mut() {
                    let (fx, fy, tq) = e.body(&vars);
                    let f = Vector2::new(fx, fy);
                    force[i] += f;
                    torque[i] += tq;
                    work_body += f.dot(&v_vial) * dt;
                    step_ledger.dissipated_other += -(f.dot(&u) + tq * wpred[i]) * dt;
                }
            }
        }

        // 5. kick.
        let b = &mut self.balls;
        for i in 0..n {
            b.acc[i] = force[i] / d.mass;
            b.alpha[i] = torque[i] / d.inertia;
            if book {
                b.vel[i] += b.acc[i] * half_dt;
                b.spin[i] += b.alpha[i] * half_dt;
            }
        }

        if book {
            let s = &step_ledger;
            ledger.work_wall += work_wall;
            ledger.work_pseudo += work_pseudo;
            ledger.work_body += work_body;
            ledger.dissipated_normal += s.dissipated_normal;
            ledger.dissipated_tangential_dashpot += s.dissipated_tangential_dashpot;
            ledger.dissipated_tangential_slider += s.dissipated_tangential_slider;
            ledger.dissipated_other += s.dissipated_other;
            let flows = StepFlows {
                work_wall,
                work_pseudo,
                work_body,
                e_normal: s.dissipated_normal,
                e_tangential: s.dissipated_tangential_dashpot + s.dissipated_tangential_slider,
                e_other: s.dissipated_other,
            };
            self.observers.on_step_end(t, &flows);
        }
        if let Some((ball, reason)) = diverged {
            return Err(PmillError::Diverged {
                step,
                time: t,
                ball,
                reason,
            });
        }
        Ok(())
    }

    /// Step 6: ceased contacts become events; observers see events and balls; guard.
    fn finish_step(&mut self) -> Result<()> {
        let t = self.time;
        let step = self.step;
        let observers = &mut self.observers;
        let pending = &mut self.pending;
        let record = self.record_events;
        let physics = &self.physics;
        let radius = physics.balls.radius;
        let (mut released_t, mut released_other) = (0.0, 0.0);
        self.contacts.sweep_ceased(step, |rec| {
            let mut ev = rec.event;
            ev.duration = t - ev.start_time;
            // Energy left in the tangential and rolling springs when the surfaces part is
            // lost: the free Kelvin element relaxes through its dashpot.
            let law = if rec.j == WALL {
                &physics.ball_wall
            } else {
                &physics.ball_ball
            };
            let left = law.stored_energy(0.0, radius, rec.shape, &rec.state);
            let left_t = law.tangential.stored_energy(&rec.state);
            ev.e_tangential_dashpot += left_t;
            ev.e_other += left - left_t;
            released_t += left_t;
            released_other += left - left_t;
            observers.on_event(&ev);
            if record {
                pending.push(ev);
            }
        });
        if released_t != 0.0 || released_other != 0.0 {
            self.ledger.dissipated_tangential_dashpot += released_t;
            self.ledger.dissipated_other += released_other;
            self.observers.add_dissipation(released_t, released_other);
        }
        let w = self.wall_kinematics(t);
        let n = self.balls.pos.len();
        for i in 0..n {
            let (x, v) = (self.balls.pos[i], self.balls.vel[i]);
            if !(x.x.is_finite()
                && x.y.is_finite()
                && v.x.is_finite()
                && v.y.is_finite()
                && self.balls.spin[i].is_finite())
            {
                return Err(PmillError::Diverged {
                    step,
                    time: t,
                    ball: i,
                    reason: "non-finite position, velocity or spin".into(),
                });
            }
            let (pv, vv) = self.to_vial_frame(&w, x, v);
            if self.trajectory_every > 0 && step.is_multiple_of(self.trajectory_every) {
                let spin = match self.physics.frame {
                    Frame::Rotating => self.balls.spin[i],
                    Frame::Lab => self.balls.spin[i] - w.omega,
                };
                self.trajectory.push(TrajectorySample {
                    time: t,
                    ball: i as u32,
                    x: pv.x,
                    y: pv.y,
                    vx: vv.x,
                    vy: vv.y,
                    spin,
                });
            }
            let view = BallView {
                pos: pv,
                vel: vv,
                contacts: self.scratch.contacts[i],
                touches_wall: self.scratch.touches_wall[i],
            };
            self.observers.on_ball(i, t, self.physics.dt, &view);
        }
        Ok(())
    }

    /// Serialise the complete state (model, balls, contact map with spring states, time,
    /// ledger, observers, undrained events) to bytes. Restoring and continuing reproduces an
    /// uninterrupted run bit for bit.
    pub fn checkpoint(&self) -> Result<Vec<u8>> {
        crate::checkpoint::save(self)
    }

    /// Restore a simulation saved by [`Simulation::checkpoint`].
    pub fn restore(bytes: &[u8]) -> Result<Self> {
        let mut sim: Simulation = crate::checkpoint::load(bytes)?;
        sim.model.validate()?;
        if crate::catalog::resolve(&sim.model)? != sim.physics {
            return Err(PmillError::Checkpoint(
                "the saved physics does not match the saved model's effects".into(),
            ));
        }
        sim.scratch = Scratch::new(&sim.physics)?;
        Ok(sim)
    }
}

/// Add the user's contact expressions to a law's response. The extra forces' work on the
/// relative motion is booked as `e_other` (dissipated if positive).
#[inline]
fn contact_expressions(
    exprs: &mut [crate::expr::Compiled],
    kin: &ContactKinematics,
    resp: &mut crate::laws::ContactResponse,
    wall: f64,
    t: f64,
    dt: f64,
) {
    let vars = [
        kin.overlap,
        kin.v_n,
        kin.v_t,
        resp.f_n_contact,
        kin.shape.area(kin.overlap, kin.radius),
        kin.radius,
        kin.eff_mass,
        wall,
        t,
    ];
    for e in exprs.iter_mut() {
        let (f_n, f_t) = e.contact(&vars);
        resp.f_n += f_n;
        resp.f_t += f_t;
        resp.e_other += (f_n * kin.v_n - f_t * kin.v_t) * dt;
    }
}

/// Speed given to each ball of an ensemble start k ≥ 1 (m/s): small beside the wall's
/// ~1.5 m/s, enough to send a bistable charge down either branch.
const START_SPEED: f64 = 0.05;

/// Start `k` of an ensemble (see [`Model::start`]): 0 is the lattice at rest; k ≥ 1 turns
/// it by k golden angles and gives each ball [`START_SPEED`] in a direction drawn from
/// (k, ball) by splitmix64, so every start is reproducible.
fn ensemble_start(pos: Vec<Vector2<f64>>, k: u32) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    let n = pos.len();
    if k == 0 {
        return (pos, vec![Vector2::zeros(); n]);
    }
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let turn = golden * k as f64;
    let pos = pos.into_iter().map(|p| rotate(p, turn)).collect();
    let vel = (0..n)
        .map(|i| {
            let mut z = ((k as u64) << 32 | i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            let a = (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 * std::f64::consts::PI;
            Vector2::new(a.cos(), a.sin()) * START_SPEED
        })
        .collect();
    (pos, vel)
}

fn new_record(i: u32, j: u32, t: f64, point: Vector2<f64>, kin: &ContactKinematics) -> ContactRecord {
    ContactRecord {
        i,
        j,
        state: ContactState::default(),
        last_step: 0,
        overlap: kin.overlap,
        shape: kin.shape,
        event: CollisionEvent {
            kind: if j == WALL {
                ContactKind::BallWall
            } else {
                ContactKind::BallBall
            },
            ball_i: i,
            ball_j: j,
            start_time: t,
            duration: 0.0,
            impact_x: point.x,
            impact_y: point.y,
            impact_normal_speed: kin.v_n,
            impact_tangential_speed: kin.v_t,
            max_overlap: 0.0,
            peak_normal_force: 0.0,
            e_normal: 0.0,
            e_tangential_dashpot: 0.0,
            e_tangential_slider: 0.0,
            e_other: 0.0,
        },
    }
}
