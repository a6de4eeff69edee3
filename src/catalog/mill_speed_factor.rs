//! The mill turning below its nominal speed under load.

use super::{value, Effect, EffectInfo, EffectSpec, Search};
use crate::error::Result;
use crate::params::Model;

/// Actual arm speed s·Ω (a kinematic change; a mis-set parameter rather than physics).
pub struct MillSpeedFactor;

impl Effect for MillSpeedFactor {
    fn info(&self) -> EffectInfo {
        EffectInfo {
            name: "mill_speed_factor",
            description: "The mill turns below its nominal speed under load: the arm (and with it the vial) turns at s·Ω.",
            params: vec![super::p("factor", "-", 0.95, 0.1, 1.5, "ratio s of actual to nominal arm speed")],
        }
    }

    fn apply(&self, spec: &EffectSpec, _model: &Model, physics: &mut Model) -> Result<()> {
        physics.mill.speed_factor *= value(spec, "factor")?;
        Ok(())
    }

    /// A mill that turns slower than its nominal speed is a speed that was mis-set.
    fn search(&self, _model: &Model) -> Search {
        Search {
            is_parameter: true,
            ..Search::effect("factor", Some(1.0), 0.93, 0.7, 1.15, false)
        }
    }

    fn book(&self) -> super::Book {
        super::Book::Laws
    }
}
