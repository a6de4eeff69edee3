//! Rolling resistance at every contact (a constant directional torque).

use super::{value, Effect, EffectInfo, EffectSpec, Search};
use crate::error::Result;
use crate::params::Model;
use crate::laws::RollingModel;

/// Rolling resistance (a rolling part of both contact laws).
pub struct RollingResistance;

impl Effect for RollingResistance {
    fn info(&self) -> EffectInfo {
        EffectInfo {
            name: "rolling_resistance",
            description: "Rolling resistance at every contact (constant directional torque, type A of Ai et al. 2011, EDEM's CDT): a torque μ_r R F_n opposing the relative rotation of the two bodies, R the ball radius, that brings the relative rotation to rest without reversing it.",
            params: vec![super::p("coefficient", "-", 0.02, 0.0, 0.5, "rolling-resistance coefficient μ_r")],
        }
    }

    fn apply(&self, spec: &EffectSpec, _model: &Model, physics: &mut Model) -> Result<()> {
        let mu = value(spec, "coefficient")?;
        physics.ball_ball.rolling = RollingModel::ConstantTorque { coefficient: mu };
        physics.ball_wall.rolling = RollingModel::ConstantTorque { coefficient: mu };
        Ok(())
    }

    fn search(&self, _model: &Model) -> Search {
        Search::effect("coefficient", Some(0.0), 0.05, 0.0, 0.2, false)
    }

    fn book(&self) -> super::Book {
        super::Book::Rolling
    }
}
