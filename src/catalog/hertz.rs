//! The Hertz normal law in place of the volume law.

use super::{value, Effect, EffectInfo, EffectSpec, Search};
use crate::error::Result;
use crate::params::Model;
use crate::laws::NormalModel;

/// Hertz normal law with a viscoelastic dashpot (both contact laws).
pub struct Hertz;

impl Effect for Hertz {
    fn info(&self) -> EffectInfo {
        EffectInfo {
            name: "hertz",
            description: "Hertz normal law instead of the volume law, as LIGGGHTS and Yade: F_n = 4/3 E* √(R* δ) δ plus a viscoelastic dashpot 2√(5/6) β √(S_n m*) v_n chosen for a restitution e (β = ln e / √(ln² e + π²), S_n = 2 E* √(R* δ)); the dashpot acts both ways, so the rebound is e at every speed. The default E* gives the paper's 62.5 µs contact at 2 m/s without damping (longer with it).",
            params: vec![
                super::p("modulus", "Pa", 3.36e10, 1e7, 1e13, "effective Young's modulus E*"),
                super::p("restitution", "-", 0.5, 0.01, 1.0, "coefficient of restitution of the dashpot"),
            ],
        }
    }

    fn apply(&self, spec: &EffectSpec, _model: &Model, physics: &mut Model) -> Result<()> {
        let law = NormalModel::Hertz {
            modulus: value(spec, "modulus")?,
            restitution: value(spec, "restitution")?,
        };
        physics.ball_ball.normal = law;
        physics.ball_wall.normal = law;
        Ok(())
    }

    /// No null value: the law is swapped, not switched off.
    fn search(&self, _model: &Model) -> Search {
        Search::effect("modulus", None, 3.36e10, 8e9, 1.5e11, true)
    }

    fn book(&self) -> super::Book {
        super::Book::Laws
    }
}
