//! On-line observers for what the paper reports: departures (slip factor, Eqn 3), energy
//! dissipated and work input per revolution, impacts per revolution, 41×41 maps of impact
//! count and energies (Figs 3 and 5), and 1 mJ impact-energy histograms (Fig 6).
//!
//! Observers see every finished [`CollisionEvent`] and, once per step, each ball's position,
//! velocity (vial frame) and contact count. All of their state is plain data, saved in
//! checkpoints. [`Observers::reset`] (called at the end of the warm-up) clears what has been
//! recorded but keeps flights in progress, so a departure that straddles the warm-up end
//! is counted once.

use crate::contact::{CollisionEvent, WALL};
use crate::params::{DepartureRule, Recording};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// One departure: a ball's contact-free flight from the charge (see
/// [`Recording::departure_min_flight`], [`Recording::departure_rearm_angle`] and
/// [`Recording::departure_rearm_time`]). Vial-frame quantities at the moment the ball lost
/// its last contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Departure {
    /// Ball index.
    pub ball: u32,
    /// Time the ball lost its last contact (s).
    pub time: f64,
    /// Departure point x (m).
    pub x: f64,
    /// Departure point y (m).
    pub y: f64,
    /// Velocity x at departure (m/s), vial frame.
    pub vx: f64,
    /// Velocity y at departure (m/s), vial frame.
    pub vy: f64,
    /// Polar angle of the departure point about the vial centre (rad, from +x, anticlockwise;
    /// +x points away from the mill axis).
    pub angle: f64,
    /// Whether the last contact lost was with the wall (a departure from the wall itself).
    pub from_wall: bool,
}

/// Sampled tracks of `n_balls` balls, frame-major: frame k's ball i at `k * n_balls + i`
/// (vial frame), with what a track reader detected at each sample.
#[derive(Debug, Clone, Copy)]
pub struct Tracks<'a> {
    /// Balls per frame.
    pub n_balls: usize,
    /// Time of each frame (s), increasing.
    pub times: &'a [f64],
    /// Centre positions (m).
    pub pos: &'a [Vector2<f64>],
    /// Centre velocities (m/s).
    pub vel: &'a [Vector2<f64>],
    /// Contacts (wall and balls) detected at each sample.
    pub contacts: &'a [u32],
    /// Whether one of them is the wall.
    pub touches_wall: &'a [bool],
}

/// The engine's departure counter run over sampled tracks (a camera's, or the engine's own
/// trajectory samples), frame by frame, under `model`'s departure rule: measured and
/// simulated tracks are counted by the same code as a simulation counts its steps. A ball
/// starts as at the start of a run (armed under the flight rule, waiting for a wall
/// contact under the radial one). Errors name the array whose length is wrong.
pub fn departures_in_tracks(model: &crate::params::Model, tracks: &Tracks) -> crate::error::Result<Vec<Departure>> {
    use crate::error::invalid;
    let n = tracks.n_balls;
    let frames = tracks.times.len();
    if n == 0 {
        return Err(invalid("n_balls", n, "must be at least 1"));
    }
    for (name, len) in [
        ("pos", tracks.pos.len()),
        ("vel", tracks.vel.len()),
        ("contacts", tracks.contacts.len()),
        ("touches_wall", tracks.touches_wall.len()),
    ] {
        if len != frames * n {
            return Err(invalid(
                name,
                len,
                &format!("must hold frames × balls = {frames} × {n} = {} values", frames * n),
            ));
        }
    }
    // Not `<=`: a NaN time must be refused too.
    let increases = |k: usize| tracks.times[k].partial_cmp(&tracks.times[k - 1]) == Some(std::cmp::Ordering::Greater);
    if let Some(k) = (1..frames).find(|&k| !increases(k)) {
        return Err(invalid(
            "times",
            tracks.times[k],
            &format!("must increase (frame {k} after {})", tracks.times[k - 1]),
        ));
    }
    let rec = &model.recording;
    let (vial, radius) = (model.mill.vial_radius, model.balls.radius);
    let wall_sign = (model.mill.speed_ratio - 1.0).signum() * model.mill.arm_speed.signum();
    let mut tracker = DepartureTracker::new(rec, n, vial - radius - rec.departure_depth, wall_sign, 0.5 * radius);
    for k in 0..frames {
        let dt = if k > 0 {
            tracks.times[k] - tracks.times[k - 1]
        } else if frames > 1 {
            tracks.times[1] - tracks.times[0]
        } else {
            0.0
        };
        for i in 0..n {
            let j = k * n + i;
            let view = BallView {
                pos: tracks.pos[j],
                vel: tracks.vel[j],
                contacts: tracks.contacts[j],
                touches_wall: tracks.touches_wall[j],
            };
            tracker.on_step(i, tracks.times[k], dt, &view);
        }
    }
    Ok(tracker.departures)
}

/// What the observers see of one ball at the end of a step (vial frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallView {
    /// Position (m).
    pub pos: Vector2<f64>,
    /// Velocity (m/s).
    pub vel: Vector2<f64>,
    /// Number of contacts (wall and balls) this step.
    pub contacts: u32,
    /// Whether one of them is the wall.
    pub touches_wall: bool,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
struct Flight {
    in_flight: bool,
    counted: bool,
    /// A departure may be counted (the ball has rejoined the charge since its last one).
    armed: bool,
    /// Time spent in contact since the last counted departure (s).
    carried: f64,
    /// Net angle (rad) the ball has been carried round the vial centre, in the wall's
    /// direction of motion, while in contact since the last counted departure.
    carried_angle: f64,
    /// Position at the previous step (m), None near the vial centre, where the polar angle
    /// is ill-defined.
    last_pos: Option<[f64; 2]>,
    start: [f64; 2],
    velocity: [f64; 2],
    time: f64,
    last_touched_wall: bool,
}

/// Tracks free flights and records departures under the model's [`DepartureRule`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DepartureTracker {
    rule: DepartureRule,
    /// Radial rule: a departure once |r| falls below this (m), R_v − R − depth.
    inner_radius: f64,
    min_flight: f64,
    rearm_time: f64,
    rearm_angle: f64,
    /// Sign of the wall's angular velocity in the vial frame.
    wall_sign: f64,
    /// Below this distance from the vial centre the polar angle is not tracked (m).
    min_radius: f64,
    flights: Vec<Flight>,
    /// Departures recorded since the last reset.
    pub departures: Vec<Departure>,
}

impl DepartureTracker {
    fn new(rec: &Recording, n: usize, inner_radius: f64, wall_sign: f64, min_radius: f64) -> Self {
        // The flight rule may count a ball's first flight; the radial rule needs a wall
        // contact first (the starting lattice lies inside the inner circle).
        let armed = Flight {
            armed: rec.departure_rule == DepartureRule::Flight,
            ..Default::default()
        };
        DepartureTracker {
            rule: rec.departure_rule,
            inner_radius,
            min_flight: rec.departure_min_flight,
            rearm_time: rec.departure_rearm_time,
            rearm_angle: rec.departure_rearm_angle,
            wall_sign,
            min_radius,
            flights: vec![armed; n],
            departures: Vec::new(),
        }
    }

    /// Update with one step of length `dt`; returns how many departures were completed.
    #[inline(always)]
    fn on_step(&mut self, ball: usize, t: f64, dt: f64, b: &BallView) -> u32 {
        match self.rule {
            DepartureRule::Flight => self.on_step_flight(ball, t, dt, b),
            DepartureRule::Radial => self.on_step_radial(ball, t, dt, b),
        }
    }

    /// The angle turned about the vial centre in one step, in the wall's direction, from
    /// sin Δθ = (a × b)/(|a||b|) with the first term of asin's series: a ball moves
    /// microns per step at r ≥ min_radius, so Δθ ~ 1e-3 rad and the series' remainder
    /// (~Δθ⁵/12) is far below rounding; no atan2 per ball per step.
    #[inline]
    fn turned(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        let r2 = b[0] * b[0] + b[1] * b[1];
        let s = (a[0] * b[1] - a[1] * b[0]) / (r2 * (a[0] * a[0] + a[1] * a[1])).sqrt();
        s * (1.0 + s * s * (1.0 / 6.0)) * self.wall_sign
    }

    /// Being carried since the last counted departure (in contact for the flight rule, on
    /// the wall for the radial one): time and net angle in the wall's direction.
    #[inline]
    fn carry(&mut self, ball: usize, dt: f64, prev: Option<[f64; 2]>, here: Option<[f64; 2]>) {
        let turned = match (prev, here) {
            (Some(a), Some(c)) => Some(self.turned(a, c)),
            _ => None,
        };
        let f = &mut self.flights[ball];
        f.carried += dt;
        if let Some(d) = turned {
            f.carried_angle += d;
        }
    }

    /// The radial rule ([`DepartureRule::Radial`]): armed by a wall contact (and, with a
    /// re-arm angle, by being carried that far with the wall), counted when the centre
    /// then gets deeper than the inner circle before the next wall contact.
    #[inline(always)]
    fn on_step_radial(&mut self, ball: usize, t: f64, dt: f64, b: &BallView) -> u32 {
        let (pos, vel) = (b.pos, b.vel);
        let r2 = pos.x * pos.x + pos.y * pos.y;
        let here = (r2 >= self.min_radius * self.min_radius).then_some([pos.x, pos.y]);
        let f = &mut self.flights[ball];
        let prev = std::mem::replace(&mut f.last_pos, here);
        if b.touches_wall {
            // Where and how the ball last touched the wall: the departure point if it
            // now goes inward.
            f.start = [pos.x, pos.y];
            f.velocity = [vel.x, vel.y];
            f.time = t;
            if !f.armed {
                self.carry(ball, dt, prev, here);
                let f = &mut self.flights[ball];
                f.armed =
                    f.carried >= self.rearm_time && (self.rearm_angle <= 0.0 || f.carried_angle >= self.rearm_angle);
            }
            return 0;
        }
        if f.armed && r2 < self.inner_radius * self.inner_radius {
            f.armed = false;
            f.carried = 0.0;
            f.carried_angle = 0.0;
            let (start, velocity, time) = (f.start, f.velocity, f.time);
            self.departures.push(Departure {
                ball: ball as u32,
                time,
                x: start[0],
                y: start[1],
                vx: velocity[0],
                vy: velocity[1],
                angle: start[1].atan2(start[0]),
                from_wall: true,
            });
            return 1;
        }
        0
    }

    /// The flight rule ([`DepartureRule::Flight`]).
    #[inline(always)]
    fn on_step_flight(&mut self, ball: usize, t: f64, dt: f64, b: &BallView) -> u32 {
        let BallView {
            pos,
            vel,
            contacts,
            touches_wall,
        } = *b;
        let f = &mut self.flights[ball];
        let r2 = pos.x * pos.x + pos.y * pos.y;
        let here = (r2 >= self.min_radius * self.min_radius).then_some([pos.x, pos.y]);
        let prev = std::mem::replace(&mut f.last_pos, here);
        if contacts > 0 {
            f.in_flight = false;
            f.last_touched_wall = touches_wall;
            if !f.armed {
                // Rebounds at the toe and hops down the charge face are short and carry the
                // ball against the wall's motion; being carried up with the charge is long
                // and turns the ball with the wall.
                self.carry(ball, dt, prev, here);
                let f = &mut self.flights[ball];
                f.armed = f.carried >= self.rearm_time && f.carried_angle >= self.rearm_angle;
            }
            return 0;
        }
        if !f.in_flight {
            f.in_flight = true;
            f.counted = false;
            f.start = [pos.x, pos.y];
            f.velocity = [vel.x, vel.y];
            f.time = t;
            return 0;
        }
        if f.armed && !f.counted {
            let dx = pos.x - f.start[0];
            let dy = pos.y - f.start[1];
            if dx * dx + dy * dy >= self.min_flight * self.min_flight {
                f.counted = true;
                f.armed = false;
                f.carried = 0.0;
                f.carried_angle = 0.0;
                self.departures.push(Departure {
                    ball: ball as u32,
                    time: f.time,
                    x: f.start[0],
                    y: f.start[1],
                    vx: f.velocity[0],
                    vy: f.velocity[1],
                    angle: f.start[1].atan2(f.start[0]),
                    from_wall: f.last_touched_wall,
                });
                return 1;
            }
        }
        0
    }
}

/// Energy flows of one step (J), as booked by the step pipeline.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepFlows {
    /// Work of the wall on the balls.
    pub work_wall: f64,
    /// Work of the pseudo-forces.
    pub work_pseudo: f64,
    /// Work of body-force effects.
    pub work_body: f64,
    /// Dissipated in normal dashpots.
    pub e_normal: f64,
    /// Dissipated tangentially (dashpot + slider).
    pub e_tangential: f64,
    /// Dissipated otherwise: rolling resistance, cohesion, body effects and expressions
    /// (the ledger books each apart).
    pub e_other: f64,
}

/// Totals over one revolution (or any interval). Energies are booked as they are
/// dissipated, step by step, so long-lasting contacts (rolling charges) count in the
/// revolution where their energy is lost, not when they end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Tally {
    /// Energy dissipated in normal dashpots (J).
    pub e_normal: f64,
    /// Energy dissipated tangentially, dashpot + slider (J).
    pub e_tangential: f64,
    /// Energy dissipated otherwise (J): rolling resistance, cohesion, body effects and
    /// expressions (the ledger books each apart).
    pub e_other: f64,
    /// Work done on the balls by the vial wall (J).
    pub work_wall: f64,
    /// Work done by pseudo-forces (J; zero on average in steady state).
    pub work_pseudo: f64,
    /// Work done by body-force effects (J).
    pub work_body: f64,
    /// Number of collision events that ended.
    pub impacts: u64,
    /// Number of ball-wall events that ended.
    pub wall_impacts: u64,
    /// Number of departures.
    pub departures: u64,
}

impl Tally {
    fn add_event(&mut self, ev: &CollisionEvent) {
        self.impacts += 1;
        if ev.ball_j == WALL {
            self.wall_impacts += 1;
        }
    }
}

/// Square maps over the vial, `bins × bins` cells covering [−R_v, R_v]², row-major with
/// row = y index (from −R_v upward) and column = x index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImpactMaps {
    /// Cells per side.
    pub bins: usize,
    /// Half-width of the mapped square (m), = R_v.
    pub half_width: f64,
    /// Impact count per cell (Fig 3).
    pub count: Vec<f64>,
    /// Normal energy per cell (J) (Fig 5).
    pub e_normal: Vec<f64>,
    /// Tangential energy per cell (J) (Fig 5).
    pub e_tangential: Vec<f64>,
}

impl ImpactMaps {
    fn new(bins: usize, half_width: f64) -> Self {
        ImpactMaps {
            bins,
            half_width,
            count: vec![0.0; bins * bins],
            e_normal: vec![0.0; bins * bins],
            e_tangential: vec![0.0; bins * bins],
        }
    }

    /// Cell index of a point, clamped into the square.
    pub fn cell(&self, x: f64, y: f64) -> usize {
        let b = self.bins as f64;
        let ix = (((x + self.half_width) / (2.0 * self.half_width)) * b)
            .floor()
            .clamp(0.0, b - 1.0) as usize;
        let iy = (((y + self.half_width) / (2.0 * self.half_width)) * b)
            .floor()
            .clamp(0.0, b - 1.0) as usize;
        iy * self.bins + ix
    }

    fn add_event(&mut self, ev: &CollisionEvent) {
        let c = self.cell(ev.impact_x, ev.impact_y);
        self.count[c] += 1.0;
        self.e_normal[c] += ev.dissipation.normal;
        self.e_tangential[c] += ev.e_tangential();
    }
}

/// Histograms of events by energy dissipated per impact (Fig 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnergyHistograms {
    /// Bin width (J).
    pub bin_width: f64,
    /// Events per normal-energy bin; bin k holds [k w, (k+1) w), the last bin everything above.
    pub normal: Vec<u64>,
    /// Events per tangential-energy bin.
    pub tangential: Vec<u64>,
}

impl EnergyHistograms {
    fn new(bins: usize, width: f64) -> Self {
        EnergyHistograms {
            bin_width: width,
            normal: vec![0; bins],
            tangential: vec![0; bins],
        }
    }

    /// Bin of an energy (J).
    pub fn bin(&self, e: f64) -> usize {
        let last = self.normal.len() - 1;
        ((e.max(0.0) / self.bin_width).floor() as usize).min(last)
    }

    fn add_event(&mut self, ev: &CollisionEvent) {
        let b = self.bin(ev.dissipation.normal);
        self.normal[b] += 1;
        let b = self.bin(ev.e_tangential());
        self.tangential[b] += 1;
    }
}

/// All standard observers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observers {
    /// Time recording (re)started (s).
    pub t_start: f64,
    /// Revolution period in the rotating frame (s).
    pub period: f64,
    /// Completed revolutions since the start.
    pub revolutions: Vec<Tally>,
    /// The revolution in progress.
    pub current: Tally,
    /// Departures.
    pub departures: DepartureTracker,
    /// Impact and energy maps.
    pub maps: ImpactMaps,
    /// Impact-energy histograms.
    pub histograms: EnergyHistograms,
    n_balls: usize,
    dt: f64,
}

impl Observers {
    /// Observers for `n_balls` balls in a vial of radius `vial_radius`.
    pub fn new(
        n_balls: usize,
        vial_radius: f64,
        period: f64,
        dt: f64,
        wall_sign: f64,
        radius: f64,
        rec: &Recording,
    ) -> Self {
        Observers {
            t_start: 0.0,
            period,
            revolutions: Vec::new(),
            current: Tally::default(),
            departures: DepartureTracker::new(
                rec,
                n_balls,
                vial_radius - radius - rec.departure_depth,
                wall_sign,
                0.5 * radius,
            ),
            maps: ImpactMaps::new(rec.map_bins, vial_radius),
            histograms: EnergyHistograms::new(rec.histogram_bins, rec.histogram_bin),
            n_balls,
            dt,
        }
    }

    /// Forget everything recorded (not flights in progress) and restart the clock at `t`.
    pub fn reset(&mut self, t: f64) {
        self.t_start = t;
        self.revolutions.clear();
        self.current = Tally::default();
        self.departures.departures.clear();
        let (bins, hw) = (self.maps.bins, self.maps.half_width);
        self.maps = ImpactMaps::new(bins, hw);
        let (n, w) = (self.histograms.normal.len(), self.histograms.bin_width);
        self.histograms = EnergyHistograms::new(n, w);
    }

    /// A finished event.
    pub fn on_event(&mut self, ev: &CollisionEvent) {
        self.current.add_event(ev);
        self.maps.add_event(ev);
        self.histograms.add_event(ev);
    }

    /// One ball at the end of a step (vial-frame position and velocity).
    // Always inlined into the step: called out of line, its view of the ball is stored
    // field by field and reloaded whole, and the failed store forwarding cost a quarter of
    // the step in the Python extension's build.
    #[inline(always)]
    pub fn on_ball(&mut self, ball: usize, t: f64, dt: f64, view: &BallView) {
        self.current.departures += self.departures.on_step(ball, t, dt, view) as u64;
    }

    /// Energy flows of one step, then close the revolution if the step crossed its end.
    #[inline]
    pub fn on_step_end(&mut self, t: f64, flows: &StepFlows) {
        let c = &mut self.current;
        c.work_wall += flows.work_wall;
        c.work_pseudo += flows.work_pseudo;
        c.work_body += flows.work_body;
        c.e_normal += flows.e_normal;
        c.e_tangential += flows.e_tangential;
        c.e_other += flows.e_other;
        let boundary = self.t_start + (self.revolutions.len() + 1) as f64 * self.period;
        // A revolution closes at the step nearest its end, so that a run of
        // `steps_for_revolutions(k)` steps completes exactly k revolutions.
        if t >= boundary - 0.5 * self.dt {
            self.revolutions.push(self.current);
            self.current = Tally::default();
        }
    }

    /// Energy dissipated outside the step's force evaluation (springs released when a
    /// contact ends), booked into the revolution in progress.
    pub fn add_dissipation(&mut self, tangential: f64, other: f64) {
        self.current.e_tangential += tangential;
        self.current.e_other += other;
    }

    /// Summary of what has been recorded, over completed revolutions.
    pub fn summary(&self) -> Summary {
        summarize(&self.revolutions, self.n_balls, self.period)
    }
}

/// A figure with its simulation uncertainty (standard error from batch means over
/// revolutions; NaN with fewer than two revolutions).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Mean.
    pub value: f64,
    /// Standard error of the mean.
    pub stderr: f64,
}

/// The paper's run-level outputs, per revolution of the vial in the rotating frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Completed revolutions counted.
    pub revolutions: usize,
    /// Revolution period (s).
    pub period: f64,
    /// Number of balls.
    pub n_balls: usize,
    /// Total departures D_actual.
    pub departures: u64,
    /// Slip factor f_s = 1 − D_actual / (N_b × revolutions) (Eqn 3).
    pub slip_factor: Estimate,
    /// Normal energy dissipated per revolution (J).
    pub energy_normal: Estimate,
    /// Tangential energy per revolution (J).
    pub energy_tangential: Estimate,
    /// Total (normal + tangential + other) per revolution (J).
    pub energy_total: Estimate,
    /// Normal dissipation rate (W).
    pub power_normal: Estimate,
    /// Tangential dissipation rate (W).
    pub power_tangential: Estimate,
    /// Total dissipation rate (W).
    pub power_total: Estimate,
    /// Work rate of the vial (wall + pseudo-forces + body effects) on the charge (W).
    pub power_input: Estimate,
    /// Collision events per revolution.
    pub impacts_per_rev: Estimate,
}

/// Mean of per-revolution values and its standard error from up to 20 batch means of
/// consecutive revolutions (NaN error below two values), as every summary reports it.
pub fn batch_estimate(values: &[f64]) -> Estimate {
    let n = values.len();
    if n == 0 {
        return Estimate {
            value: f64::NAN,
            stderr: f64::NAN,
        };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return Estimate {
            value: mean,
            stderr: f64::NAN,
        };
    }
    // Batch means: up to 20 batches of consecutive revolutions, so that correlation between
    // neighbouring revolutions does not shrink the error bar.
    let b = n.min(20);
    let size = n / b;
    let means: Vec<f64> = (0..b)
        .map(|k| values[k * size..(k + 1) * size].iter().sum::<f64>() / size as f64)
        .collect();
    let m = means.iter().sum::<f64>() / b as f64;
    let var = means.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (b - 1) as f64;
    Estimate {
        value: mean,
        stderr: (var / b as f64).sqrt(),
    }
}

/// Summarise per-revolution tallies.
pub fn summarize(revs: &[Tally], n_balls: usize, period: f64) -> Summary {
    let col = |f: &dyn Fn(&Tally) -> f64| -> Vec<f64> { revs.iter().map(f).collect() };
    let scale = |e: Estimate, s: f64| Estimate {
        value: e.value * s,
        stderr: e.stderr * s,
    };
    let en = batch_estimate(&col(&|t| t.e_normal));
    let et = batch_estimate(&col(&|t| t.e_tangential));
    let etot = batch_estimate(&col(&|t| t.e_normal + t.e_tangential + t.e_other));
    let win = batch_estimate(&col(&|t| t.work_wall + t.work_pseudo + t.work_body));
    let slip = batch_estimate(&col(&|t| 1.0 - t.departures as f64 / n_balls as f64));
    Summary {
        revolutions: revs.len(),
        period,
        n_balls,
        departures: revs.iter().map(|t| t.departures).sum(),
        slip_factor: slip,
        energy_normal: en,
        energy_tangential: et,
        energy_total: etot,
        power_normal: scale(en, 1.0 / period),
        power_tangential: scale(et, 1.0 / period),
        power_total: scale(etot, 1.0 / period),
        power_input: scale(win, 1.0 / period),
        impacts_per_rev: batch_estimate(&col(&|t| t.impacts as f64)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::ContactKind;
    use crate::dissipation::Dissipation;

    fn ev(x: f64, y: f64, en: f64, et: f64) -> CollisionEvent {
        CollisionEvent {
            kind: ContactKind::BallWall,
            ball_i: 0,
            ball_j: WALL,
            start_time: 0.0,
            duration: 1e-5,
            impact_x: x,
            impact_y: y,
            impact_normal_speed: 1.0,
            impact_tangential_speed: 0.0,
            max_overlap: 1e-5,
            peak_normal_force: 10.0,
            dissipation: Dissipation {
                normal: en,
                tangential_dashpot: et,
                ..Dissipation::default()
            },
        }
    }

    fn bv(pos: Vector2<f64>, vel: Vector2<f64>, contacts: u32, touches_wall: bool) -> BallView {
        BallView {
            pos,
            vel,
            contacts,
            touches_wall,
        }
    }

    fn flight_rule(min_flight: f64, rearm_time: f64, rearm_angle: f64) -> Recording {
        Recording {
            departure_min_flight: min_flight,
            departure_rearm_time: rearm_time,
            departure_rearm_angle: rearm_angle,
            ..Recording::default()
        }
    }

    fn radial_rule(rearm_angle: f64) -> Recording {
        Recording {
            departure_rule: DepartureRule::Radial,
            departure_rearm_angle: rearm_angle,
            ..Recording::default()
        }
    }

    #[test]
    fn departures_need_the_minimum_flight() {
        let mut d = DepartureTracker::new(&flight_rule(0.006, 1e-3, 0.0), 1, 0.0, -1.0, 0.003);
        let dt = 1e-4;
        let v = Vector2::new(1.0, 0.0);
        // In contact, then free: a rattle of 1 mm is not a departure.
        assert_eq!(d.on_step(0, 0.0, dt, &bv(Vector2::new(0.02, 0.0), v, 1, true)), 0);
        for k in 0..10 {
            assert_eq!(
                d.on_step(
                    0,
                    k as f64,
                    dt,
                    &bv(Vector2::new(0.02 - 1e-4 * k as f64, 0.0), v, 0, false)
                ),
                0
            );
        }
        assert_eq!(d.on_step(0, 11.0, dt, &bv(Vector2::new(0.019, 0.0), v, 1, false)), 0);
        // A real flight of 7 mm is one departure, counted once.
        let mut n = 0;
        for k in 0..20 {
            n += d.on_step(
                0,
                20.0 + k as f64,
                dt,
                &bv(Vector2::new(0.019 - 5e-4 * k as f64, 0.0), v, 0, false),
            );
        }
        assert_eq!(n, 1);
        assert_eq!(d.departures.len(), 1);
        assert_eq!(d.departures[0].x, 0.019);
        assert!(!d.departures[0].from_wall);
        // A bounce (one short contact) and a second long flight: the same departure cycle.
        let mut n = d.on_step(0, 40.0, dt, &bv(Vector2::new(0.009, 0.0), v, 1, false));
        for k in 0..20 {
            n += d.on_step(
                0,
                41.0 + k as f64,
                dt,
                &bv(Vector2::new(0.009 - 5e-4 * k as f64, 0.0), v, 0, false),
            );
        }
        assert_eq!(n, 0, "a rebound flight is not a new departure");
        // Carried with the charge for longer than the re-arm time: the next flight counts.
        for k in 0..11 {
            n += d.on_step(0, 70.0 + k as f64, dt, &bv(Vector2::new(0.0, 0.0), v, 2, true));
        }
        for k in 0..20 {
            n += d.on_step(
                0,
                90.0 + k as f64,
                dt,
                &bv(Vector2::new(5e-4 * k as f64, 0.0), v, 0, false),
            );
        }
        assert_eq!(n, 1);
        assert!(d.departures[1].from_wall);
    }

    #[test]
    fn departures_rearm_only_after_being_carried_round() {
        // Wall turning clockwise (sign −1): "carried" means the polar angle decreases.
        let mut d = DepartureTracker::new(
            &flight_rule(0.006, 0.0, std::f64::consts::FRAC_PI_2),
            1,
            0.0,
            -1.0,
            0.003,
        );
        let v = Vector2::zeros();
        let at = |deg: f64| Vector2::new(0.02 * deg.to_radians().cos(), 0.02 * deg.to_radians().sin());
        let fly = |d: &mut DepartureTracker, from: Vector2<f64>, t: f64| -> u32 {
            (0..20)
                .map(|k| {
                    d.on_step(
                        0,
                        t + k as f64,
                        1e-6,
                        &bv(from + Vector2::new(-5e-4 * k as f64, 0.0), v, 0, false),
                    )
                })
                .sum()
        };
        d.on_step(0, 0.0, 1e-6, &bv(at(0.0), v, 1, true));
        assert_eq!(fly(&mut d, at(0.0), 1.0), 1);
        // Carried 30° with the wall, then another flight: not a new departure.
        for k in 0..=30 {
            d.on_step(0, 30.0 + k as f64, 1e-6, &bv(at(-(k as f64)), v, 1, true));
        }
        assert_eq!(fly(&mut d, at(-30.0), 70.0), 0);
        // Carried a further 100°: re-armed.
        for k in 0..=100 {
            d.on_step(0, 100.0 + k as f64, 1e-6, &bv(at(-30.0 - k as f64), v, 1, true));
        }
        assert_eq!(fly(&mut d, at(-130.0), 300.0), 1);
        // Rolling back down against the wall's motion does not re-arm either.
        for k in 0..=120 {
            d.on_step(0, 400.0 + k as f64, 1e-6, &bv(at(-130.0 + k as f64), v, 1, true));
        }
        assert_eq!(fly(&mut d, at(-10.0), 600.0), 0);
    }

    #[test]
    fn radial_rule_counts_each_inward_move_after_a_wall_contact() {
        // Vial R_v = 0.032, R = 0.00635: the inner circle is R_v − 2R = 0.0193 m.
        let mut d = DepartureTracker::new(&radial_rule(0.0), 1, 0.032 - 2.0 * 0.00635, -1.0, 0.003);
        let v = Vector2::zeros();
        let x = |r: f64| Vector2::new(r, 0.0);
        // The starting lattice is inside the inner circle: no departure before a wall contact.
        assert_eq!(d.on_step(0, 0.0, 1e-6, &bv(x(0.0), v, 0, false)), 0);
        assert_eq!(d.on_step(0, 1.0, 1e-6, &bv(x(0.01), v, 1, false)), 0);
        // Touch the wall, move inward in contact with other balls only: counted when past
        // the inner circle, whatever else the ball touches.
        assert_eq!(d.on_step(0, 2.0, 1e-6, &bv(x(0.0257), v, 1, true)), 0);
        assert_eq!(d.on_step(0, 3.0, 1e-6, &bv(x(0.0200), v, 2, false)), 0);
        assert_eq!(d.on_step(0, 4.0, 1e-6, &bv(x(0.0190), v, 2, false)), 1);
        assert_eq!(
            d.departures[0].x, 0.0257,
            "the departure point is the last wall contact"
        );
        assert_eq!(d.departures[0].time, 2.0);
        // Deeper still before the next wall contact: the same departure.
        assert_eq!(d.on_step(0, 5.0, 1e-6, &bv(x(0.0100), v, 0, false)), 0);
        // A rebound at the toe (one wall step) and a fall inward: counted again, no re-arm.
        assert_eq!(d.on_step(0, 6.0, 1e-6, &bv(x(0.0257), v, 1, true)), 0);
        assert_eq!(d.on_step(0, 7.0, 1e-6, &bv(x(0.0150), v, 0, false)), 1);
        // Off the wall but not deep enough: nothing.
        assert_eq!(d.on_step(0, 8.0, 1e-6, &bv(x(0.0257), v, 1, true)), 0);
        assert_eq!(d.on_step(0, 9.0, 1e-6, &bv(x(0.0200), v, 0, false)), 0);
        assert_eq!(d.departures.len(), 2);
    }

    #[test]
    fn radial_rule_with_rearm_needs_a_carry_with_the_wall() {
        let mut d = DepartureTracker::new(&radial_rule(std::f64::consts::FRAC_PI_2), 1, 0.0193, -1.0, 0.003);
        let v = Vector2::zeros();
        let at = |deg: f64, r: f64| Vector2::new(r * deg.to_radians().cos(), r * deg.to_radians().sin());
        // Carried 100° clockwise with the wall (the wall's sense): armed; then inward: one.
        for k in 0..=100 {
            d.on_step(0, k as f64, 1e-6, &bv(at(-(k as f64), 0.0257), v, 1, true));
        }
        assert_eq!(d.on_step(0, 200.0, 1e-6, &bv(at(-100.0, 0.015), v, 0, false)), 1);
        // Back on the wall and carried only 30°: a fall inward is not a new departure.
        for k in 0..=30 {
            d.on_step(
                0,
                300.0 + k as f64,
                1e-6,
                &bv(at(-100.0 - k as f64, 0.0257), v, 1, true),
            );
        }
        assert_eq!(d.on_step(0, 400.0, 1e-6, &bv(at(-130.0, 0.015), v, 0, false)), 0);
    }

    #[test]
    fn maps_and_histograms_sum_to_events() {
        let rec = Recording::default();
        let mut o = Observers::new(3, 0.032, 0.1, 1e-6, -1.0, 0.00635, &rec);
        let events = [
            ev(0.03, 0.0, 2.5e-3, 0.1e-3),
            ev(-0.031, 0.01, 0.2e-3, 1.5e-3),
            ev(0.0, 0.0, 0.0, 0.0),
            ev(0.032, 0.032, 0.5, 0.0),
        ];
        for e in &events {
            o.on_event(e);
        }
        assert_eq!(o.maps.count.iter().sum::<f64>(), 4.0);
        let en: f64 = events.iter().map(|e| e.dissipation.normal).sum();
        assert!((o.maps.e_normal.iter().sum::<f64>() - en).abs() < 1e-15);
        assert_eq!(o.histograms.normal.iter().sum::<u64>(), 4);
        assert_eq!(o.histograms.normal[2], 1); // 2.5 mJ in [2, 3) mJ
        assert_eq!(o.histograms.normal[0], 2); // 0.2 mJ and 0
        assert_eq!(o.histograms.normal[99], 1); // 500 mJ overflows into the last bin
        assert_eq!(o.histograms.tangential[1], 1);
        // The centre of the vial is the centre cell of a 41×41 map.
        assert_eq!(o.maps.cell(0.0, 0.0), 20 * 41 + 20);
    }

    #[test]
    fn summary_scales_per_revolution() {
        let revs: Vec<Tally> = (0..10)
            .map(|k| Tally {
                e_normal: 1.0 + (k % 2) as f64,
                e_tangential: 0.5,
                departures: 2,
                impacts: 10,
                work_wall: 2.0,
                ..Default::default()
            })
            .collect();
        let s = summarize(&revs, 4, 0.1);
        assert!((s.energy_normal.value - 1.5).abs() < 1e-12);
        assert!((s.power_normal.value - 15.0).abs() < 1e-9);
        assert!((s.slip_factor.value - 0.5).abs() < 1e-12);
        assert_eq!(s.departures, 20);
        assert!((s.impacts_per_rev.value - 10.0).abs() < 1e-12);
        assert!(s.energy_normal.stderr > 0.0);
        assert_eq!(s.slip_factor.stderr, 0.0);
    }

    #[test]
    fn tracks_are_counted_by_the_engine_s_counter() {
        // One ball of the paper's model on a sampled track: at the wall (r = R_v − R), then
        // inward past R_v − 2R, back to the wall, inward again — two radial departures;
        // under the flight rule none: neither flight takes the centre one radius from the
        // first contact-free sample.
        let mut m = crate::params::Model::paper(1, 0.5).unwrap();
        m.recording.departure_rule = DepartureRule::Radial;
        m.recording.departure_rearm_angle = 0.0;
        let rc = m.mill.vial_radius - m.balls.radius;
        let radii = [rc, rc, 0.5 * rc, 0.4 * rc, rc, rc, 0.3 * rc, 0.3 * rc];
        let times: Vec<f64> = (0..radii.len()).map(|k| k as f64 * 1e-4).collect();
        let pos: Vec<Vector2<f64>> = radii.iter().map(|&r| Vector2::new(r, 0.0)).collect();
        let vel = vec![Vector2::zeros(); radii.len()];
        let wall: Vec<bool> = radii.iter().map(|&r| r >= rc).collect();
        let contacts: Vec<u32> = wall.iter().map(|&w| w as u32).collect();
        let tr = Tracks {
            n_balls: 1,
            times: &times,
            pos: &pos,
            vel: &vel,
            contacts: &contacts,
            touches_wall: &wall,
        };
        let deps = departures_in_tracks(&m, &tr).unwrap();
        assert_eq!(deps.len(), 2);
        assert!((deps[0].time - 1e-4).abs() < 1e-15 && (deps[1].time - 5e-4).abs() < 1e-15);
        m.recording.departure_rule = DepartureRule::Flight;
        m.recording.departure_rearm_angle = std::f64::consts::FRAC_PI_2;
        assert_eq!(departures_in_tracks(&m, &tr).unwrap().len(), 0);
        // Wrong lengths and unsorted times are errors naming the array.
        let short = Tracks {
            touches_wall: &wall[..3],
            ..tr
        };
        assert!(format!("{}", departures_in_tracks(&m, &short).unwrap_err()).contains("touches_wall"));
        let mut back = times.clone();
        back.swap(2, 3);
        let unsorted = Tracks { times: &back, ..tr };
        assert!(format!("{}", departures_in_tracks(&m, &unsorted).unwrap_err()).contains("times"));
    }
}
