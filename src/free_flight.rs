//! Free flight: the acceleration of a ball touching nothing, from the step's own force code
//! (the rotating frame's pseudo-forces, body effects, body expressions), for trajectory
//! analyses that subtract it from measured accelerations.

use crate::error::Result;
use crate::frame::WallKinematics;
use crate::params::Model;
use crate::physics::Physics;
use crate::sim::{add_body_forces, Derived};
use nalgebra::{Matrix2, Vector2};

/// The acceleration of a free ball — one touching neither the wall nor another ball — in
/// the vial frame, from the same code the step runs: the rotating frame's pseudo-forces at
/// the mill's speed at time t (spin-up and `mill_speed_factor` included) plus the model's
/// body effects and body expressions. What a trajectory analysis subtracts from measured
/// accelerations to see what the model lacks.
#[derive(Debug, Clone)]
pub struct FreeFlight {
    physics: Physics,
    derived: Derived,
    exprs: crate::expr::CompiledExpressions,
}

impl FreeFlight {
    /// For `model` (validated; its effects resolved; its integration frame is irrelevant:
    /// the answer is in the vial frame).
    pub fn new(model: &Model) -> Result<Self> {
        let physics = Physics::resolve(model.clone())?.in_vial_frame();
        Ok(FreeFlight {
            derived: Derived::new(&physics),
            exprs: crate::expr::CompiledExpressions::new(&physics.expressions)?,
            physics,
        })
    }

    /// Acceleration (m/s²) and angular acceleration (rad/s²) of a free ball at `pos` (m)
    /// with velocity `vel` (m/s) and spin `spin` (rad/s) relative to the vial frame, at
    /// time `t` (s).
    pub fn acceleration(&mut self, pos: Vector2<f64>, vel: Vector2<f64>, spin: f64, t: f64) -> (Vector2<f64>, f64) {
        self.acceleration_of(false, pos, vel, spin, t)
    }

    /// The frame terms of the vial frame at time `t` as the affine map they are in the
    /// state of a free ball, a = a₀ + J_r r + J_v v (m/s², s⁻², s⁻¹): centrifugal and Euler
    /// terms in r, Coriolis in v. Read off [`WallKinematics::pseudo_acceleration`] itself
    /// at the origin and the unit vectors, so that an estimator which integrates the
    /// frame terms by parts against track positions uses the engine's, not a copy.
    pub fn frame_map(&self, t: f64) -> (Vector2<f64>, Matrix2<f64>, Matrix2<f64>) {
        let w = WallKinematics::at(&self.physics, t);
        let z = Vector2::zeros();
        let a0 = w.pseudo_acceleration(z, z);
        let (ex, ey) = (Vector2::x(), Vector2::y());
        let jr = Matrix2::from_columns(&[w.pseudo_acceleration(ex, z) - a0, w.pseudo_acceleration(ey, z) - a0]);
        let jv = Matrix2::from_columns(&[w.pseudo_acceleration(z, ex) - a0, w.pseudo_acceleration(z, ey) - a0]);
        (a0, jr, jv)
    }

    /// As [`FreeFlight::acceleration`]; with `body_only`, the body effects' part alone.
    pub fn acceleration_of(
        &mut self,
        body_only: bool,
        pos: Vector2<f64>,
        vel: Vector2<f64>,
        spin: f64,
        t: f64,
    ) -> (Vector2<f64>, f64) {
        let w = WallKinematics::at(&self.physics, t);
        let d = self.derived;
        let mut force = if body_only {
            Vector2::zeros()
        } else {
            w.pseudo_acceleration(pos, vel) * d.mass
        };
        let mut torque = 0.0;
        add_body_forces(
            &self.physics.body_forces,
            &mut self.exprs.body,
            &w,
            &d,
            (t, 0.0),
            (pos, vel, spin),
            (&mut force, &mut torque),
            (&mut 0.0, &mut 0.0),
        );
        (force / d.mass, torque / d.inertia)
    }
}
