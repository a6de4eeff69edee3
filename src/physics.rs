//! The physics a simulation runs: the user's description (a [`Model`]: the base parameters
//! plus named effects) resolved once, by the catalog, into contact laws, body forces and
//! mill kinematics, and validated as a whole.
//!
//! A [`Physics`] exists only through [`Physics::resolve`], so whatever holds one holds a
//! description that passed every check (its effects' parameters and the time step against
//! the resolved laws' shortest contact included). It dereferences to the resolved model,
//! whose effect list is empty: the step loop reads laws, body forces and kinematics from it
//! and never looks an effect up by name. Quantities that hang on the effects (the period of
//! a mill whose speed an effect changes, the stability limit of a Hertz effect's law) are
//! read here, never from the description.
//!
//! Module order: `params` (the description) ← `catalog` (effects applied to a model) ←
//! `physics` (resolution and validation) ← `sim`, `droptest`, `timestep`.

use std::ops::Deref;

use serde::{Deserialize, Serialize};

use crate::catalog;
use crate::error::Result;
use crate::params::{Frame, Model};

/// Standard gravity g₀ (m/s², exact by definition): the `g` of body expressions.
pub const GRAVITY: f64 = 9.80665;

/// A validated description and the physics it resolves to. Serialised as the two models in
/// turn (the checkpoint format stores both and checks them against each other on restore).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Physics {
    description: Model,
    resolved: Model,
}

impl Physics {
    /// Validate `description` (every parameter, each effect's parameters against the
    /// catalog, the time step against the resolved contacts) and resolve its effects. The
    /// error names the field, the value and the valid range.
    pub fn resolve(description: Model) -> Result<Physics> {
        description.validate_description()?;
        for e in &description.effects {
            let values: Vec<(&str, f64)> = e.params.iter().map(|(k, v)| (k.as_str(), *v)).collect();
            catalog::spec(&e.name, &values)?;
        }
        let resolved = catalog::resolve(&description)?;
        description.check_time_step(&resolved)?;
        Ok(Physics { description, resolved })
    }

    /// The user's description: base parameters and named effects, as given.
    pub fn description(&self) -> &Model {
        &self.description
    }

    /// The resolved model: every effect applied, no effect left by name.
    pub fn resolved(&self) -> &Model {
        &self.resolved
    }

    /// The largest time step the resolved contact laws accept (s): ten steps in the
    /// shortest contact at the reference impact speed (a Hertz effect's law, not the base
    /// law's). The description's `dt` was checked against it.
    pub fn max_time_step(&self) -> f64 {
        self.resolved.max_time_step()
    }

    /// One vial revolution in the rotating frame at the speed the mill runs at (s; a
    /// `mill_speed_factor` effect included).
    pub fn revolution_period(&self) -> f64 {
        self.resolved.mill.revolution_period()
    }

    /// The same physics integrated in the vial (rotating) frame: for free-flight
    /// accelerations, whose answer is in the vial frame whatever the run's frame.
    pub fn in_vial_frame(mut self) -> Physics {
        self.resolved.frame = Frame::Rotating;
        self
    }
}

impl Deref for Physics {
    type Target = Model;

    fn deref(&self) -> &Model {
        &self.resolved
    }
}

/// The parts of the model's API that need the catalog live here, so that the catalog
/// depends on the model and never the reverse.
impl Model {
    /// This model with effect `name` added (replacing an effect of the same name), its
    /// parameters at their catalog defaults overridden by `values`.
    pub fn with_effect(&self, name: &str, values: &[(&str, f64)]) -> Result<Model> {
        let spec = catalog::spec(name, values)?;
        let mut m = self.clone();
        m.effects.retain(|e| e.name != name);
        m.effects.push(spec);
        m.validate()?;
        Ok(m)
    }

    /// Check every parameter, the effects' included, and the time step against the
    /// contacts of the physics the effects resolve to ([`Physics::resolve`]); the error
    /// names the field, the value and the valid range.
    pub fn validate(&self) -> Result<()> {
        Physics::resolve(self.clone()).map(|_| ())
    }

    /// Validate and resolve this description ([`Physics::resolve`]).
    pub fn physics(&self) -> Result<Physics> {
        Physics::resolve(self.clone())
    }
}
