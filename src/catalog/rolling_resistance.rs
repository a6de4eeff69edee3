//! Rolling resistance at every contact (EPSD2).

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
            description: "Rolling resistance at every contact (EPSD2 type, as LIGGGHTS): a torque opposing the relative rotation of the two bodies, built up by a rolling spring k_r = 2.25 μ_r² R² k_n and capped at μ_r R F_n.",
            params: vec![super::p("coefficient", "-", 0.02, 0.0, 0.5, "rolling-resistance coefficient μ_r")],
        }
    }

    fn apply(&self, spec: &EffectSpec, _model: &Model, physics: &mut Model) -> Result<()> {
        let mu = value(spec, "coefficient")?;
        physics.ball_ball.rolling = RollingModel::Epsd2 { coefficient: mu };
        physics.ball_wall.rolling = RollingModel::Epsd2 { coefficient: mu };
        Ok(())
    }

    fn search(&self, _model: &Model) -> Search {
        Search::effect("coefficient", Some(0.0), 0.05, 0.0, 0.2, false)
    }

    fn book(&self) -> super::Book {
        super::Book::Rolling
    }
}
