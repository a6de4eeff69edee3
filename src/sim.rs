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
//! Energy ledger (`books`): the work the wall, the pseudo-forces and effects do on the balls
//! is booked as power × dt at the force evaluation; dissipation is booked by the laws. The
//! start states are in `starts`, the free-flight acceleration in `free_flight`. The audit
//! `input = ΔKE + dissipated + Δstored` is then closed only up to the integrator's error,
//! which shrinks with dt (see tests/physics.rs).

use crate::books::StepBooks;
use crate::broad_phase::{VerletList, VERLET_SKIN};
use crate::contact::{CollisionEvent, ContactKind, ContactMap, ContactRecord, WALL};
use crate::dissipation::Dissipation;
use crate::effects::BodyContext;
use crate::error::{PmillError, Result};
use crate::frame::{perp, rotate, WallKinematics};
use crate::laws::{ContactKinematics, ContactLaw, ContactResponse, ContactState, OverlapShape};
use crate::observe::{BallView, Observers, Summary};
use crate::params::{Frame, Model};
use crate::physics::{Physics, GRAVITY};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

pub use crate::books::EnergyLedger;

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

/// Quantities derived from the model once (not saved: rebuilt from the model).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Derived {
    /// Ball mass m (kg).
    pub(crate) mass: f64,
    /// Ball moment of inertia (kg m²).
    pub(crate) inertia: f64,
    /// Ball radius R (m).
    pub(crate) radius: f64,
    /// Vial radius R_v (m).
    pub(crate) vial_radius: f64,
    /// Largest overlap before the run is declared diverged (m).
    pub(crate) max_overlap: f64,
    /// exp(−K_t dt / C_t) of the ball-wall tangential law.
    pub(crate) relax_wall: f64,
    /// exp(−K_t dt / C_t) of the ball-ball tangential law.
    pub(crate) relax_ball: f64,
}

impl Derived {
    pub(crate) fn new(m: &Model) -> Self {
        Derived {
            mass: m.ball_mass(),
            inertia: m.balls.inertia(),
            radius: m.balls.radius,
            vial_radius: m.mill.vial_radius,
            max_overlap: m.recording.max_overlap_fraction * m.balls.radius,
            relax_wall: m.ball_wall.tangential.relaxation(m.dt),
            relax_ball: m.ball_ball.tangential.relaxation(m.dt),
        }
    }
}

/// A planetary-mill simulation: the model, the state, the contact map, the energy ledger
/// and the observers. Everything needed to continue a run bit for bit is in here and is
/// saved by [`Simulation::checkpoint`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Simulation {
    /// The user's description and what it resolves to: the step loop reads the resolved
    /// laws, body forces and kinematics (both saved, and checked against each other on
    /// restore).
    pub(crate) physics: Physics,
    /// Ball state.
    pub balls: BallState,
    /// Simulated time (s).
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    pub(crate) contacts: ContactMap,
    pub(crate) ledger: EnergyLedger,
    pub(crate) observers: Observers,
    /// Finished events not yet drained (only when `record_events` is on).
    pub(crate) pending: Vec<CollisionEvent>,
    pub(crate) record_events: bool,
    /// Sample every ball's vial-frame state every this many steps (0 = off).
    pub(crate) trajectory_every: u64,
    /// Trajectory samples not yet drained.
    pub(crate) trajectory: Vec<TrajectorySample>,
    #[serde(skip)]
    pub(crate) scratch: Scratch,
}

/// Per-step working arrays (not saved: rebuilt from the physics on restore).
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    pub(crate) derived: Derived,
    pub(crate) exprs: crate::expr::CompiledExpressions,
    /// Predicted full-step velocities v* and spins ω* (see the module docs).
    vpred: Vec<Vector2<f64>>,
    wpred: Vec<f64>,
    force: Vec<Vector2<f64>>,
    torque: Vec<f64>,
    /// Contacts of each ball this step, and whether one is with the wall.
    contacts: Vec<u32>,
    touches_wall: Vec<bool>,
    verlet: VerletList,
}

impl Scratch {
    pub(crate) fn new(physics: &Model) -> Result<Self> {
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
            verlet: VerletList::default(),
        })
    }
}

/// One contact's response at one step, the same routine for wall and ball contacts: the law
/// (and any contact expressions) updates the contact's history, the episode accumulates, and
/// the step's books take the dissipation. Always inlined: called out of line (as the
/// extension's build chose), its response came back through memory and the callers' wider
/// reloads of it stalled on store forwarding.
///
/// `TWO_PART` (the law is [`ContactLaw::is_two_part`] and there are no contact
/// expressions, as in the paper's model and most of the catalog's variants) inlines the law
/// as well, through [`ContactLaw::respond_two_part`], and skips the zero torques and
/// energies. The general law stays out of line: inlined, it spills the contact loops'
/// registers (1.8× slower when first tried, 1.2–1.3× on the diagnosis' fillings since), so
/// its response is read back through [`reload`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn respond_contact<const TWO_PART: bool>(
    law: &ContactLaw,
    exprs: &mut [crate::expr::Compiled],
    rec: &mut ContactRecord,
    kin: &ContactKinematics,
    wall: f64,
    step: u64,
    t: f64,
    dt: f64,
    books: &mut StepBooks,
) -> ContactResponse {
    let resp = if TWO_PART {
        law.respond_two_part(kin, &mut rec.state, dt)
    } else {
        let mut resp = reload(&law.respond(kin, &mut rec.state, dt));
        if !exprs.is_empty() {
            contact_expressions(exprs, kin, &mut resp, wall, t, dt);
        }
        resp
    };
    rec.last_step = step;
    rec.accumulate(kin.overlap, &resp, TWO_PART);
    books.book_response(&resp, TWO_PART);
    books.touched += 1;
    resp
}

/// The law's response read back one field at a time. `ContactLaw::respond` is called out
/// of line and writes its response to memory field by field; the episode's and the books'
/// sums read pairs of adjacent fields with one 16-byte load each, which cannot be forwarded
/// from two 8-byte stores and waits for them to reach the cache (a quarter of
/// `ball_contacts`' time at 16 balls). Volatile reads are single 8-byte loads, forwarded
/// at once; the values are the same bits.
#[inline(always)]
fn reload(r: &ContactResponse) -> ContactResponse {
    use std::ptr::read_volatile as load;
    // SAFETY: each pointer comes from a reference to an initialised, aligned field of `r`.
    unsafe {
        ContactResponse {
            f_n: load(&r.f_n),
            f_n_contact: load(&r.f_n_contact),
            f_t: load(&r.f_t),
            torque_i: load(&r.torque_i),
            torque_j: load(&r.torque_j),
            dissipation: Dissipation {
                normal: load(&r.dissipation.normal),
                tangential_dashpot: load(&r.dissipation.tangential_dashpot),
                tangential_slider: load(&r.dissipation.tangential_slider),
                rolling: load(&r.dissipation.rolling),
                cohesion: load(&r.dissipation.cohesion),
                other: load(&r.dissipation.other),
            },
        }
    }
}

impl Simulation {
    /// A new simulation: the model is validated; balls start at rest in the vial frame on
    /// the hexagonal close-packed sites nearest the vial centre (spacing 2R × 1.001).
    pub fn new(model: Model) -> Result<Self> {
        let physics = Physics::resolve(model)?;
        let model = physics.description();
        let n = model.balls.count;
        let (pos_vial, vel_vial) = crate::starts::vial_start(model);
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
            physics,
        };
        if sim.physics.frame == Frame::Lab {
            // At rest in the arm frame: lab velocity Ω ẑ × x, lab spin Ω.
            let w = WallKinematics::at(&sim.physics, 0.0);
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

    /// The model as described (base parameters and named effects).
    pub fn model(&self) -> &Model {
        self.physics.description()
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
    pub fn physics(&self) -> &Physics {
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
        let w = WallKinematics::at(&self.physics, self.time);
        self.balls
            .pos
            .iter()
            .zip(&self.balls.vel)
            .map(|(&x, &v)| w.to_vial_frame(x, v))
            .unzip()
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
        let w = WallKinematics::at(&self.physics, self.time);
        let mut books = StepBooks::default();
        self.drift_and_predict(false);
        self.detect_and_respond(&w, &mut books);
        self.body_forces_and_kick(&w, false, &mut books);
        self.contacts = saved;
        match books.diverged {
            Some((ball, reason)) => Err(PmillError::Diverged {
                step: self.step,
                time: self.time,
                ball,
                reason,
            }),
            None => Ok(()),
        }
    }

    /// Advance `n` steps. On divergence the error names the step and ball; the state is
    /// left at the diverged step (events already drained stay valid).
    pub fn run_steps(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Advance one time step: the stages of the module docs, in order.
    pub fn step(&mut self) -> Result<()> {
        // 1.–2. kick–drift and predict.
        self.drift_and_predict(true);
        self.step += 1;
        self.time = self.step as f64 * self.physics.dt;
        let w = WallKinematics::at(&self.physics, self.time);
        let mut books = StepBooks::default();
        // 3. contacts.
        self.detect_and_respond(&w, &mut books);
        // 4.–5. body forces and kick.
        self.body_forces_and_kick(&w, true, &mut books);
        // 6. books, ceased contacts, observers and the guard.
        self.close_books(&books);
        if let Some((ball, reason)) = books.diverged {
            return Err(PmillError::Diverged {
                step: self.step,
                time: self.time,
                ball,
                reason,
            });
        }
        if books.touched != self.contacts.len() {
            self.cease_contacts();
        }
        self.observe_balls(&w)
    }

    /// Stages 1–2: with `drift`, the half kick v ← v + ½ a dt and the drift x ← x + v dt;
    /// then the predicted velocities v* = v + ½ a dt, cleared force sums, and the
    /// neighbour list rebuilt if some ball moved more than half its skin.
    fn drift_and_predict(&mut self, drift: bool) {
        let dt = self.physics.dt;
        let half_dt = 0.5 * dt;
        let r = self.scratch.derived.radius;
        let skin = VERLET_SKIN * r;
        let b = &mut self.balls;
        let n = b.pos.len();
        let (pos, vel, spin) = (&mut b.pos[..n], &mut b.vel[..n], &mut b.spin[..n]);
        let (acc, alpha) = (&b.acc[..n], &b.alpha[..n]);
        let s = &mut self.scratch;
        let (vpred, wpred) = (&mut s.vpred[..n], &mut s.wpred[..n]);
        let (force, torque) = (&mut s.force[..n], &mut s.torque[..n]);
        let (contacts, touches_wall) = (&mut s.contacts[..n], &mut s.touches_wall[..n]);
        let mut stale = !s.verlet.is_valid_for(n);
        for i in 0..n {
            if drift {
                vel[i] += acc[i] * half_dt;
                pos[i] += vel[i] * dt;
                spin[i] += alpha[i] * half_dt;
            }
            vpred[i] = vel[i] + acc[i] * half_dt;
            wpred[i] = spin[i] + alpha[i] * half_dt;
            force[i] = Vector2::zeros();
            torque[i] = 0.0;
            contacts[i] = 0;
            touches_wall[i] = false;
            stale = stale || s.verlet.is_stale_for(i, pos[i], skin);
        }
        if stale {
            s.verlet.rebuild(pos, 2.0 * r + skin);
        }
    }

    /// Stage 3: the contacts, each kind with its law inlined when it is two-part (see
    /// [`respond_contact`]).
    fn detect_and_respond(&mut self, w: &WallKinematics, books: &mut StepBooks) {
        let plain = self.scratch.exprs.contact.is_empty();
        if plain && self.physics.ball_wall.is_two_part() {
            self.wall_contacts::<true>(w, books);
        } else {
            self.wall_contacts::<false>(w, books);
        }
        if plain && self.physics.ball_ball.is_two_part() {
            self.ball_contacts::<true>(w, books);
        } else {
            self.ball_contacts::<false>(w, books);
        }
    }

    /// Stage 3a: ball-wall contacts, an exact test against the inside of the circle.
    fn wall_contacts<const TWO_PART: bool>(&mut self, w: &WallKinematics, books: &mut StepBooks) {
        let d = self.scratch.derived;
        let (dt, t, step) = (self.physics.dt, self.time, self.step);
        let law = self.physics.ball_wall;
        let r = d.radius;
        let reach = d.vial_radius - r;
        let Scratch {
            exprs,
            vpred,
            wpred,
            force,
            torque,
            contacts,
            touches_wall,
            ..
        } = &mut self.scratch;
        let map = &mut self.contacts;
        // Every per-ball array cut to the same length: the loop's indices then need no
        // bounds checks.
        let n = self.balls.pos.len();
        let (pos, vpred, wpred) = (&self.balls.pos[..n], &vpred[..n], &wpred[..n]);
        let (force, torque) = (&mut force[..n], &mut torque[..n]);
        let (contacts, touches_wall) = (&mut contacts[..n], &mut touches_wall[..n]);
        for (i, &x) in pos.iter().enumerate() {
            let Some((overlap, nrm)) = crate::geometry::ball_wall(x - w.centre, reach) else {
                continue;
            };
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
            books.overlap_guard(i, overlap, d.max_overlap, || {
                format!("ball-wall overlap {overlap:.3e} m exceeds {:.3e} m", d.max_overlap)
            });
            let (rec, _new) = map.touch(i as u32, WALL, || {
                new_record(i as u32, WALL, t, w.vial_point(w.centre + nrm * d.vial_radius), &kin)
            });
            let resp = respond_contact::<TWO_PART>(&law, &mut exprs.contact, rec, &kin, 1.0, step, t, dt, books);
            let f = -nrm * resp.f_n + tng * resp.f_t;
            force[i] += f;
            contacts[i] += 1;
            touches_wall[i] = true;
            // The wall's power: its surface velocity times the force, and its spin times the
            // rolling-resistance torque it exerts (none from a two-part law: skipping the
            // zero terms changes no bit, as the sums they would join are never −0).
            if TWO_PART {
                torque[i] += lever * resp.f_t;
                books.work_wall += f.dot(&v_wall) * dt;
            } else {
                torque[i] += lever * resp.f_t + resp.torque_i;
                books.work_wall += (f.dot(&v_wall) + resp.torque_i * w.wall_spin) * dt;
            }
        }
    }

    /// Stage 3b: ball-ball contacts among the neighbour list's pairs (closed-form narrow
    /// phase, held equal to parry's in `geometry`).
    fn ball_contacts<const TWO_PART: bool>(&mut self, w: &WallKinematics, books: &mut StepBooks) {
        let d = self.scratch.derived;
        let (dt, t, step) = (self.physics.dt, self.time, self.step);
        let law = self.physics.ball_ball;
        let r = d.radius;
        let Scratch {
            exprs,
            vpred,
            wpred,
            force,
            torque,
            contacts,
            verlet,
            ..
        } = &mut self.scratch;
        let map = &mut self.contacts;
        // Every per-ball array cut to the same length, so that one test of a pair's indices
        // stands for the bounds checks of all its reads and writes.
        let n = self.balls.pos.len();
        let (pos, vpred, wpred) = (&self.balls.pos[..n], &vpred[..n], &wpred[..n]);
        let (force, torque, contacts) = (&mut force[..n], &mut torque[..n], &mut contacts[..n]);
        for &(i, j) in &verlet.pairs {
            let (i, j) = (i as usize, j as usize);
            assert!(i < n && j < n, "neighbour list pair ({i}, {j}) for {n} balls");
            let Some((overlap, nrm)) = crate::geometry::ball_ball(pos[j] - pos[i], r) else {
                continue;
            };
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
            books.overlap_guard(i, overlap, d.max_overlap, || {
                format!("overlap {overlap:.3e} m with ball {j} exceeds {:.3e} m", d.max_overlap)
            });
            let (rec, _new) = map.touch(i as u32, j as u32, || {
                new_record(i as u32, j as u32, t, w.vial_point(pos[i] + nrm * lever), &kin)
            });
            let resp = respond_contact::<TWO_PART>(&law, &mut exprs.contact, rec, &kin, 0.0, step, t, dt, books);
            let f = -nrm * resp.f_n + tng * resp.f_t;
            force[i] += f;
            force[j] -= f;
            if TWO_PART {
                torque[i] += lever * resp.f_t;
                torque[j] += lever * resp.f_t;
            } else {
                torque[i] += lever * resp.f_t + resp.torque_i;
                torque[j] += lever * resp.f_t + resp.torque_j;
            }
            contacts[i] += 1;
            contacts[j] += 1;
        }
    }

    /// Stages 4–5: the frame's pseudo-forces and the body effects, then a ← F/m and, with
    /// `kick`, v ← v + ½ a dt (and the same for spins).
    fn body_forces_and_kick(&mut self, w: &WallKinematics, kick: bool, books: &mut StepBooks) {
        let d = self.scratch.derived;
        let (dt, t) = (self.physics.dt, self.time);
        let half_dt = 0.5 * dt;
        let rotating = self.physics.frame == Frame::Rotating;
        let effects = &self.physics.body_forces;
        let b = &mut self.balls;
        let n = b.pos.len();
        let Scratch {
            exprs,
            vpred,
            wpred,
            force,
            torque,
            ..
        } = &mut self.scratch;
        let (pos, vel, spin) = (&b.pos[..n], &mut b.vel[..n], &mut b.spin[..n]);
        let (acc, alpha) = (&mut b.acc[..n], &mut b.alpha[..n]);
        let (vpred, wpred, force, torque) = (&vpred[..n], &wpred[..n], &mut force[..n], &mut torque[..n]);
        if effects.is_empty() && exprs.body.is_empty() {
            // The paper's model: pseudo-forces only. A loop of its own keeps the general
            // one's effect and expression state out of the registers.
            let mut work_pseudo = 0.0;
            for i in 0..n {
                if rotating {
                    let f = w.pseudo_acceleration(pos[i], vpred[i]) * d.mass;
                    force[i] += f;
                    work_pseudo += f.dot(&vpred[i]) * dt;
                }
                acc[i] = force[i] / d.mass;
                alpha[i] = torque[i] / d.inertia;
                if kick {
                    vel[i] += acc[i] * half_dt;
                    spin[i] += alpha[i] * half_dt;
                }
            }
            books.work_pseudo += work_pseudo;
            return;
        }
        for i in 0..n {
            if rotating {
                let f = w.pseudo_acceleration(pos[i], vpred[i]) * d.mass;
                force[i] += f;
                books.work_pseudo += f.dot(&vpred[i]) * dt;
            }
            add_body_forces(
                effects,
                &mut exprs.body,
                w,
                &d,
                (t, dt),
                (pos[i], vpred[i], wpred[i]),
                (&mut force[i], &mut torque[i]),
                (&mut books.work_body, &mut books.dissipated_body),
            );
            acc[i] = force[i] / d.mass;
            alpha[i] = torque[i] / d.inertia;
            if kick {
                vel[i] += acc[i] * half_dt;
                spin[i] += alpha[i] * half_dt;
            }
        }
    }

    /// Stage 6a: this step's work and dissipation into the ledger and the revolution in
    /// progress (which closes if the step crossed its end).
    pub(crate) fn close_books(&mut self, books: &StepBooks) {
        self.ledger.book_step(books);
        self.observers.on_step_end(self.time, &books.flows());
    }

    /// Stage 6b: contacts not seen this step cease and become events. The step skips it
    /// when every contact in the map was seen (most steps: a contact lasts ~60 steps).
    fn cease_contacts(&mut self) {
        let t = self.time;
        let observers = &mut self.observers;
        let pending = &mut self.pending;
        let record = self.record_events;
        let physics = &self.physics;
        let radius = physics.balls.radius;
        let (mut released_t, mut released_roll) = (0.0, 0.0);
        self.contacts.sweep_ceased(self.step, |rec| {
            let (ev, left_t, left_roll) = finish_episode(physics, radius, t, rec);
            released_t += left_t;
            released_roll += left_roll;
            observers.on_event(&ev);
            if record {
                pending.push(ev);
            }
        });
        if released_t != 0.0 || released_roll != 0.0 {
            self.ledger.dissipated_tangential_dashpot += released_t;
            self.ledger.dissipated_rolling += released_roll;
            self.observers.add_dissipation(released_t, released_roll);
        }
    }

    /// Stage 6c: the divergence guard, trajectory samples, and the observers' view of each
    /// ball in the vial frame.
    fn observe_balls(&mut self, w: &WallKinematics) -> Result<()> {
        let (t, step, dt) = (self.time, self.step, self.physics.dt);
        let sample = self.trajectory_every > 0 && step.is_multiple_of(self.trajectory_every);
        let b = &self.balls;
        let n = b.pos.len();
        let (pos, vel, spin) = (&b.pos[..n], &b.vel[..n], &b.spin[..n]);
        let (contacts, touches_wall) = (&self.scratch.contacts[..n], &self.scratch.touches_wall[..n]);
        let trajectory = &mut self.trajectory;
        for i in 0..n {
            observe_ball(
                &mut self.observers,
                sample.then_some(&mut *trajectory),
                w,
                (step, t, dt),
                i,
                (pos[i], vel[i], spin[i]),
                (contacts[i], touches_wall[i]),
            )?;
        }
        Ok(())
    }

    /// Serialise the complete state (model, balls, contact map with spring states, time,
    /// ledger, observers, undrained events) to bytes. Restoring and continuing reproduces an
    /// uninterrupted run bit for bit.
    pub fn checkpoint(&self) -> Result<Vec<u8>> {
        crate::checkpoint::encode(self)
    }

    /// Restore a simulation saved by [`Simulation::checkpoint`].
    pub fn restore(bytes: &[u8]) -> Result<Self> {
        let mut sim: Simulation = crate::checkpoint::decode(bytes)?;
        if Physics::resolve(sim.physics.description().clone())? != sim.physics {
            return Err(PmillError::Checkpoint(
                "the saved physics does not match the saved model's effects".into(),
            ));
        }
        sim.scratch = Scratch::new(&sim.physics)?;
        Ok(sim)
    }
}

/// Stage 6c for ball `i` at position `x`, velocity `v` and spin `spin` (integration frame)
/// after step `step` (time `t`, step `dt`), with its contacts of the step: the divergence
/// guard, a trajectory sample (when `trajectory` is given) and the observers' view of the
/// ball in the vial frame. The step and the batch's lanes both observe through it.
#[inline(always)]
pub(crate) fn observe_ball(
    observers: &mut Observers,
    trajectory: Option<&mut Vec<TrajectorySample>>,
    w: &WallKinematics,
    (step, t, dt): (u64, f64, f64),
    i: usize,
    (x, v, spin): (Vector2<f64>, Vector2<f64>, f64),
    (contacts, touches_wall): (u32, bool),
) -> Result<()> {
    // One test for the five numbers: their sum is finite when each is (a finite sum
    // overflows only beyond 1e307, itself a divergence).
    if !(x.x + x.y + v.x + v.y + spin).is_finite() {
        let finite = x.x.is_finite() && x.y.is_finite() && v.x.is_finite() && v.y.is_finite();
        let reason = if finite && spin.is_finite() {
            "position, velocity or spin beyond 1e307".into()
        } else {
            "non-finite position, velocity or spin".into()
        };
        return Err(PmillError::Diverged {
            step,
            time: t,
            ball: i,
            reason,
        });
    }
    let (pv, vv) = w.to_vial_frame(x, v);
    if let Some(trajectory) = trajectory {
        trajectory.push(TrajectorySample {
            time: t,
            ball: i as u32,
            x: pv.x,
            y: pv.y,
            vx: vv.x,
            vy: vv.y,
            spin: w.vial_spin(spin),
        });
    }
    let view = BallView {
        pos: pv,
        vel: vv,
        contacts,
        touches_wall,
    };
    observers.on_ball(i, t, dt, &view);
    Ok(())
}

/// The event of a contact that ceased at time `t`, and the energy left in its tangential
/// and rolling springs (J), which is lost: the free Kelvin element relaxes through its
/// dashpot when the surfaces part. The event's tangential-dashpot and rolling channels
/// include it.
#[inline]
pub(crate) fn finish_episode(
    physics: &Physics,
    radius: f64,
    t: f64,
    rec: &ContactRecord,
) -> (CollisionEvent, f64, f64) {
    let mut ev = rec.event;
    ev.duration = t - ev.start_time;
    let law = if rec.j == WALL {
        &physics.ball_wall
    } else {
        &physics.ball_ball
    };
    let left = law.stored_energy(0.0, radius, rec.shape, &rec.state);
    let left_t = law.tangential.stored_energy(&rec.state);
    ev.dissipation.tangential_dashpot += left_t;
    ev.dissipation.rolling += left - left_t;
    (ev, left_t, left - left_t)
}

/// Add the body effects' and body expressions' forces on one ball (at `pos`, moving at `v`
/// with spin `spin`, integration frame; time t and step dt) to `force` and `torque`, one
/// term at a time in the model's order, and book each term over the step: the work the
/// vial's medium does, F·v_vial dt, into `work`, and the dissipation −(F·(v − v_vial) + τ ω)
/// dt into `lost` (body effects act through the vial's floor and air, whose motion does work
/// on the ball while the slip dissipates).
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn add_body_forces(
    effects: &[crate::effects::BodyForce],
    exprs: &mut [crate::expr::Compiled],
    w: &WallKinematics,
    d: &Derived,
    (t, dt): (f64, f64),
    (pos, v, spin): (Vector2<f64>, Vector2<f64>, f64),
    (force, torque): (&mut Vector2<f64>, &mut f64),
    (work, lost): (&mut f64, &mut f64),
) {
    if effects.is_empty() && exprs.is_empty() {
        return;
    }
    let rel = pos - w.centre;
    let v_vial = w.medium_velocity(rel);
    if !effects.is_empty() {
        let ctx = BodyContext {
            r: rel,
            v,
            spin,
            v_vial,
            mass: d.mass,
            radius: d.radius,
            t,
        };
        for e in effects {
            let (f, tq) = e.apply(&ctx);
            *force += f;
            *torque += tq;
            *work += f.dot(&v_vial) * dt;
            *lost += -(f.dot(&(v - v_vial)) + tq * spin) * dt;
        }
    }
    if !exprs.is_empty() {
        let u = v - v_vial;
        let vars = [
            rel.x,
            rel.y,
            rel.norm(),
            v.x,
            v.y,
            u.x,
            u.y,
            spin,
            d.mass,
            d.radius,
            t,
            GRAVITY,
        ];
        for e in exprs.iter_mut() {
            let (fx, fy, tq) = e.body(&vars);
            let f = Vector2::new(fx, fy);
            *force += f;
            *torque += tq;
            *work += f.dot(&v_vial) * dt;
            *lost += -(f.dot(&u) + tq * spin) * dt;
        }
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
        resp.dissipation.other += (f_n * kin.v_n - f_t * kin.v_t) * dt;
    }
}

/// The record of a contact first seen at time `t`: a fresh history, and the episode's
/// impact point (vial frame) and impact speeds from this step's kinematics.
pub(crate) fn new_record(i: u32, j: u32, t: f64, point: Vector2<f64>, kin: &ContactKinematics) -> ContactRecord {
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
            dissipation: Dissipation::default(),
        },
    }
}
