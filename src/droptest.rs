//! The paper's calibration experiment: a ball dropped onto the (powder-coated) vial
//! surface on a force transducer. A normal impact at a given speed, integrated with the
//! same law and the same integrator as the mill, gives the coefficient of restitution, the
//! contact duration, the peak force and the force–time curve.
//!
//! Gravity is left out: during a ~60 µs contact m g (0.08 N) is negligible against forces of
//! hundreds of newtons. `surface = Wall` is a ball on a flat plate (cap overlap, the
//! ball-wall law); `surface = Ball` is a head-on impact of two equal free balls (lens overlap,
//! the ball-ball law, effective mass m/2) with `impact_speed` their relative speed.

use crate::error::{positive, PmillError, Result};
use crate::laws::{ContactKinematics, ContactState, OverlapShape};
use crate::params::Model;

/// Which surface the ball hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// A flat plate of the vial material (the paper's experiment).
    Wall,
    /// An identical free ball, head on.
    Ball,
}

impl Surface {
    /// Parse "wall" or "ball".
    pub fn from_name(name: &str) -> Result<Surface> {
        match name {
            "wall" => Ok(Surface::Wall),
            "ball" => Ok(Surface::Ball),
            _ => Err(PmillError::UnknownName {
                what: "surface".into(),
                name: name.into(),
                valid: "wall, ball".into(),
            }),
        }
    }
}

/// Result of a drop test.
#[derive(Debug, Clone, PartialEq)]
pub struct DropTest {
    /// Impact speed (m/s).
    pub impact_speed: f64,
    /// Coefficient of restitution e = rebound speed / impact speed.
    pub restitution: f64,
    /// Contact duration (s), with the end interpolated between steps.
    pub contact_duration: f64,
    /// Peak normal force (N).
    pub peak_force: f64,
    /// Largest overlap (m).
    pub max_overlap: f64,
    /// Energy dissipated (J).
    pub dissipated: f64,
    /// Times of the force samples (s).
    pub time: Vec<f64>,
    /// Normal force at each sample (N).
    pub force: Vec<f64>,
    /// Overlap at each sample (m).
    pub overlap: Vec<f64>,
}

/// Run a drop test of `model`'s law at `impact_speed` (m/s) with the model's time step.
pub fn drop_test(model: &Model, impact_speed: f64, surface: Surface) -> Result<DropTest> {
    positive("impact_speed", impact_speed)?;
    // The effects of the model apply (e.g. Hertz, wall damping, adhesion).
    let physics = crate::physics::Physics::resolve(model.clone())?;
    let model = &physics;
    let r = model.balls.radius;
    let m = model.ball_mass();
    let (law, shape, m_eff) = match surface {
        Surface::Wall => (model.ball_wall, OverlapShape::Cap, m),
        Surface::Ball => (model.ball_ball, OverlapShape::Lens, 0.5 * m),
    };
    let dt = model.dt;
    let mut state = ContactState::default();
    // Overlap δ and approach speed u = dδ/dt; contact starts at t = 0 with δ = 0.
    let (mut delta, mut u, mut a) = (0.0f64, impact_speed, 0.0f64);
    let (mut t, mut peak, mut max_overlap, mut dissipated) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut times, mut forces, mut overlaps) = (vec![0.0], vec![0.0], vec![0.0]);
    let max_steps = (1.0 / dt) as usize; // one simulated second: far beyond any contact
    for _ in 0..max_steps {
        let delta_prev = delta;
        let u_half = u + 0.5 * a * dt;
        delta += u_half * dt;
        t += dt;
        if delta <= 0.0 {
            // Separated between the steps: interpolate the crossing of δ = 0.
            let frac = delta_prev / (delta_prev - delta);
            let t_end = t - dt + frac * dt;
            // No force after separation: the rebound speed is the half-step speed.
            times.push(t_end);
            forces.push(0.0);
            overlaps.push(0.0);
            return Ok(DropTest {
                impact_speed,
                restitution: -u_half / impact_speed,
                contact_duration: t_end,
                peak_force: peak,
                max_overlap,
                dissipated,
                time: times,
                force: forces,
                overlap: overlaps,
            });
        }
        let u_pred = u_half + 0.5 * a * dt;
        let kin = ContactKinematics {
            overlap: delta,
            v_n: u_pred,
            v_t: 0.0,
            rolling_rate: 0.0,
            radius: r,
            shape,
            eff_mass: m_eff,
            relax: law.tangential.relaxation(dt),
        };
        let resp = law.respond(&kin, &mut state, dt);
        a = -resp.f_n / m_eff;
        u = u_half + 0.5 * a * dt;
        peak = peak.max(resp.f_n_contact);
        max_overlap = max_overlap.max(delta);
        let d = &resp.dissipation;
        dissipated += d.normal + (d.rolling + d.cohesion + d.other);
        times.push(t);
        forces.push(resp.f_n);
        overlaps.push(delta);
        if delta > r {
            break;
        }
    }
    Err(PmillError::Diverged {
        step: times.len() as u64,
        time: t,
        ball: 0,
        reason: format!("drop test at {impact_speed} m/s did not rebound (overlap {delta:.3e} m)"),
    })
}
