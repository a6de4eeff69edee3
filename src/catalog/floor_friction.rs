//! Ball-floor friction under gravity.

use super::{value, Effect, EffectInfo, EffectSpec, Search};
use crate::error::Result;
use crate::params::Model;
use crate::effects::BodyForce;

/// Ball-floor friction (a body force).
pub struct FloorFriction;

impl Effect for FloorFriction {
    fn info(&self) -> EffectInfo {
        EffectInfo {
            name: "floor_friction",
            description: "Ball-floor friction under gravity: the vial axis is vertical, so gravity presses each ball on the vial floor, which turns with the vial. A Coulomb force −μ_f m g (v − v_floor)/|v − v_floor| in the plane (regularised below 1 mm/s of slip).",
            params: vec![
                super::p("friction", "-", 0.1, 0.0, 2.0, "ball-floor friction coefficient μ_f"),
                // g here is the real gravity: the vial axis is vertical, so the floor carries
                // each ball's weight m g and the Coulomb force is μ_f m g. Its default stays
                // 9.81 m/s², not the standard gravity `crate::physics::GRAVITY`
                // (9.80665 m/s²): the golden runs (tests/golden.rs, the `effects` case) use
                // this default, and changing it changes their digests.
                super::p("gravity", "m/s^2", 9.81, 0.0, 100.0, "gravitational acceleration g along the vial axis"),
            ],
        }
    }

    fn apply(&self, spec: &EffectSpec, _model: &Model, physics: &mut Model) -> Result<()> {
        physics.body_forces.push(BodyForce::FloorFriction {
            friction: value(spec, "friction")?,
            gravity: value(spec, "gravity")?,
        });
        Ok(())
    }

    fn search(&self, _model: &Model) -> Search {
        Search::effect("friction", Some(0.0), 0.6, 0.0, 2.0, false)
    }

    fn book(&self) -> super::Book {
        super::Book::Body
    }
}
