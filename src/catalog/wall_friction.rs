//! A ball-wall friction coefficient of its own.

use super::{value, Effect, EffectInfo, EffectSpec, Search};
use crate::error::{invalid, Result};
use crate::params::Model;
use crate::laws::TangentialModel;

/// Ball-wall Coulomb friction different from ball-ball.
pub struct WallFriction;

impl Effect for WallFriction {
    fn info(&self) -> EffectInfo {
        EffectInfo {
            name: "wall_friction",
            description: "A ball-wall friction coefficient different from ball-ball (powder coating on the vial wall).",
            params: vec![super::p("friction", "-", 0.45, 0.0, 2.0, "ball-wall Coulomb friction coefficient")],
        }
    }

    fn apply(&self, spec: &EffectSpec, _model: &Model, physics: &mut Model) -> Result<()> {
        let mu = value(spec, "friction")?;
        match &mut physics.ball_wall.tangential {
            TangentialModel::KelvinCoulomb { friction, .. } => *friction = mu,
            TangentialModel::Frictionless => {
                return Err(invalid(
                    "wall_friction",
                    "frictionless ball-wall law",
                    "needs the Kelvin–Coulomb tangential law to set its friction",
                ));
            }
        }
        Ok(())
    }

    /// Null: the model's own μ (the wall then behaves as the balls).
    fn search(&self, model: &Model) -> Search {
        let (mu, _) = super::base_friction_and_damping(model);
        Search::effect("friction", Some(mu), 0.6 * mu, 0.05, 1.5, true)
    }

    fn book(&self) -> super::Book {
        super::Book::Laws
    }
}
