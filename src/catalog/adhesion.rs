//! Powder adhesion on unloading.

use super::{value, Effect, EffectInfo, EffectSpec, Search};
use crate::error::Result;
use crate::params::Model;
use crate::laws::CohesionModel;

/// Powder adhesion (a cohesion part of both contact laws).
pub struct Adhesion;

impl Effect for Adhesion {
    fn info(&self) -> EffectInfo {
        EffectInfo {
            name: "adhesion",
            description: "Powder adhesion: while the surfaces separate, the powder bridge pulls with k_a·δa (δa the contact area), which dissipates ∫k_a δa dδ per contact; it makes the rebound weaker at low impact speed.",
            params: vec![super::p("strength", "Pa", 5e7, 0.0, 1e10, "adhesive stress k_a on the contact area")],
        }
    }

    fn apply(&self, spec: &EffectSpec, _model: &Model, physics: &mut Model) -> Result<()> {
        let k = value(spec, "strength")?;
        physics.ball_ball.cohesion = CohesionModel::Adhesion { strength: k };
        physics.ball_wall.cohesion = CohesionModel::Adhesion { strength: k };
        Ok(())
    }

    fn search(&self, _model: &Model) -> Search {
        Search::effect("strength", Some(0.0), 1.5e7, 0.0, 8e7, false)
    }

    fn book(&self) -> super::Book {
        super::Book::Cohesion
    }
}
