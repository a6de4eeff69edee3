//! Forces on single balls that are not contacts: the plug-in slot for physical effects that
//! act on a ball's body (drag, floor friction, user expressions). Each variant owns its
//! parameters and its physics; the step loop calls [`BodyForce::apply`] for every ball and
//! every active effect, in order, and books the work it does. Adding an effect means adding
//! a variant here; `sim.rs` does not change.

use crate::error::{non_negative, Result};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// What a body force may depend on, for one ball at one step. Vectors are in the
/// integration frame's axes.
#[derive(Debug, Clone, Copy)]
pub struct BodyContext {
    /// Ball position relative to the vial centre (m).
    pub r: Vector2<f64>,
    /// Ball velocity (m/s) in the integration frame.
    pub v: Vector2<f64>,
    /// Ball spin about +z (rad/s) in the integration frame.
    pub spin: f64,
    /// Velocity (m/s) of the vial's own material at the ball's centre (rigid rotation of the
    /// vial, and in the lab frame the vial centre's motion): the floor and the air inside
    /// move with it.
    pub v_vial: Vector2<f64>,
    /// Ball mass (kg).
    pub mass: f64,
    /// Ball radius (m).
    pub radius: f64,
    /// Simulated time (s).
    pub t: f64,
}

/// A non-contact force on each ball.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum BodyForce {
    /// Linear viscous drag against the air, which turns with the vial:
    /// F = −c (v − v_vial). `coefficient` c in N s/m.
    ViscousDrag {
        /// Drag coefficient c (N s/m).
        coefficient: f64,
    },
    /// Ball-floor friction under gravity along the vial axis: the floor turns with the vial,
    /// F = −μ_f m g (v − v_vial)/|v − v_vial|, linear below [`FLOOR_SLIP_REGULARISATION`]
    /// of slip so a ball carried with the floor does not chatter.
    FloorFriction {
        /// Friction coefficient μ_f (–).
        friction: f64,
        /// Gravitational acceleration g (m/s²).
        gravity: f64,
    },
}

/// Slip speed (m/s) below which floor friction is linear in the slip.
pub const FLOOR_SLIP_REGULARISATION: f64 = 1e-3;

impl BodyForce {
    /// Force (N) and torque about +z (N m) on the ball.
    #[inline]
    pub fn apply(&self, c: &BodyContext) -> (Vector2<f64>, f64) {
        match *self {
            BodyForce::ViscousDrag { coefficient } => (-(c.v - c.v_vial) * coefficient, 0.0),
            BodyForce::FloorFriction { friction, gravity } => {
                let slip = c.v - c.v_vial;
                let s = slip.norm().max(FLOOR_SLIP_REGULARISATION);
                (-slip * (friction * c.mass * gravity / s), 0.0)
            }
        }
    }

    /// Check the parameters.
    pub fn validate(&self) -> Result<()> {
        match *self {
            BodyForce::ViscousDrag { coefficient } => non_negative("viscous_drag.coefficient", coefficient),
            BodyForce::FloorFriction { friction, gravity } => {
                non_negative("floor_friction.friction", friction)?;
                non_negative("floor_friction.gravity", gravity)
            }
        }
    }

    /// Name of the effect, for listings.
    pub fn name(&self) -> &'static str {
        match self {
            BodyForce::ViscousDrag { .. } => "viscous_drag",
            BodyForce::FloorFriction { .. } => "floor_friction",
        }
    }
}
