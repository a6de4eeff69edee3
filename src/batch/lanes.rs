//! The lane kernel: `L` mills of one ball count in structure-of-arrays storage, one array
//! element per mill ("lane"), stepped together.
//!
//! Every per-lane quantity is an `[f64; L]` (or `[bool; L]`, `[u32; L]`); each stage is a
//! loop over the lanes whose body is the scalar step's arithmetic for one lane, operation
//! for operation, written branch-free (both sides computed, one selected) so that the
//! compiler turns the loop into SIMD instructions over the lanes. Rust never contracts a
//! multiply and an add into a fused multiply-add, and IEEE add, multiply, divide, square
//! root, comparison and `max` are exactly rounded (or exact) on every width, so each lane
//! gives the bits [`Simulation::step`] gives for that mill alone; `tests/batch.rs` checks it.
//!
//! The contact map becomes dense slots: one per ball for the wall, then one per pair
//! (i < j) in lexicographic order, each holding its lane's tangential spring, slider flag,
//! the step it was last seen and the episode so far, next to each other. With N ≤
//! [`super::MAX_BALLS`] every pair is tested every step (no neighbour list): the list only
//! ever skips pairs that cannot touch, so the contacts found, and the order their forces
//! are summed in (walls by ball, then pairs in (i, j) order), are the scalar step's.
//!
//! What is rare or per mill runs in scalar code per lane, reusing the scalar step's own
//! functions: the wall kinematics (its sin and cos), body effects, a new contact's place
//! in its lane's record order, contacts that cease (events), the energy books and the
//! observers (departures, maps, histograms), the divergence guard.

// Lane loops index several arrays with one lane number: the form the vectoriser reads.
#![allow(clippy::needless_range_loop)]

use super::simd::{F, M};
use crate::books::StepBooks;
use crate::contact::{CollisionEvent, ContactKind, ContactMap, ContactRecord, WALL};
use crate::dissipation::Dissipation;
use crate::error::{PmillError, Result};
use crate::frame::WallKinematics;
use crate::laws::{ContactState, NormalModel, OverlapShape, TangentialModel};
use crate::params::Frame;
use crate::sim::{add_body_forces, finish_episode, observe_ball, Derived, Simulation};
use nalgebra::Vector2;

/// What a lane does as it steps: reset its observers (and switch event recording) after
/// step `reset_at`, and stop after step `until` (absolute step numbers).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LanePlan {
    /// Step after which the observers restart (end of warm-up), if any.
    pub reset_at: Option<u64>,
    /// Whether finished events are kept from `reset_at` on.
    pub record_events_after_reset: bool,
    /// Step after which the lane stops.
    pub until: u64,
}

/// The parameters of one kind of contact (wall or ball) in every lane: the paper's modified
/// Kelvin normal law (K̂n, Ĉn) and Kelvin–Coulomb tangential law (K_t, C_t, μ, and the
/// Kelvin element's decay over one step).
#[derive(Debug, Clone, Copy)]
struct LawLanes<const L: usize> {
    kn: [f64; L],
    cn: [f64; L],
    kt: [f64; L],
    ct: [f64; L],
    mu: [f64; L],
    relax: [f64; L],
}

/// One contact slot in every lane: the law's history and the episode so far.
#[derive(Debug, Clone, Copy)]
struct Slot<const L: usize> {
    /// Tangential spring extension ξ (m).
    xi: [f64; L],
    /// Whether the Coulomb slider slid at the last step.
    sliding: [bool; L],
    /// Step at which the contact was last seen (u64::MAX: never).
    seen: [u64; L],
    /// Current overlap (m).
    overlap: [f64; L],
    /// The episode: start time, impact point, impact speeds, largest overlap and normal
    /// force, normal / tangential-dashpot / slider dissipation.
    start: [f64; L],
    impact_x: [f64; L],
    impact_y: [f64; L],
    impact_vn: [f64; L],
    impact_vt: [f64; L],
    max_overlap: [f64; L],
    peak_force: [f64; L],
    e_normal: [f64; L],
    e_dashpot: [f64; L],
    e_slider: [f64; L],
}

impl<const L: usize> Slot<L> {
    fn empty() -> Self {
        Slot {
            xi: [0.0; L],
            sliding: [false; L],
            seen: [u64::MAX; L],
            overlap: [0.0; L],
            start: [0.0; L],
            impact_x: [0.0; L],
            impact_y: [0.0; L],
            impact_vn: [0.0; L],
            impact_vt: [0.0; L],
            max_overlap: [0.0; L],
            peak_force: [0.0; L],
            e_normal: [0.0; L],
            e_dashpot: [0.0; L],
            e_slider: [0.0; L],
        }
    }
}

/// The wall's kinematics in every lane (see [`WallKinematics`]).
#[derive(Debug, Clone, Copy)]
struct WallLanes<const L: usize> {
    cx: [f64; L],
    cy: [f64; L],
    cvx: [f64; L],
    cvy: [f64; L],
    wall_spin: [f64; L],
    omega: [f64; L],
    omega_dot: [f64; L],
    arm: [f64; L],
    sin_v: [f64; L],
    cos_v: [f64; L],
}

/// One step's books in every lane (see [`StepBooks`]).
#[derive(Debug, Clone, Copy)]
struct BookLanes<const L: usize> {
    work_wall: [f64; L],
    work_pseudo: [f64; L],
    e_normal: [f64; L],
    e_dashpot: [f64; L],
    e_slider: [f64; L],
    touched: [u32; L],
}

/// The first overlap past the divergence guard's limit in each lane: (slot, overlap).
type Diverged<const L: usize> = [Option<(usize, f64)>; L];

/// One evaluated contact: what it adds to its balls and its lane's books.
#[derive(Debug, Clone, Copy, Default)]
struct Outcome {
    valid: bool,
    fresh: bool,
    overlap: f64,
    fx: f64,
    fy: f64,
    torque: f64,
    work: f64,
    e_normal: f64,
    e_dashpot: f64,
    e_slider: f64,
}

/// A contact's response in every lane: forces, the new spring state and this step's energy.
struct Response<const L: usize> {
    f_n: F<L>,
    f_contact: F<L>,
    f_t: F<L>,
    xi: F<L>,
    sliding: M<L>,
    e_normal: F<L>,
    e_dashpot: F<L>,
    e_slider: F<L>,
}

/// `L` mills stepped together (see the module docs). Lanes past `real` are padding: copies
/// of lane 0 that step along and are never read.
pub(crate) struct Lanes<const L: usize> {
    n: usize,
    rotating: bool,
    /// The lanes' simulations: physics, ledger, observers, events, trajectory. Their ball
    /// state and contact map are stale while the lane is live and are written back when it
    /// stops ([`Lanes::write_back`]).
    pub(crate) sims: Vec<Simulation>,
    pub(crate) real: usize,
    pub(crate) live: [bool; L],
    pub(crate) plans: [LanePlan; L],
    pub(crate) errors: Vec<Option<PmillError>>,
    derived: Vec<Derived>,
    body: [bool; L],
    step: [u64; L],
    time: [f64; L],
    dt: [f64; L],
    half_dt: [f64; L],
    mass: [f64; L],
    inertia: [f64; L],
    radius: [f64; L],
    vial_radius: [f64; L],
    reach: [f64; L],
    max_overlap: [f64; L],
    wall_law: LawLanes<L>,
    ball_law: LawLanes<L>,
    px: Vec<[f64; L]>,
    py: Vec<[f64; L]>,
    vx: Vec<[f64; L]>,
    vy: Vec<[f64; L]>,
    spin: Vec<[f64; L]>,
    ax: Vec<[f64; L]>,
    ay: Vec<[f64; L]>,
    alpha: Vec<[f64; L]>,
    vpx: Vec<[f64; L]>,
    vpy: Vec<[f64; L]>,
    wpred: Vec<[f64; L]>,
    fx: Vec<[f64; L]>,
    fy: Vec<[f64; L]>,
    torque: Vec<[f64; L]>,
    contacts: Vec<[u32; L]>,
    on_wall: Vec<[bool; L]>,
    /// Wall slots 0..n (slot i: ball i), then pair slots in (i, j) order.
    slots: Vec<Slot<L>>,
    pairs: Vec<(u32, u32)>,
    /// Each lane's contacts in progress, as slot numbers in the scalar contact map's
    /// record order (created in contact order, removed by swap-remove).
    order: Vec<Vec<u32>>,
    /// This step's contacts of one kind, (slot, lane) in slot order, and their outcomes.
    found: Vec<(u32, u32)>,
    out: Vec<Outcome>,
}

/// The law's parts as the lane kernel steps them: `Some((K̂n, Ĉn, K_t, C_t, μ))` for the
/// paper's family (volume Kelvin normal, Kelvin–Coulomb tangential, no rolling or
/// cohesion part).
fn paper_law(law: &crate::laws::ContactLaw) -> Option<(f64, f64, f64, f64, f64)> {
    if !law.is_two_part() {
        return None;
    }
    match (law.normal, law.tangential) {
        (
            NormalModel::VolumeKelvin { stiffness, damping },
            TangentialModel::KelvinCoulomb {
                stiffness: kt,
                damping: ct,
                friction,
            },
        ) => Some((stiffness, damping, kt, ct, friction)),
        _ => None,
    }
}

/// Why `sim` cannot be a lane (`None`: it can).
pub(crate) fn lane_refusal(sim: &Simulation) -> Option<String> {
    let m = sim.physics();
    if m.balls.count > super::MAX_BALLS {
        return Some(format!(
            "{} balls (lanes take at most {})",
            m.balls.count,
            super::MAX_BALLS
        ));
    }
    if !m.expressions.is_empty() {
        return Some("user expressions".into());
    }
    if paper_law(&m.ball_wall).is_none() || paper_law(&m.ball_ball).is_none() {
        return Some(
            "a contact law outside the paper's family (Hertz, rolling resistance, cohesion or no friction)".into(),
        );
    }
    None
}

fn law_lanes<const L: usize>(sims: &[Simulation], wall: bool) -> LawLanes<L> {
    let mut out = LawLanes {
        kn: [0.0; L],
        cn: [0.0; L],
        kt: [0.0; L],
        ct: [0.0; L],
        mu: [0.0; L],
        relax: [0.0; L],
    };
    for (l, sim) in sims.iter().enumerate() {
        let law = if wall {
            &sim.physics.ball_wall
        } else {
            &sim.physics.ball_ball
        };
        let (kn, cn, kt, ct, mu) = paper_law(law).expect("checked by lane_refusal");
        out.kn[l] = kn;
        out.cn[l] = cn;
        out.kt[l] = kt;
        out.ct[l] = ct;
        out.mu[l] = mu;
        let d = &sim.scratch.derived;
        out.relax[l] = if wall { d.relax_wall } else { d.relax_ball };
    }
    out
}

/// The tangential law (Kelvin–Coulomb, [`TangentialModel::force`]) in every lane, from the
/// spring's old extension: force, new extension, whether it slid, and the step's dashpot and
/// slider energy. Both branches are computed and one selected.
#[inline(always)]
fn kelvin_coulomb<const L: usize>(
    law: &LawLanes<L>,
    v_t: F<L>,
    dt: F<L>,
    f_n: F<L>,
    xi_old: F<L>,
) -> (F<L>, F<L>, M<L>, F<L>, F<L>) {
    let (kt, ct, mu, relax) = (F(law.kt), F(law.ct), F(law.mu), F(law.relax));
    let xi_trial = xi_old + v_t * dt;
    let trial = -(kt * xi_trial + ct * v_t);
    let limit = mu * f_n.max0();
    let stick = trial.abs().le(limit);
    let chain = limit * (-trial).signum();
    let target = chain / kt;
    let xi_slid = target + (xi_old - target) * relax;
    let f_t = stick.select(trial, -chain);
    let xi = stick.select(xi_trial, xi_slid);
    let e = -f_t * v_t * dt - 0.5 * kt * (xi * xi - xi_old * xi_old);
    let slider = (-f_t) * (v_t * dt - (xi - xi_old));
    let zero = F::splat(0.0);
    (
        f_t,
        xi,
        stick.not(),
        stick.select(e, e - slider),
        stick.select(zero, slider),
    )
}

impl<const L: usize> Lanes<L> {
    /// Lanes for `sims` (1 ≤ len ≤ L, one ball count and frame, each accepted by
    /// [`lane_refusal`]), each continuing from its simulation's state.
    pub(crate) fn new(mut sims: Vec<Simulation>) -> Self {
        let real = sims.len();
        assert!(real >= 1 && real <= L, "{real} simulations for {L} lanes");
        let n = sims[0].balls.pos.len();
        while sims.len() < L {
            sims.push(sims[0].clone());
        }
        let rotating = sims[0].physics.frame == Frame::Rotating;
        let pairs: Vec<(u32, u32)> = (0..n as u32)
            .flat_map(|i| (i + 1..n as u32).map(move |j| (i, j)))
            .collect();
        let derived: Vec<Derived> = sims.iter().map(|s| s.scratch.derived).collect();
        let per = |f: &dyn Fn(usize) -> f64| -> [f64; L] { std::array::from_fn(f) };
        let per_ball = |f: &dyn Fn(&Simulation, usize) -> f64| -> Vec<[f64; L]> {
            (0..n).map(|i| std::array::from_fn(|l| f(&sims[l], i))).collect()
        };
        let mut lanes = Lanes {
            n,
            rotating,
            real,
            live: std::array::from_fn(|l| l < real),
            plans: std::array::from_fn(|l| LanePlan {
                reset_at: None,
                record_events_after_reset: false,
                until: sims[l].step,
            }),
            errors: (0..L).map(|_| None).collect(),
            body: std::array::from_fn(|l| !sims[l].physics.body_forces.is_empty()),
            step: std::array::from_fn(|l| sims[l].step),
            time: std::array::from_fn(|l| sims[l].time),
            dt: per(&|l| sims[l].physics.dt),
            half_dt: per(&|l| 0.5 * sims[l].physics.dt),
            mass: per(&|l| derived[l].mass),
            inertia: per(&|l| derived[l].inertia),
            radius: per(&|l| derived[l].radius),
            vial_radius: per(&|l| derived[l].vial_radius),
            reach: per(&|l| derived[l].vial_radius - derived[l].radius),
            max_overlap: per(&|l| derived[l].max_overlap),
            wall_law: law_lanes(&sims, true),
            ball_law: law_lanes(&sims, false),
            px: per_ball(&|s, i| s.balls.pos[i].x),
            py: per_ball(&|s, i| s.balls.pos[i].y),
            vx: per_ball(&|s, i| s.balls.vel[i].x),
            vy: per_ball(&|s, i| s.balls.vel[i].y),
            spin: per_ball(&|s, i| s.balls.spin[i]),
            ax: per_ball(&|s, i| s.balls.acc[i].x),
            ay: per_ball(&|s, i| s.balls.acc[i].y),
            alpha: per_ball(&|s, i| s.balls.alpha[i]),
            vpx: vec![[0.0; L]; n],
            vpy: vec![[0.0; L]; n],
            wpred: vec![[0.0; L]; n],
            fx: vec![[0.0; L]; n],
            fy: vec![[0.0; L]; n],
            torque: vec![[0.0; L]; n],
            contacts: vec![[0; L]; n],
            on_wall: vec![[false; L]; n],
            slots: vec![Slot::empty(); n + pairs.len()],
            pairs,
            order: vec![Vec::new(); L],
            derived,
            sims: Vec::new(),
            found: Vec::new(),
            out: Vec::new(),
        };
        for (l, sim) in sims.iter().enumerate() {
            for rec in sim.contacts.records() {
                let k = lanes.slot_of(rec.i, rec.j);
                let s = &mut lanes.slots[k];
                s.xi[l] = rec.state.xi;
                s.sliding[l] = rec.state.sliding;
                s.seen[l] = rec.last_step;
                s.overlap[l] = rec.overlap;
                let ev = &rec.event;
                s.start[l] = ev.start_time;
                s.impact_x[l] = ev.impact_x;
                s.impact_y[l] = ev.impact_y;
                s.impact_vn[l] = ev.impact_normal_speed;
                s.impact_vt[l] = ev.impact_tangential_speed;
                s.max_overlap[l] = ev.max_overlap;
                s.peak_force[l] = ev.peak_normal_force;
                s.e_normal[l] = ev.dissipation.normal;
                s.e_dashpot[l] = ev.dissipation.tangential_dashpot;
                s.e_slider[l] = ev.dissipation.tangential_slider;
                lanes.order[l].push(k as u32);
            }
        }
        lanes.sims = sims;
        lanes
    }

    fn slot_of(&self, i: u32, j: u32) -> usize {
        if j == WALL {
            i as usize
        } else {
            let (i, j, n) = (i as usize, j as usize, self.n);
            // Pairs (a, b), a < i, come first: Σ_{a<i} (n − 1 − a).
            n + i * (2 * n - i - 1) / 2 + (j - i - 1)
        }
    }

    /// The contact record of slot `k` in lane `l`, as the scalar contact map holds it.
    fn record(&self, k: usize, l: usize) -> ContactRecord {
        let s = &self.slots[k];
        let (i, j, kind, shape) = if k < self.n {
            (k as u32, WALL, ContactKind::BallWall, OverlapShape::Cap)
        } else {
            let (i, j) = self.pairs[k - self.n];
            (i, j, ContactKind::BallBall, OverlapShape::Lens)
        };
        ContactRecord {
            i,
            j,
            state: ContactState {
                xi: s.xi[l],
                sliding: s.sliding[l],
                ..ContactState::default()
            },
            last_step: s.seen[l],
            overlap: s.overlap[l],
            shape,
            event: CollisionEvent {
                kind,
                ball_i: i,
                ball_j: j,
                start_time: s.start[l],
                duration: 0.0,
                impact_x: s.impact_x[l],
                impact_y: s.impact_y[l],
                impact_normal_speed: s.impact_vn[l],
                impact_tangential_speed: s.impact_vt[l],
                max_overlap: s.max_overlap[l],
                peak_normal_force: s.peak_force[l],
                dissipation: Dissipation {
                    normal: s.e_normal[l],
                    tangential_dashpot: s.e_dashpot[l],
                    tangential_slider: s.e_slider[l],
                    ..Dissipation::default()
                },
            },
        }
    }

    /// Write lane `l`'s balls, time, step and contact map back into its simulation.
    pub(crate) fn write_back(&mut self, l: usize) {
        let n = self.n;
        let records: Vec<ContactRecord> = self.order[l].iter().map(|&k| self.record(k as usize, l)).collect();
        let sim = &mut self.sims[l];
        for i in 0..n {
            sim.balls.pos[i] = Vector2::new(self.px[i][l], self.py[i][l]);
            sim.balls.vel[i] = Vector2::new(self.vx[i][l], self.vy[i][l]);
            sim.balls.spin[i] = self.spin[i][l];
            sim.balls.acc[i] = Vector2::new(self.ax[i][l], self.ay[i][l]);
            sim.balls.alpha[i] = self.alpha[i][l];
        }
        sim.step = self.step[l];
        sim.time = self.time[l];
        sim.contacts = ContactMap::from_records(n, records);
    }

    /// Step every live lane until each has reached its plan's end or `max_steps` steps were
    /// taken. Returns whether some lane is still live.
    #[inline(always)]
    pub(crate) fn advance(&mut self, max_steps: u64) -> bool {
        let mut left = 0;
        for l in 0..self.real {
            if self.live[l] {
                left = left.max(self.plans[l].until.saturating_sub(self.step[l]));
            }
        }
        for _ in 0..left.min(max_steps) {
            self.step_all();
            if !self.live.iter().any(|&b| b) {
                break;
            }
        }
        self.live.iter().any(|&b| b)
    }

    /// One step of every lane: the stages of [`Simulation::step`], in order.
    #[inline(always)]
    fn step_all(&mut self) {
        self.drift_and_predict();
        let mut w: [Option<WallKinematics>; L] = [None; L];
        for l in 0..L {
            self.step[l] += 1;
            self.time[l] = self.step[l] as f64 * self.dt[l];
            w[l] = Some(WallKinematics::at(&self.sims[l].physics, self.time[l]));
        }
        let w: [WallKinematics; L] = std::array::from_fn(|l| w[l].expect("set above"));
        let wl = WallLanes {
            cx: std::array::from_fn(|l| w[l].centre.x),
            cy: std::array::from_fn(|l| w[l].centre.y),
            cvx: std::array::from_fn(|l| w[l].centre_vel.x),
            cvy: std::array::from_fn(|l| w[l].centre_vel.y),
            wall_spin: std::array::from_fn(|l| w[l].wall_spin),
            omega: std::array::from_fn(|l| w[l].omega),
            omega_dot: std::array::from_fn(|l| w[l].omega_dot),
            arm: std::array::from_fn(|l| w[l].arm_radius),
            sin_v: std::array::from_fn(|l| w[l].sin_to_vial),
            cos_v: std::array::from_fn(|l| w[l].cos_to_vial),
        };
        let mut books = BookLanes {
            work_wall: [0.0; L],
            work_pseudo: [0.0; L],
            e_normal: [0.0; L],
            e_dashpot: [0.0; L],
            e_slider: [0.0; L],
            touched: [0; L],
        };
        let mut diverged: [Option<(usize, f64)>; L] = [None; L];
        self.wall_contacts(&wl, &mut books, &mut diverged);
        self.ball_contacts(&wl, &mut books, &mut diverged);
        let mut body = [(0.0, 0.0); L];
        self.body_forces_and_kick(&wl, &w, &mut books, &mut body);
        for l in 0..self.real {
            if self.live[l] {
                self.finish_lane_step(l, &w[l], &books, body[l], diverged[l]);
            }
        }
    }

    /// Stages 1–2 in every lane: half kick, drift, predicted velocities, cleared sums.
    #[inline(always)]
    fn drift_and_predict(&mut self) {
        let (hdt, dt) = (F(self.half_dt), F(self.dt));
        for i in 0..self.n {
            let (ax, ay, al) = (F(self.ax[i]), F(self.ay[i]), F(self.alpha[i]));
            let vx = F(self.vx[i]) + ax * hdt;
            let vy = F(self.vy[i]) + ay * hdt;
            let spin = F(self.spin[i]) + al * hdt;
            self.px[i] = (F(self.px[i]) + vx * dt).0;
            self.py[i] = (F(self.py[i]) + vy * dt).0;
            self.vx[i] = vx.0;
            self.vy[i] = vy.0;
            self.spin[i] = spin.0;
            self.vpx[i] = (vx + ax * hdt).0;
            self.vpy[i] = (vy + ay * hdt).0;
            self.wpred[i] = (spin + al * hdt).0;
            self.fx[i] = [0.0; L];
            self.fy[i] = [0.0; L];
            self.torque[i] = [0.0; L];
            self.contacts[i] = [0; L];
            self.on_wall[i] = [false; L];
        }
    }

    /// The contact law ([`crate::laws::ContactLaw::respond_two_part`]) in every lane for
    /// one slot kind: overlap, approach and slip speeds and the spring's old extension in,
    /// response out.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn respond(
        law: &LawLanes<L>,
        shape: OverlapShape,
        radius: F<L>,
        dt: F<L>,
        overlap: F<L>,
        v_n: F<L>,
        v_t: F<L>,
        xi_old: F<L>,
    ) -> Response<L> {
        let zero = F::splat(0.0);
        let spring = F(law.kn) * F::zip(overlap, radius, |d, r| shape.volume(d, r));
        let c = F(law.cn) * F::zip(overlap, radius, |d, r| shape.area(d, r));
        // Dashpot only while approaching.
        let approaching = v_n.gt(zero);
        let f_law = approaching.select(spring + c * v_n, spring);
        let power = approaching.select(c * v_n * v_n, zero);
        let f_contact = f_law.max0();
        let (f_t, xi, sliding, e_dashpot, e_slider) = kelvin_coulomb(law, v_t, dt, f_contact, xi_old);
        Response {
            f_n: f_law,
            f_contact,
            f_t,
            xi,
            sliding,
            e_normal: power * dt,
            e_dashpot,
            e_slider,
        }
    }

    /// Stage 3a in every lane: ball-wall contacts ([`crate::geometry::ball_wall`]). They
    /// are found lane by lane over each ball's wall slot, evaluated in packs of `L` contacts
    /// whatever their lanes (so that no vector work goes to lanes without a contact), and
    /// then added to the balls and the books in slot order, as the scalar step adds them.
    #[inline(always)]
    fn wall_contacts(&mut self, w: &WallLanes<L>, books: &mut BookLanes<L>, diverged: &mut Diverged<L>) {
        let reach = F(self.reach);
        let (cx, cy) = (F(w.cx), F(w.cy));
        self.found.clear();
        for i in 0..self.n {
            let rx = F(self.px[i]) - cx;
            let ry = F(self.py[i]) - cy;
            let hit = (rx * rx + ry * ry).le(reach * reach).not();
            if hit.any() {
                for l in 0..L {
                    if hit.0[l] {
                        self.found.push((i as u32, l as u32));
                    }
                }
            }
        }
        self.evaluate(w, true);
        self.accumulate(books, diverged, true);
    }

    /// Stage 3b in every lane: ball-ball contacts over every pair
    /// ([`crate::geometry::ball_ball`]), found, evaluated and added as the wall's.
    #[inline(always)]
    fn ball_contacts(&mut self, w: &WallLanes<L>, books: &mut BookLanes<L>, diverged: &mut Diverged<L>) {
        let r = F(self.radius);
        let sum = r + r;
        let reach2 = sum * sum;
        self.found.clear();
        for p in 0..self.pairs.len() {
            let (i, j) = (self.pairs[p].0 as usize, self.pairs[p].1 as usize);
            let dx = F(self.px[j]) - F(self.px[i]);
            let dy = F(self.py[j]) - F(self.py[i]);
            let near = (dx * dx + dy * dy).ge(reach2).not();
            if near.any() {
                for l in 0..L {
                    if near.0[l] {
                        self.found.push(((self.n + p) as u32, l as u32));
                    }
                }
            }
        }
        self.evaluate(w, false);
        self.accumulate(books, diverged, false);
    }

    /// Evaluate the contacts in `found`, `L` at a time.
    #[inline(always)]
    fn evaluate(&mut self, w: &WallLanes<L>, wall: bool) {
        let count = self.found.len();
        self.out.clear();
        self.out.resize(count, Outcome::default());
        let mut q = 0;
        while q < count {
            let m = (count - q).min(L);
            let idx: [(usize, usize); L] = std::array::from_fn(|c| {
                let (k, l) = self.found[q + c.min(m - 1)];
                (k as usize, l as usize)
            });
            self.pack(w, &idx, m, q, wall);
            q += m;
        }
    }

    /// One pack of contacts: `idx[c]` = (slot, lane) for c < m (the rest repeat the last).
    /// Geometry, kinematics, law and episode as the scalar step computes them for each;
    /// the slots are updated and each contact's forces and energies kept in `out[q + c]`.
    #[inline(always)]
    fn pack(&mut self, w: &WallLanes<L>, idx: &[(usize, usize); L], m: usize, q: usize, wall: bool) {
        let zero = F::splat(0.0);
        let lane = |a: &[f64; L]| F(std::array::from_fn(|c| a[idx[c].1]));
        // Balls i (and j) of each contact.
        let (bi, bj): ([usize; L], [usize; L]) = if wall {
            (std::array::from_fn(|c| idx[c].0), [0; L])
        } else {
            (
                std::array::from_fn(|c| self.pairs[idx[c].0 - self.n].0 as usize),
                std::array::from_fn(|c| self.pairs[idx[c].0 - self.n].1 as usize),
            )
        };
        let ball = |a: &Vec<[f64; L]>, b: &[usize; L]| F(std::array::from_fn(|c| a[b[c]][idx[c].1]));
        let slot = |f: &dyn Fn(&Slot<L>, usize) -> f64| F(std::array::from_fn(|c| f(&self.slots[idx[c].0], idx[c].1)));
        let (r, dt) = (lane(&self.radius), lane(&self.dt));
        let (pxi, pyi) = (ball(&self.px, &bi), ball(&self.py, &bi));
        let fresh = M(std::array::from_fn(|c| {
            let (k, l) = idx[c];
            self.slots[k].seen[l] != self.step[l].wrapping_sub(1)
        }));
        let xi_old = fresh.select(zero, slot(&|s, l| s.xi[l]));
        let (overlap, nx, ny, lever, v_n, v_t, valid, vw, q_point);
        if wall {
            let (cx, cy) = (lane(&w.cx), lane(&w.cy));
            let (reach, vial_radius) = (lane(&self.reach), lane(&self.vial_radius));
            let (rx, ry) = (pxi - cx, pyi - cy);
            let dist = (rx * rx + ry * ry).sqrt();
            overlap = dist - reach;
            (nx, ny) = (rx / dist, ry / dist);
            let (tx, ty) = (-ny, nx);
            // Both surfaces' velocities at the middle of the overlap (see Simulation).
            lever = r - 0.5 * overlap;
            let s = lane(&w.wall_spin) * (vial_radius + 0.5 * overlap);
            let (vwx, vwy) = (lane(&w.cvx) + tx * s, lane(&w.cvy) + ty * s);
            let lw = lever * ball(&self.wpred, &bi);
            let vrx = ball(&self.vpx, &bi) + tx * lw - vwx;
            let vry = ball(&self.vpy, &bi) + ty * lw - vwy;
            v_n = vrx * nx + vry * ny;
            v_t = vrx * tx + vry * ty;
            valid = M([true; L]);
            vw = (vwx, vwy);
            q_point = (cx + nx * vial_radius, cy + ny * vial_radius);
        } else {
            let sum = r + r;
            let dx = ball(&self.px, &bj) - pxi;
            let dy = ball(&self.py, &bj) - pyi;
            let d2 = dx * dx + dy * dy;
            let dist = d2.sqrt();
            overlap = -(dist - sum);
            valid = overlap.gt(zero);
            // As parry: coincident centres take +x as the normal.
            let coincide = d2.eq(zero);
            nx = coincide.select(F::splat(1.0), dx / dist);
            ny = coincide.select(zero, dy / dist);
            let (tx, ty) = (-ny, nx);
            // Contact point at the middle of the lens: lever arm R − δ/2 for both balls.
            lever = r - 0.5 * overlap;
            let lw = lever * (ball(&self.wpred, &bi) + ball(&self.wpred, &bj));
            let vrx = ball(&self.vpx, &bi) - ball(&self.vpx, &bj) + tx * lw;
            let vry = ball(&self.vpy, &bi) - ball(&self.vpy, &bj) + ty * lw;
            v_n = vrx * nx + vry * ny;
            v_t = vrx * tx + vry * ty;
            vw = (zero, zero);
            q_point = (pxi + nx * lever, pyi + ny * lever);
        }
        let (ix, iy) = if self.rotating {
            q_point
        } else {
            // WallKinematics::vial_point.
            let (dx, dy) = (q_point.0 - lane(&w.cx), q_point.1 - lane(&w.cy));
            let (s, c) = (lane(&w.sin_v), lane(&w.cos_v));
            (c * dx - s * dy, s * dx + c * dy)
        };
        let src = if wall { &self.wall_law } else { &self.ball_law };
        let law = LawLanes {
            kn: lane(&src.kn).0,
            cn: lane(&src.cn).0,
            kt: lane(&src.kt).0,
            ct: lane(&src.ct).0,
            mu: lane(&src.mu).0,
            relax: lane(&src.relax).0,
        };
        let shape = if wall { OverlapShape::Cap } else { OverlapShape::Lens };
        let resp = Self::respond(&law, shape, r, dt, overlap, v_n, v_t, xi_old);
        // ContactRecord::accumulate, from a fresh episode where new.
        let max0 = fresh.select(zero, slot(&|s, l| s.max_overlap[l]));
        let peak0 = fresh.select(zero, slot(&|s, l| s.peak_force[l]));
        let max1 = overlap.gt(max0).select(overlap, max0);
        let peak1 = resp.f_contact.gt(peak0).select(resp.f_contact, peak0);
        let en = fresh.select(zero, slot(&|s, l| s.e_normal[l])) + resp.e_normal;
        let ed = fresh.select(zero, slot(&|s, l| s.e_dashpot[l])) + resp.e_dashpot;
        let es = fresh.select(zero, slot(&|s, l| s.e_slider[l])) + resp.e_slider;
        let (tx, ty) = (-ny, nx);
        let fx = -nx * resp.f_n + tx * resp.f_t;
        let fy = -ny * resp.f_n + ty * resp.f_t;
        let tq = lever * resp.f_t;
        let work = (fx * vw.0 + fy * vw.1) * dt;
        let time = lane(&self.time);
        for c in 0..m {
            if !valid.0[c] {
                continue;
            }
            let (k, l) = idx[c];
            let s = &mut self.slots[k];
            s.xi[l] = resp.xi.0[c];
            s.sliding[l] = resp.sliding.0[c];
            s.seen[l] = self.step[l];
            s.overlap[l] = overlap.0[c];
            if fresh.0[c] {
                s.start[l] = time.0[c];
                s.impact_x[l] = ix.0[c];
                s.impact_y[l] = iy.0[c];
                s.impact_vn[l] = v_n.0[c];
                s.impact_vt[l] = v_t.0[c];
            }
            s.max_overlap[l] = max1.0[c];
            s.peak_force[l] = peak1.0[c];
            s.e_normal[l] = en.0[c];
            s.e_dashpot[l] = ed.0[c];
            s.e_slider[l] = es.0[c];
            self.out[q + c] = Outcome {
                valid: true,
                fresh: fresh.0[c],
                overlap: overlap.0[c],
                fx: fx.0[c],
                fy: fy.0[c],
                torque: tq.0[c],
                work: work.0[c],
                e_normal: resp.e_normal.0[c],
                e_dashpot: resp.e_dashpot.0[c],
                e_slider: resp.e_slider.0[c],
            };
        }
    }

    /// Add the evaluated contacts to the balls and each lane's books in slot order (the
    /// scalar step's order of summation), give new contacts their place in their lane's
    /// record order, and note the first overlap past the guard's limit in each lane.
    #[inline(always)]
    fn accumulate(&mut self, books: &mut BookLanes<L>, diverged: &mut Diverged<L>, wall: bool) {
        for q in 0..self.found.len() {
            let o = self.out[q];
            if !o.valid {
                continue;
            }
            let (k, l) = (self.found[q].0 as usize, self.found[q].1 as usize);
            if wall {
                let i = k;
                self.fx[i][l] += o.fx;
                self.fy[i][l] += o.fy;
                self.contacts[i][l] += 1;
                self.on_wall[i][l] = true;
                self.torque[i][l] += o.torque;
                books.work_wall[l] += o.work;
            } else {
                let (i, j) = (self.pairs[k - self.n].0 as usize, self.pairs[k - self.n].1 as usize);
                self.fx[i][l] += o.fx;
                self.fy[i][l] += o.fy;
                self.fx[j][l] -= o.fx;
                self.fy[j][l] -= o.fy;
                self.torque[i][l] += o.torque;
                self.torque[j][l] += o.torque;
                self.contacts[i][l] += 1;
                self.contacts[j][l] += 1;
            }
            books.e_normal[l] += o.e_normal;
            books.e_dashpot[l] += o.e_dashpot;
            books.e_slider[l] += o.e_slider;
            books.touched[l] += 1;
            if o.fresh {
                self.order[l].push(k as u32);
            }
            if o.overlap > self.max_overlap[l] && diverged[l].is_none() {
                diverged[l] = Some((k, o.overlap));
            }
        }
    }

    /// Stages 4–5 in every lane: pseudo-forces (rotating frame), body effects (scalar, per
    /// lane that has them), a ← F/m and the second half kick. `body` gets each lane's
    /// (work, dissipation) of the body effects.
    #[inline(always)]
    fn body_forces_and_kick(
        &mut self,
        w: &WallLanes<L>,
        wk: &[WallKinematics; L],
        books: &mut BookLanes<L>,
        body: &mut [(f64, f64); L],
    ) {
        let (m, inertia, dt, hdt) = (F(self.mass), F(self.inertia), F(self.dt), F(self.half_dt));
        let (arm, omega, omega_dot) = (F(w.arm), F(w.omega), F(w.omega_dot));
        let any_body = self.body.iter().any(|&b| b);
        for i in 0..self.n {
            if self.rotating {
                // WallKinematics::pseudo_acceleration: centrifugal, Coriolis, Euler.
                let (vpx, vpy) = (F(self.vpx[i]), F(self.vpy[i]));
                let sx = F(self.px[i]) + arm;
                let sy = F(self.py[i]) + 0.0;
                let om2 = omega * omega;
                let two = 2.0 * omega;
                let gx = sx * om2 - -vpy * two - -sy * omega_dot;
                let gy = sy * om2 - vpx * two - sx * omega_dot;
                let (fx, fy) = (gx * m, gy * m);
                self.fx[i] = (F(self.fx[i]) + fx).0;
                self.fy[i] = (F(self.fy[i]) + fy).0;
                books.work_pseudo = (F(books.work_pseudo) + (fx * vpx + fy * vpy) * dt).0;
            }
            if any_body {
                for l in 0..L {
                    if !self.body[l] {
                        continue;
                    }
                    let mut f = Vector2::new(self.fx[i][l], self.fy[i][l]);
                    let mut tq = self.torque[i][l];
                    let (work, lost) = &mut body[l];
                    add_body_forces(
                        &self.sims[l].physics.body_forces,
                        &mut [],
                        &wk[l],
                        &self.derived[l],
                        (self.time[l], self.dt[l]),
                        (
                            Vector2::new(self.px[i][l], self.py[i][l]),
                            Vector2::new(self.vpx[i][l], self.vpy[i][l]),
                            self.wpred[i][l],
                        ),
                        (&mut f, &mut tq),
                        (work, lost),
                    );
                    self.fx[i][l] = f.x;
                    self.fy[i][l] = f.y;
                    self.torque[i][l] = tq;
                }
            }
            let ax = F(self.fx[i]) / m;
            let ay = F(self.fy[i]) / m;
            let al = F(self.torque[i]) / inertia;
            self.ax[i] = ax.0;
            self.ay[i] = ay.0;
            self.alpha[i] = al.0;
            self.vx[i] = (F(self.vx[i]) + ax * hdt).0;
            self.vy[i] = (F(self.vy[i]) + ay * hdt).0;
            self.spin[i] = (F(self.spin[i]) + al * hdt).0;
        }
    }

    /// Stage 6 for lane `l`, in scalar code: the books into the ledger and the observers,
    /// the divergence guard, ceased contacts, the observers' view of each ball, and the
    /// lane's plan (reset, stop).
    fn finish_lane_step(
        &mut self,
        l: usize,
        w: &WallKinematics,
        b: &BookLanes<L>,
        (work_body, lost_body): (f64, f64),
        diverged: Option<(usize, f64)>,
    ) {
        let books = StepBooks {
            work_wall: b.work_wall[l],
            work_pseudo: b.work_pseudo[l],
            work_body,
            contacts: Dissipation {
                normal: b.e_normal[l],
                tangential_dashpot: b.e_dashpot[l],
                tangential_slider: b.e_slider[l],
                ..Dissipation::default()
            },
            dissipated_body: lost_body,
            diverged: None,
            touched: b.touched[l] as usize,
        };
        let (step, t) = (self.step[l], self.time[l]);
        {
            let sim = &mut self.sims[l];
            sim.step = step;
            sim.time = t;
            sim.close_books(&books);
        }
        if let Some((k, overlap)) = diverged {
            let limit = self.max_overlap[l];
            let (ball, reason) = if k < self.n {
                (k, format!("ball-wall overlap {overlap:.3e} m exceeds {limit:.3e} m"))
            } else {
                let (i, j) = self.pairs[k - self.n];
                (
                    i as usize,
                    format!("overlap {overlap:.3e} m with ball {j} exceeds {limit:.3e} m"),
                )
            };
            return self.stop_lane(
                l,
                Some(PmillError::Diverged {
                    step,
                    time: t,
                    ball,
                    reason,
                }),
            );
        }
        if books.touched != self.order[l].len() {
            self.cease_contacts(l);
        }
        if let Err(e) = self.observe_balls(l, w) {
            return self.stop_lane(l, Some(e));
        }
        let plan = self.plans[l];
        if plan.reset_at == Some(step) {
            let sim = &mut self.sims[l];
            sim.reset_observers();
            sim.set_record_events(plan.record_events_after_reset);
        }
        if step >= plan.until {
            self.stop_lane(l, None);
        }
    }

    fn stop_lane(&mut self, l: usize, error: Option<PmillError>) {
        self.write_back(l);
        self.errors[l] = error;
        self.live[l] = false;
    }

    /// Stage 6b for lane `l`: the contacts not seen this step cease, in the scalar map's
    /// record order ([`ContactMap::sweep_ceased`]), and become events.
    fn cease_contacts(&mut self, l: usize) {
        let (step, t) = (self.step[l], self.time[l]);
        let (mut released_t, mut released_roll) = (0.0, 0.0);
        let mut k = 0;
        while k < self.order[l].len() {
            let slot = self.order[l][k] as usize;
            if self.slots[slot].seen[l] == step {
                k += 1;
                continue;
            }
            self.order[l].swap_remove(k);
            let rec = self.record(slot, l);
            let sim = &mut self.sims[l];
            let (ev, left_t, left_roll) = finish_episode(&sim.physics, self.radius[l], t, &rec);
            released_t += left_t;
            released_roll += left_roll;
            sim.observers.on_event(&ev);
            if sim.record_events {
                sim.pending.push(ev);
            }
        }
        if released_t != 0.0 || released_roll != 0.0 {
            let sim = &mut self.sims[l];
            sim.ledger.dissipated_tangential_dashpot += released_t;
            sim.ledger.dissipated_rolling += released_roll;
            sim.observers.add_dissipation(released_t, released_roll);
        }
    }

    /// Stage 6c for lane `l` ([`Simulation`]'s `observe_balls`): the divergence guard,
    /// trajectory samples, the observers' view of each ball in the vial frame.
    fn observe_balls(&mut self, l: usize, w: &WallKinematics) -> Result<()> {
        let (t, step, dt) = (self.time[l], self.step[l], self.dt[l]);
        let sim = &mut self.sims[l];
        let sample = sim.trajectory_every > 0 && step.is_multiple_of(sim.trajectory_every);
        for i in 0..self.n {
            observe_ball(
                &mut sim.observers,
                sample.then_some(&mut sim.trajectory),
                w,
                (step, t, dt),
                i,
                (
                    Vector2::new(self.px[i][l], self.py[i][l]),
                    Vector2::new(self.vx[i][l], self.vy[i][l]),
                    self.spin[i][l],
                ),
                (self.contacts[i][l], self.on_wall[i][l]),
            )?;
        }
        Ok(())
    }
}
