//! A ball-wall normal dashpot of its own.

use super::{value, Effect, EffectInfo, EffectSpec, Search};
use crate::error::{invalid, Result};
use crate::params::Model;
use crate::laws::NormalModel;

/// Ball-wall dashpot Ĉn different from ball-ball.
pub struct WallDamping;

impl Effect for WallDamping {
    fn info(&self) -> EffectInfo {
        EffectInfo {
            name: "wall_damping",
            description: "A ball-wall normal dashpot different from ball-ball (thicker powder on the wall, the paper's own sensitivity case: 1800e6 gives e = 0.3).",
            params: vec![super::p("normal_damping", "N s m^-3", 1800e6, 0.0, 1e11, "ball-wall dashpot coefficient Ĉn")],
        }
    }

    fn apply(&self, spec: &EffectSpec, model: &Model, physics: &mut Model) -> Result<()> {
        let c = value(spec, "normal_damping")?;
        if model.effects.iter().any(|x| x.name == "hertz") {
            return Err(invalid(
                "wall_damping",
                "with hertz",
                "sets the volume law's dashpot Ĉn; with the hertz effect set hertz.restitution instead",
            ));
        }
        if let NormalModel::VolumeKelvin { damping, .. } = &mut physics.ball_wall.normal {
            *damping = c;
        }
        Ok(())
    }

    /// Null: the model's own Ĉn.
    fn search(&self, model: &Model) -> Search {
        let (_, c) = super::base_friction_and_damping(model);
        Search::effect("normal_damping", Some(c), 2.0 * c, c / 5.0, c * 10.0, true)
    }

    fn book(&self) -> super::Book {
        super::Book::Laws
    }
}
