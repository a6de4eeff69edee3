//! The model: every parameter of a simulation, in SI units, with the paper's Fritsch
//! Pulverisette 5 as the default preset. A [`Model`] is plain data (serialisable, part of a
//! checkpoint); [`Model::validate`] checks it and says what would be valid.

use crate::effects::BodyForce;
use crate::error::{finite, invalid, non_negative, positive, PmillError, Result};
use crate::expr::ExpressionSpec;
use crate::laws::{ContactLaw, NormalModel, OverlapShape, TangentialModel};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// An effect added to a model: its catalog name ([`crate::catalog`]) and parameter values (SI).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectSpec {
    /// Catalog name.
    pub name: String,
    /// Parameter values by name, in the catalog's order.
    pub params: Vec<(String, f64)>,
}

impl EffectSpec {
    /// Value of parameter `name`.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.params.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
}

/// Mill kinematics and vial geometry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mill {
    /// Planetary arm radius L (m): distance from the mill axis to the vial axis. P5: 0.122.
    pub arm_radius: f64,
    /// Arm angular velocity Ω (rad/s), about +z. P5 at 300 rpm: 31.416.
    pub arm_speed: f64,
    /// Speed ratio k: the vial's absolute angular velocity is k·Ω. P5: −1.25.
    pub speed_ratio: f64,
    /// Internal vial radius R_v (m). P5: 0.032 (64 mm diameter).
    pub vial_radius: f64,
    /// Time (s) over which Ω ramps linearly from 0 to `arm_speed` (0 = start at full speed).
    /// A ramp exercises the Euler pseudo-force.
    pub spin_up_time: f64,
    /// Actual / nominal arm speed (–): the mill may turn below its nominal speed under load
    /// (the `mill_speed_factor` effect). Ω(t) is `arm_speed × speed_factor` at full speed.
    pub speed_factor: f64,
}

impl Mill {
    /// Arm angular velocity Ω(t) (rad/s).
    #[inline]
    pub fn omega(&self, t: f64) -> f64 {
        let w = self.arm_speed * self.speed_factor;
        if self.spin_up_time > 0.0 && t < self.spin_up_time {
            w * t / self.spin_up_time
        } else {
            w
        }
    }

    /// Arm angular acceleration dΩ/dt (rad/s²).
    #[inline]
    pub fn omega_dot(&self, t: f64) -> f64 {
        if self.spin_up_time > 0.0 && t < self.spin_up_time {
            self.arm_speed * self.speed_factor / self.spin_up_time
        } else {
            0.0
        }
    }

    /// Arm angle θ(t) = ∫Ω dt (rad).
    #[inline]
    pub fn arm_angle(&self, t: f64) -> f64 {
        let tau = self.spin_up_time;
        let w = self.arm_speed * self.speed_factor;
        if tau > 0.0 && t < tau {
            0.5 * w * t * t / tau
        } else if tau > 0.0 {
            0.5 * w * tau + w * (t - tau)
        } else {
            w * t
        }
    }

    /// Angular velocity of the vial wall seen in the arm's rotating frame, (k − 1)Ω (rad/s).
    #[inline]
    pub fn wall_speed_relative(&self, t: f64) -> f64 {
        (self.speed_ratio - 1.0) * self.omega(t)
    }

    /// Duration of one vial revolution in the rotating frame, 2π / |(k − 1)Ω| (s), at full
    /// (actual) speed.
    pub fn revolution_period(&self) -> f64 {
        2.0 * PI / ((self.speed_ratio - 1.0) * self.arm_speed * self.speed_factor).abs()
    }
}

/// The grinding balls (all equal).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Balls {
    /// Number of balls N_b.
    pub count: usize,
    /// Ball radius R (m). Paper: 6.35e-3 (12.7 mm chrome steel).
    pub radius: f64,
    /// Ball density (kg/m³). Paper: 7800.
    pub density: f64,
}

impl Balls {
    /// Ball mass m = 4/3 π R³ ρ (kg).
    pub fn mass(&self) -> f64 {
        4.0 / 3.0 * PI * self.radius.powi(3) * self.density
    }
    /// Moment of inertia of a solid sphere, I = 2/5 m R² (kg m²).
    pub fn inertia(&self) -> f64 {
        0.4 * self.mass() * self.radius * self.radius
    }
}

/// Which reference frame the equations of motion are integrated in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Frame {
    /// The paper's frame: origin at the vial centre, rotating with the arm at Ω. Balls feel
    /// centrifugal, Coriolis and Euler accelerations; the wall turns at (k − 1)Ω.
    Rotating,
    /// The inertial frame: origin on the mill axis, the vial centre moves on its circle of
    /// radius L and the wall turns at kΩ; no pseudo-forces. Outputs (events, maps,
    /// departures) are mapped back into the vial (rotating) frame. A cross-check of the
    /// rotating frame.
    Lab,
}

impl Frame {
    /// Parse a frame name ("rotating" or "lab").
    pub fn from_name(name: &str) -> Result<Frame> {
        match name {
            "rotating" => Ok(Frame::Rotating),
            "lab" => Ok(Frame::Lab),
            _ => Err(PmillError::UnknownName {
                what: "frame".into(),
                name: name.into(),
                valid: "rotating, lab".into(),
            }),
        }
    }
    /// The frame's name.
    pub fn name(self) -> &'static str {
        match self {
            Frame::Rotating => "rotating",
            Frame::Lab => "lab",
        }
    }
}

/// What counts as a departure (the slip factor's D_actual, Eqn 3). The paper leaves it
/// open; another implementation or a laboratory may count by either rule, and the slip
/// factor moves by 0.1–0.3 between them in tumbling charges, so a comparison must predict
/// under the rule the measurement used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DepartureRule {
    /// A contact-free flight (touching neither the wall nor any ball) whose displacement
    /// from where the ball lost its last contact reaches
    /// [`Recording::departure_min_flight`]; re-armed by
    /// [`Recording::departure_rearm_angle`] / [`Recording::departure_rearm_time`]. The
    /// project's default.
    Flight,
    /// A ball that has left the wall counts once its centre is more than
    /// [`Recording::departure_depth`] inward from the wall-contact circle
    /// (|r| < R_v − R − depth) before it touches the wall again, whatever it touches on the
    /// way; the next departure needs a new wall contact, and with a non-zero
    /// [`Recording::departure_rearm_angle`] the ball must also have been carried that far
    /// round the vial (in contact with the wall) since its last counted departure.
    Radial,
}

impl DepartureRule {
    /// The rule named `name` ("flight" or "radial").
    pub fn from_name(name: &str) -> Result<DepartureRule> {
        match name {
            "flight" => Ok(DepartureRule::Flight),
            "radial" => Ok(DepartureRule::Radial),
            _ => Err(PmillError::UnknownName {
                what: "departure rule".into(),
                name: name.into(),
                valid: "flight, radial".into(),
            }),
        }
    }
    /// The rule's name.
    pub fn name(self) -> &'static str {
        match self {
            DepartureRule::Flight => "flight",
            DepartureRule::Radial => "radial",
        }
    }
}

/// What the observers record, and how a departure is defined.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Recording {
    /// Which rule counts departures (default [`DepartureRule::Flight`]).
    pub departure_rule: DepartureRule,
    /// Radial rule: how far inward from the wall-contact circle R_v − R the centre must move
    /// for a departure (m). Default: one ball radius (|r| < R_v − 2R).
    pub departure_depth: f64,
    /// A *departure* is a contact-free flight of a ball (touching neither the wall nor any
    /// other ball) whose straight-line displacement from the point where it lost its last
    /// contact reaches this distance (m). Default: one ball radius R. Rattling inside the
    /// charge (gaps of micrometres) never reaches it; a ball thrown from the shoulder reaches
    /// it even when the charge fills most of the vial, because the free flight is measured
    /// from the point of departure in any direction, not as a move inward from the wall.
    pub departure_min_flight: f64,
    /// After a counted departure, a ball must spend at least this long in contact (with the
    /// wall or other balls) before its next flight can count (s). Default 0: the angle rule
    /// below is the one that separates a new departure from a rebound.
    pub departure_rearm_time: f64,
    /// After a counted departure, the ball must be carried this far round the vial centre
    /// (rad, net, in the direction the wall turns, while in contact) before its next flight
    /// can count. Rebounds at the toe and hops down the charge face carry a ball against the
    /// wall's motion and do not re-arm it; being carried from the toe back up to the
    /// shoulder (well over a quarter turn without slip) does. Default π/2.
    pub departure_rearm_angle: f64,
    /// Number of cells along each side of the square impact and energy maps (paper: 41).
    pub map_bins: usize,
    /// Width of the impact-energy histogram bins (J; paper: 1 mJ).
    pub histogram_bin: f64,
    /// Number of histogram bins; impacts above the last edge go in the last bin.
    pub histogram_bins: usize,
    /// Divergence guard: an overlap beyond this fraction of R stops the run with an error.
    pub max_overlap_fraction: f64,
}

impl Default for Recording {
    fn default() -> Self {
        Recording {
            departure_rule: DepartureRule::Flight,
            departure_depth: 6.35e-3,
            departure_min_flight: 6.35e-3,
            departure_rearm_time: 0.0,
            departure_rearm_angle: 0.5 * PI,
            map_bins: 41,
            histogram_bin: 1e-3,
            histogram_bins: 100,
            max_overlap_fraction: 0.2,
        }
    }
}

/// A complete simulation model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// Mill kinematics and vial.
    pub mill: Mill,
    /// The balls.
    pub balls: Balls,
    /// Contact law between two balls (lens overlap).
    pub ball_ball: ContactLaw,
    /// Contact law between a ball and the vial wall (cap overlap).
    pub ball_wall: ContactLaw,
    /// Extra forces on each ball that are not contacts (empty in the paper).
    pub body_forces: Vec<BodyForce>,
    /// Physical effects from the catalog ([`crate::catalog`]), applied on top of the laws,
    /// body forces and kinematics above when a simulation starts (empty in the paper).
    pub effects: Vec<EffectSpec>,
    /// User-defined effects given as expressions ([`crate::expr`]), evaluated in the step.
    pub expressions: Vec<ExpressionSpec>,
    /// Integration frame.
    pub frame: Frame,
    /// Time step (s). Paper: ~1e-6.
    pub dt: f64,
    /// Observers' settings.
    pub recording: Recording,
    /// Which start of an ensemble (0: the hexagonal lattice at rest, as the paper). Start
    /// k ≥ 1 turns the lattice by k times the golden angle about the vial centre and gives
    /// each ball a velocity of 0.05 m/s in a direction drawn from (k, ball): the same
    /// charge, another realisation of its chaotic motion, for conditions whose outcome
    /// (rolling or tumbling) depends on the start.
    pub start: u32,
}

/// Paper's normal spring coefficient K̂n (N m⁻³).
pub const PAPER_NORMAL_STIFFNESS: f64 = 3250e10;
/// Paper's normal dashpot coefficient Ĉn for e = 0.5 (N s m⁻³).
pub const PAPER_NORMAL_DAMPING_E05: f64 = 700e6;
/// Paper's normal dashpot coefficient Ĉn for e = 0.3 (N s m⁻³), the sensitivity case.
pub const PAPER_NORMAL_DAMPING_E03: f64 = 1800e6;
/// Paper's tangential spring K_t (N/m).
pub const PAPER_TANGENTIAL_STIFFNESS: f64 = 17.3e6;
/// Paper's tangential dashpot C_t (N s/m).
pub const PAPER_TANGENTIAL_DAMPING: f64 = 460.0;
/// Paper's friction coefficient μ (pin-on-disk, powder coated).
pub const PAPER_FRICTION: f64 = 0.65;

/// Largest vial-to-ball radius ratio R_v / R a model may have: the hexagonal lattice of
/// ball sites ([`hex_sites`]) is enumerated to count N_b,max, about 0.9 (R_v/R)² sites.
pub const MAX_VIAL_TO_BALL_RATIO: f64 = 1000.0;

/// Minimum number of time steps a contact must span (see [`Model::max_time_step`]).
pub const MIN_STEPS_PER_CONTACT: u32 = 10;

impl Model {
    /// The paper's Fritsch Pulverisette 5 at 300 rpm with `n_balls` 12.7 mm chrome-steel
    /// balls. `restitution` selects the paper's damping: 0.5 → Ĉn = 700e6, 0.3 → 1800e6.
    pub fn paper(n_balls: usize, restitution: f64) -> Result<Model> {
        let damping = paper_damping(restitution)?;
        let law = ContactLaw::paper(
            PAPER_NORMAL_STIFFNESS,
            damping,
            PAPER_TANGENTIAL_STIFFNESS,
            PAPER_TANGENTIAL_DAMPING,
            PAPER_FRICTION,
        );
        let m = Model {
            mill: Mill {
                arm_radius: 0.122,
                arm_speed: 300.0 * 2.0 * PI / 60.0,
                speed_ratio: -1.25,
                vial_radius: 0.032,
                spin_up_time: 0.0,
                speed_factor: 1.0,
            },
            balls: Balls {
                count: n_balls,
                radius: 6.35e-3,
                density: 7800.0,
            },
            ball_ball: law,
            ball_wall: law,
            body_forces: Vec::new(),
            effects: Vec::new(),
            expressions: Vec::new(),
            frame: Frame::Rotating,
            dt: 1e-6,
            recording: Recording::default(),
            start: 0,
        };
        m.validate()?;
        Ok(m)
    }

    /// This model with a user-defined expression effect added (replacing one of the same name).
    pub fn with_expression(&self, spec: ExpressionSpec) -> Result<Model> {
        let mut m = self.clone();
        m.expressions.retain(|e| e.name != spec.name);
        m.expressions.push(spec);
        m.validate()?;
        Ok(m)
    }

    /// This model without effect `name` (an error if it has no such effect).
    pub fn without_effect(&self, name: &str) -> Result<Model> {
        if !self.effects.iter().any(|e| e.name == name) {
            return Err(PmillError::UnknownName {
                what: "effect of this model".into(),
                name: name.into(),
                valid: self
                    .effects
                    .iter()
                    .map(|e| e.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        let mut m = self.clone();
        m.effects.retain(|e| e.name != name);
        Ok(m)
    }

    /// The flat normal law (K̂n, Ĉn) of the description: the ball-ball law's (the paper's
    /// laws are volume laws on both contacts; NaN for a Hertz base law, which comes in as an
    /// effect instead).
    pub fn flat_normal(&self) -> (f64, f64) {
        match self.ball_ball.normal {
            NormalModel::VolumeKelvin { stiffness, damping } => (stiffness, damping),
            NormalModel::Hertz { .. } => (f64::NAN, f64::NAN),
        }
    }

    /// The flat tangential law (K_t, C_t, μ): the ball-ball law's; a frictionless law reads
    /// as the paper's spring and dashpot with μ = 0.
    pub fn flat_tangential(&self) -> (f64, f64, f64) {
        match self.ball_ball.tangential {
            TangentialModel::KelvinCoulomb {
                stiffness,
                damping,
                friction,
            } => (stiffness, damping, friction),
            TangentialModel::Frictionless => (PAPER_TANGENTIAL_STIFFNESS, PAPER_TANGENTIAL_DAMPING, 0.0),
        }
    }

    /// Set K̂n and/or Ĉn of both the ball-ball and the ball-wall volume laws (the flat
    /// description's fields set both; a per-contact value comes from an effect such as
    /// `wall_damping`). Not validated.
    pub fn set_flat_normal(&mut self, k: Option<f64>, c: Option<f64>) {
        for law in [&mut self.ball_ball, &mut self.ball_wall] {
            if let NormalModel::VolumeKelvin { stiffness, damping } = &mut law.normal {
                *stiffness = k.unwrap_or(*stiffness);
                *damping = c.unwrap_or(*damping);
            }
        }
    }

    /// Set K_t, C_t and/or μ of both laws; a frictionless law becomes the paper's
    /// Kelvin–Coulomb law first. Not validated.
    pub fn set_flat_tangential(&mut self, k: Option<f64>, c: Option<f64>, mu: Option<f64>) {
        for law in [&mut self.ball_ball, &mut self.ball_wall] {
            if law.tangential == TangentialModel::Frictionless {
                law.tangential = TangentialModel::KelvinCoulomb {
                    stiffness: PAPER_TANGENTIAL_STIFFNESS,
                    damping: PAPER_TANGENTIAL_DAMPING,
                    friction: PAPER_FRICTION,
                };
            }
            if let TangentialModel::KelvinCoulomb {
                stiffness,
                damping,
                friction,
            } = &mut law.tangential
            {
                *stiffness = k.unwrap_or(*stiffness);
                *damping = c.unwrap_or(*damping);
                *friction = mu.unwrap_or(*friction);
            }
        }
    }

    /// Ball mass (kg).
    pub fn ball_mass(&self) -> f64 {
        self.balls.mass()
    }

    /// Maximum number of balls N_b,max that fit in the vial: the sites of a hexagonal
    /// close-packed layer (spacing 2R, one ball at the centre) that lie inside the circle of
    /// radius R_v − R. 19 for the paper's geometry (centre + two hexagonal rings).
    pub fn max_balls(&self) -> usize {
        hex_sites(self.balls.radius, self.mill.vial_radius, 1.0).len()
    }

    /// Filling fraction n_v = N_b / N_b,max (Eqn 2).
    pub fn filling_fraction(&self) -> f64 {
        self.balls.count as f64 / self.max_balls().max(1) as f64
    }

    /// Reference impact speed (m/s) for the time-step check: the largest speed of the
    /// wall relative to the arm frame plus the lab speed of the vial centre's circle,
    /// |Ω|(L + R_v) + |kΩ| R_v. No ball in the mill hits harder than a wall point moves.
    pub fn reference_impact_speed(&self) -> f64 {
        let w = (self.mill.arm_speed * self.mill.speed_factor).abs();
        w * (self.mill.arm_radius + self.mill.vial_radius) + (self.mill.speed_ratio * w).abs() * self.mill.vial_radius
    }

    /// Estimated duration (s) of the shortest contact of `law` (undamped half period at the
    /// maximum overlap reached at the reference impact speed), for a surface of `shape`.
    pub fn shortest_contact(&self, law: &ContactLaw, shape: OverlapShape) -> f64 {
        let m = self.ball_mass();
        let m_eff = match shape {
            OverlapShape::Cap => m,
            OverlapShape::Lens => 0.5 * m,
        };
        let r = self.balls.radius;
        let v = self.reference_impact_speed().max(1e-3);
        // Maximum overlap from ½ m_eff v² = stored(δ), by bisection (law-agnostic).
        let target = 0.5 * m_eff * v * v;
        let (mut lo, mut hi) = (0.0, r);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if law.normal.stored_energy(mid, r, shape) < target {
                lo = mid
            } else {
                hi = mid
            }
        }
        let (k, _) = law.normal.linearised(hi, r, shape);
        // Nonlinear springs are stiffest at maximum overlap; π/ω there bounds the duration from below.
        PI * (m_eff / k).sqrt()
    }

    /// Largest time step the contact laws accept (s): the shortest contact must span at
    /// least [`MIN_STEPS_PER_CONTACT`] steps.
    pub fn max_time_step(&self) -> f64 {
        let a = self.shortest_contact(&self.ball_wall, OverlapShape::Cap);
        let b = self.shortest_contact(&self.ball_ball, OverlapShape::Lens);
        a.min(b) / MIN_STEPS_PER_CONTACT as f64
    }

    /// Check every parameter of the description except the effects' (see
    /// [`Model::validate`], in the catalog, which checks those and the time step).
    pub(crate) fn validate_description(&self) -> Result<()> {
        let mill = &self.mill;
        positive("arm_radius", mill.arm_radius)?;
        finite("arm_speed", mill.arm_speed)?;
        if mill.arm_speed == 0.0 {
            return Err(invalid("arm_speed", mill.arm_speed, "must be non-zero (rad/s)"));
        }
        finite("speed_ratio", mill.speed_ratio)?;
        if mill.speed_ratio == 1.0 {
            return Err(invalid(
                "speed_ratio",
                1.0,
                "must differ from 1 (k = 1 means the vial does not turn relative to the arm)",
            ));
        }
        positive("vial_radius", mill.vial_radius)?;
        non_negative("spin_up_time", mill.spin_up_time)?;
        positive("speed_factor", mill.speed_factor)?;
        positive("ball_radius", self.balls.radius)?;
        positive("ball_density", self.balls.density)?;
        if self.balls.radius >= mill.vial_radius {
            return Err(invalid(
                "ball_radius",
                self.balls.radius,
                &format!("must be smaller than vial_radius = {} m", mill.vial_radius),
            ));
        }
        // The vial's lattice of sites is enumerated (N_b,max): bound its size before that.
        if self.balls.radius * MAX_VIAL_TO_BALL_RATIO < mill.vial_radius {
            return Err(invalid(
                "ball_radius",
                self.balls.radius,
                &format!(
                    "must be at least vial_radius / {MAX_VIAL_TO_BALL_RATIO} = {:e} m (a vial of about 900 000 balls at most)",
                    mill.vial_radius / MAX_VIAL_TO_BALL_RATIO
                ),
            ));
        }
        let n_max = self.max_balls();
        if self.balls.count == 0 || self.balls.count > n_max {
            return Err(invalid(
                "n_balls",
                self.balls.count,
                &format!("must be between 1 and N_b,max = {n_max} for this vial and ball size"),
            ));
        }
        for (name, law) in [("ball_ball", &self.ball_ball), ("ball_wall", &self.ball_wall)] {
            validate_law(name, law)?;
        }
        for f in &self.body_forces {
            f.validate()?;
        }
        crate::expr::CompiledExpressions::new(&self.expressions)?;
        positive("dt", self.dt)?;
        let r = &self.recording;
        positive("departure_min_flight", r.departure_min_flight)?;
        positive("departure_depth", r.departure_depth)?;
        if r.departure_depth >= self.mill.vial_radius - self.balls.radius {
            return Err(invalid(
                "departure_depth",
                r.departure_depth,
                &format!(
                    "must be below R_v - R = {:.4e} m (the wall-contact circle's radius)",
                    self.mill.vial_radius - self.balls.radius
                ),
            ));
        }
        non_negative("departure_rearm_time", r.departure_rearm_time)?;
        non_negative("departure_rearm_angle", r.departure_rearm_angle)?;
        if r.map_bins == 0 || r.map_bins > 10_000 {
            return Err(invalid("map_bins", r.map_bins, "must be between 1 and 10000"));
        }
        positive("histogram_bin", r.histogram_bin)?;
        if r.histogram_bins == 0 || r.histogram_bins > 1_000_000 {
            return Err(invalid(
                "histogram_bins",
                r.histogram_bins,
                "must be between 1 and 1000000",
            ));
        }
        if !(r.max_overlap_fraction.is_finite() && r.max_overlap_fraction > 0.0 && r.max_overlap_fraction <= 1.0) {
            return Err(invalid(
                "max_overlap_fraction",
                r.max_overlap_fraction,
                "must be in (0, 1]",
            ));
        }
        Ok(())
    }

    /// The time step against the shortest contact of `physics` (this model resolved).
    pub(crate) fn check_time_step(&self, physics: &Model) -> Result<()> {
        let dt_max = physics.max_time_step();
        if self.dt > dt_max {
            let wall = physics.shortest_contact(&physics.ball_wall, OverlapShape::Cap);
            let ball = physics.shortest_contact(&physics.ball_ball, OverlapShape::Lens);
            let (duration, surface) = if wall <= ball {
                (wall, "ball-wall")
            } else {
                (ball, "ball-ball")
            };
            return Err(PmillError::TimeStepTooLarge {
                dt: self.dt,
                dt_max,
                duration,
                v_ref: physics.reference_impact_speed(),
                min_steps: MIN_STEPS_PER_CONTACT,
                surface,
            });
        }
        Ok(())
    }
}

/// Ĉn (N s m⁻³) of the paper's presets by coefficient of restitution.
pub fn paper_damping(restitution: f64) -> Result<f64> {
    if (restitution - 0.5).abs() < 1e-12 {
        Ok(PAPER_NORMAL_DAMPING_E05)
    } else if (restitution - 0.3).abs() < 1e-12 {
        Ok(PAPER_NORMAL_DAMPING_E03)
    } else {
        Err(invalid(
            "restitution",
            restitution,
            "the paper's presets are 0.5 (Ĉn = 700e6 N s m^-3) and 0.3 (Ĉn = 1800e6); set normal_damping directly for other values",
        ))
    }
}

fn validate_law(name: &str, law: &ContactLaw) -> Result<()> {
    match law.normal {
        NormalModel::VolumeKelvin { stiffness, damping } => {
            positive(&format!("{name}.normal_stiffness"), stiffness)?;
            non_negative(&format!("{name}.normal_damping"), damping)?;
        }
        NormalModel::Hertz { modulus, restitution } => {
            positive(&format!("{name}.hertz.modulus"), modulus)?;
            if !(restitution.is_finite() && restitution > 0.0 && restitution <= 1.0) {
                return Err(invalid(
                    &format!("{name}.hertz.restitution"),
                    restitution,
                    "must be in (0, 1]",
                ));
            }
        }
    }
    match law.tangential {
        TangentialModel::Frictionless => {}
        TangentialModel::KelvinCoulomb {
            stiffness,
            damping,
            friction,
        } => {
            positive(&format!("{name}.tangential_stiffness"), stiffness)?;
            non_negative(&format!("{name}.tangential_damping"), damping)?;
            non_negative(&format!("{name}.friction"), friction)?;
        }
    }
    Ok(())
}

/// Sites of a hexagonal lattice with spacing `2 R · spacing_factor`, one site at the vial
/// centre, that lie within R_v − R of the centre, nearest first (ties broken by angle from
/// +x, anticlockwise, so the order is deterministic).
pub fn hex_sites(r: f64, vial_radius: f64, spacing_factor: f64) -> Vec<[f64; 2]> {
    let a = 2.0 * r * spacing_factor;
    let limit = vial_radius - r;
    if limit < 0.0 {
        return Vec::new();
    }
    let n = (limit / a).ceil() as i64 + 2;
    let mut sites = Vec::new();
    let h = 3f64.sqrt() / 2.0;
    for row in -n..=n {
        for col in -2 * n..=2 * n {
            let x = a * (col as f64 + 0.5 * row as f64);
            let y = a * h * row as f64;
            let d = (x * x + y * y).sqrt();
            // A small tolerance so that a ring exactly at the limit counts as fitting.
            if d <= limit * (1.0 + 1e-12) {
                sites.push([x, y]);
            }
        }
    }
    sites.sort_by(|p, q| {
        let dp = (p[0] * p[0] + p[1] * p[1]).sqrt();
        let dq = (q[0] * q[0] + q[1] * q[1]).sqrt();
        let ap = p[1].atan2(p[0]).rem_euclid(2.0 * PI);
        let aq = q[1].atan2(q[0]).rem_euclid(2.0 * PI);
        // Rings at equal distance up to round-off compare by angle.
        if (dp - dq).abs() > 1e-9 * a {
            dp.partial_cmp(&dq).unwrap()
        } else {
            ap.partial_cmp(&aq).unwrap()
        }
    });
    sites
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_preset_has_nineteen_sites() {
        let m = Model::paper(8, 0.5).unwrap();
        assert_eq!(m.max_balls(), 19);
        assert!((m.filling_fraction() - 8.0 / 19.0).abs() < 1e-12);
        assert!((m.ball_mass() - 8.366e-3).abs() < 1e-5);
        assert!((m.mill.revolution_period() - 0.0889).abs() < 1e-4);
    }

    #[test]
    fn too_many_balls_rejected() {
        let e = Model::paper(20, 0.5).unwrap_err();
        assert!(e.to_string().contains("n_balls"), "{e}");
        assert!(e.to_string().contains("19"), "{e}");
    }

    #[test]
    fn paper_dt_accepted_and_large_dt_rejected() {
        let mut m = Model::paper(8, 0.5).unwrap();
        assert!(m.max_time_step() > 1e-6);
        m.dt = 1e-4;
        match m.validate() {
            Err(PmillError::TimeStepTooLarge { dt_max, .. }) => assert!(dt_max > 1e-6 && dt_max < 1e-4),
            other => panic!("expected TimeStepTooLarge, got {other:?}"),
        }
    }

    #[test]
    fn unknown_restitution_preset() {
        assert!(Model::paper(8, 0.4).unwrap_err().to_string().contains("restitution"));
    }
}
