//! Frame terms: where the vial is and how its wall moves at one instant, the pseudo-forces
//! of the rotating frame, and the mapping of integration-frame states into the vial frame.
//!
//! Two integration frames (see [`Frame`]): the paper's rotating frame (origin at the vial
//! centre, axes turning with the arm at Ω; the wall turns at (k − 1)Ω and the balls feel
//! centrifugal, Coriolis and Euler forces) and the lab frame (origin on the mill axis; the
//! vial centre moves on its circle of radius L and the wall turns at kΩ; no pseudo-forces).
//! Outputs are always in the vial frame.

use crate::params::{Frame, Model};
use nalgebra::Vector2;

/// ẑ × v.
#[inline]
pub(crate) fn perp(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

/// v turned by `angle` (rad) about +z.
#[inline]
pub(crate) fn rotate(v: Vector2<f64>, angle: f64) -> Vector2<f64> {
    let (s, c) = angle.sin_cos();
    turn(v, s, c)
}

/// v turned by the angle whose sine and cosine are `s`, `c`.
#[inline]
fn turn(v: Vector2<f64>, s: f64, c: f64) -> Vector2<f64> {
    Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// Where the vial is and how its wall moves, in the integration frame, at one instant.
/// Computed once per step.
#[derive(Debug, Clone, Copy)]
pub struct WallKinematics {
    /// Integration frame.
    pub frame: Frame,
    /// Vial centre (m).
    pub centre: Vector2<f64>,
    /// Vial centre velocity (m/s).
    pub centre_vel: Vector2<f64>,
    /// Wall angular velocity (rad/s).
    pub wall_spin: f64,
    /// Rotation taking integration-frame axes to vial-frame (arm) axes (rad).
    pub to_vial: f64,
    /// sin and cos of `to_vial` (lab frame; 0 and 1 in the rotating frame).
    pub(crate) sin_to_vial: f64,
    pub(crate) cos_to_vial: f64,
    /// Arm angular velocity Ω (rad/s).
    pub omega: f64,
    /// dΩ/dt (rad/s²).
    pub omega_dot: f64,
    /// Arm radius L (m): the mill axis sits at (−L, 0) in the vial frame.
    pub(crate) arm_radius: f64,
}

impl WallKinematics {
    /// The wall's kinematics at time `t` (s) for the resolved physics.
    #[inline]
    pub fn at(physics: &Model, t: f64) -> Self {
        let mill = &physics.mill;
        let omega = mill.omega(t);
        let omega_dot = mill.omega_dot(t);
        match physics.frame {
            Frame::Rotating => WallKinematics {
                frame: Frame::Rotating,
                centre: Vector2::zeros(),
                centre_vel: Vector2::zeros(),
                wall_spin: mill.wall_speed_relative(t),
                to_vial: 0.0,
                sin_to_vial: 0.0,
                cos_to_vial: 1.0,
                omega,
                omega_dot,
                arm_radius: mill.arm_radius,
            },
            Frame::Lab => {
                let theta = mill.arm_angle(t);
                let c = Vector2::new(theta.cos(), theta.sin()) * mill.arm_radius;
                let (s, co) = (-theta).sin_cos();
                WallKinematics {
                    frame: Frame::Lab,
                    centre: c,
                    centre_vel: perp(c) * omega,
                    wall_spin: mill.speed_ratio * omega,
                    to_vial: -theta,
                    sin_to_vial: s,
                    cos_to_vial: co,
                    omega,
                    omega_dot,
                    arm_radius: mill.arm_radius,
                }
            }
        }
    }

    /// An integration-frame point in the vial frame (m).
    #[inline]
    pub fn vial_point(&self, p: Vector2<f64>) -> Vector2<f64> {
        match self.frame {
            Frame::Rotating => p,
            Frame::Lab => turn(p - self.centre, self.sin_to_vial, self.cos_to_vial),
        }
    }

    /// Position (m) and velocity (m/s) in the vial frame.
    #[inline]
    pub fn to_vial_frame(&self, x: Vector2<f64>, v: Vector2<f64>) -> (Vector2<f64>, Vector2<f64>) {
        match self.frame {
            Frame::Rotating => (x, v),
            Frame::Lab => {
                // Velocity relative to the arm frame: subtract the frame's rigid rotation about
                // the mill axis, then turn the axes with the arm.
                let v_rel = v - perp(x) * self.omega;
                (
                    turn(x - self.centre, self.sin_to_vial, self.cos_to_vial),
                    turn(v_rel, self.sin_to_vial, self.cos_to_vial),
                )
            }
        }
    }

    /// A spin (rad/s) relative to the vial frame.
    #[inline]
    pub fn vial_spin(&self, spin: f64) -> f64 {
        match self.frame {
            Frame::Rotating => spin,
            Frame::Lab => spin - self.omega,
        }
    }

    /// Velocity of the vial's rigid motion at offset `rel` from its centre (m/s): the
    /// velocity of the medium (floor, air) the body effects act through.
    #[inline]
    pub fn medium_velocity(&self, rel: Vector2<f64>) -> Vector2<f64> {
        self.centre_vel + perp(rel) * self.wall_spin
    }

    /// Pseudo-acceleration (m/s²) on a body at `pos` moving at `vel` in the integration
    /// frame: in the rotating frame centrifugal Ω² s, Coriolis −2Ω ẑ × v and Euler
    /// −Ω̇ ẑ × s, with s the position relative to the mill axis; zero in the lab frame.
    #[inline]
    pub fn pseudo_acceleration(&self, pos: Vector2<f64>, vel: Vector2<f64>) -> Vector2<f64> {
        match self.frame {
            Frame::Rotating => {
                let s = pos + Vector2::new(self.arm_radius, 0.0);
                s * (self.omega * self.omega) - perp(vel) * (2.0 * self.omega) - perp(s) * self.omega_dot
            }
            Frame::Lab => Vector2::zeros(),
        }
    }
}
