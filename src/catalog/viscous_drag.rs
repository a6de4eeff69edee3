//! Linear drag against the air turning with the vial.

use super::{value, Effect, EffectInfo, EffectSpec, Search};
use crate::error::Result;
use crate::params::Model;
use crate::effects::BodyForce;

/// Viscous drag (a body force).
pub struct ViscousDrag;

impl Effect for ViscousDrag {
    fn info(&self) -> EffectInfo {
        EffectInfo {
            name: "viscous_drag",
            description: "Linear drag against the air, which turns with the vial: F = −c (v − v_vial).",
            params: vec![super::p("coefficient", "N s/m", 0.01, 0.0, 10.0, "drag coefficient c")],
        }
    }

    fn apply(&self, spec: &EffectSpec, _model: &Model, physics: &mut Model) -> Result<()> {
        physics.body_forces.push(BodyForce::ViscousDrag {
            coefficient: value(spec, "coefficient")?,
        });
        Ok(())
    }

    fn search(&self, _model: &Model) -> Search {
        Search::effect("coefficient", Some(0.0), 0.05, 0.0, 0.3, false)
    }

    fn book(&self) -> super::Book {
        super::Book::Body
    }
}
