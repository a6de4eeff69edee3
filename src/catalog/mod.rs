//! The catalog of physical effects the paper's 2D model leaves out, as plug-in parts.
//!
//! An effect is named and parametrised in SI units ([`EffectSpec`]); a [`Model`] carries a
//! list of them, and [`resolve`] turns the model into the physics the step loop runs:
//! effects swap or add parts of the contact laws ([`crate::laws`]), add body forces
//! ([`crate::effects::BodyForce`]) or change the mill's kinematics. The step loop never
//! changes. Every effect is off unless added; [`catalog`] lists them with their
//! parameters, defaults and bounds.

use crate::error::{invalid, PmillError, Result};
use crate::laws::{NormalModel, TangentialModel};
pub use crate::params::EffectSpec;
use crate::params::Model;

/// One parameter of an effect.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamInfo {
    /// Name (e.g. `friction`).
    pub name: &'static str,
    /// SI unit ("-" for dimensionless).
    pub unit: &'static str,
    /// Default value.
    pub default: f64,
    /// Smallest valid value.
    pub lower: f64,
    /// Largest valid value.
    pub upper: f64,
    /// What it is.
    pub description: &'static str,
}

/// One effect of the catalog.
#[derive(Debug, Clone, PartialEq)]
pub struct EffectInfo {
    /// Name used in `Model::with_effect`.
    pub name: &'static str,
    /// The physics, in a sentence or two.
    pub description: &'static str,
    /// Its parameters.
    pub params: Vec<ParamInfo>,
}

fn p(
    name: &'static str,
    unit: &'static str,
    default: f64,
    lower: f64,
    upper: f64,
    description: &'static str,
) -> ParamInfo {
    ParamInfo {
        name,
        unit,
        default,
        lower,
        upper,
        description,
    }
}

/// How one effect of the catalog changes the physics. An effect lives in its own file in
/// this directory (its description, parameters, search range and what it does to the laws,
/// the body forces or the kinematics) and is registered by one line in `register!` below.
pub trait Effect: Sync {
    /// Name, description and parameters.
    fn info(&self) -> EffectInfo;

    /// Apply the effect with parameter values `spec` to `physics` (the model being
    /// resolved); `model` is the user's description, for checks across effects.
    fn apply(&self, spec: &EffectSpec, model: &Model, physics: &mut Model) -> Result<()>;

    /// How a diagnosis searches this effect on `model`: the fitted parameter, the value at
    /// which the effect does nothing, the screening probe and the search range.
    fn search(&self, model: &Model) -> Search;

    /// Where the energy it takes from the charge is booked (the energy audit of
    /// `tests/effects.rs` holds every effect to it).
    fn book(&self) -> Book;
}

/// Where an effect's dissipation goes in the run's energy ledger.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Book {
    /// It changes the normal or tangential law or the kinematics: their own books (normal
    /// and tangential dissipation, the wall's work); no book of its own.
    Laws,
    /// A rolling torque: `dissipated_rolling` (the rolling spring's energy at the parting
    /// included).
    Rolling,
    /// A cohesive force: `dissipated_cohesion`.
    Cohesion,
    /// A body force working against the motion relative to the medium: `dissipated_body`.
    Body,
    /// A body force at right angles to the motion relative to the medium (a lift): it does
    /// no work, and books nothing beyond rounding.
    Workless,
}

/// How a diagnosis searches one effect (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Search {
    /// The fitted parameter (the others keep their defaults).
    pub param: &'static str,
    /// Value at which the effect does nothing (`None`: no such value, e.g. Hertz).
    pub null: Option<f64>,
    /// Value of the screening run.
    pub probe: f64,
    /// Search range.
    pub lower: f64,
    /// Search range.
    pub upper: f64,
    /// Search on a logarithmic scale.
    pub log: bool,
    /// Whether the effect is a mis-set model parameter ("calibrate it") rather than missing
    /// physics ("add it").
    pub is_parameter: bool,
}

impl Search {
    fn effect(param: &'static str, null: Option<f64>, probe: f64, lower: f64, upper: f64, log: bool) -> Self {
        Search {
            param,
            null,
            probe,
            lower,
            upper,
            log,
            is_parameter: false,
        }
    }
}

/// The registry: every effect of the catalog, in listing order, one line each (`module =>
/// type`); each module also carries the source text the per-effect test check reads.
macro_rules! register {
    ($($module:ident => $effect:ident),* $(,)?) => {
        $(mod $module;)*
        static REGISTRY: &[&dyn Effect] = &[$(&$module::$effect),*];
        /// Source text of each effect's file, by name (for the check that each is tested).
        #[doc(hidden)]
        pub fn effect_sources() -> Vec<(&'static str, &'static str)> {
            vec![$((stringify!($module), include_str!(concat!(stringify!($module), ".rs")))),*]
        }
    };
}

register! {
    floor_friction => FloorFriction,
    rolling_resistance => RollingResistance,
    wall_friction => WallFriction,
    wall_damping => WallDamping,
    adhesion => Adhesion,
    viscous_drag => ViscousDrag,
    mill_speed_factor => MillSpeedFactor,
    hertz => Hertz,
}

/// The catalog: every effect with its parameters.
pub fn catalog() -> Vec<EffectInfo> {
    REGISTRY.iter().map(|e| e.info()).collect()
}

/// Where effect `name` books its dissipation (`None`: not in the catalog).
pub fn book_of(name: &str) -> Option<Book> {
    REGISTRY.iter().find(|e| e.info().name == name).map(|e| e.book())
}

fn effect(name: &str) -> Result<&'static dyn Effect> {
    REGISTRY
        .iter()
        .copied()
        .find(|e| e.info().name == name)
        .ok_or_else(|| PmillError::UnknownName {
            what: "effect".into(),
            name: name.into(),
            valid: catalog().iter().map(|e| e.name).collect::<Vec<_>>().join(", "),
        })
}

/// How a diagnosis searches effect `name` on `model` ([`Effect::search`]).
pub fn search(name: &str, model: &Model) -> Result<Search> {
    Ok(effect(name)?.search(model))
}

/// The ball-ball law's Coulomb friction and volume-law dashpot of `model` (NaN where the
/// law has none): the null values of the wall effects' searches.
fn base_friction_and_damping(model: &Model) -> (f64, f64) {
    let mu = match model.ball_ball.tangential {
        TangentialModel::KelvinCoulomb { friction, .. } => friction,
        TangentialModel::Frictionless => f64::NAN,
    };
    let c = match model.ball_ball.normal {
        NormalModel::VolumeKelvin { damping, .. } => damping,
        NormalModel::Hertz { .. } => f64::NAN,
    };
    (mu, c)
}

/// Parameter `k` of `spec`, which [`spec`] has filled in for every catalog parameter.
fn value(spec: &EffectSpec, k: &str) -> Result<f64> {
    spec.get(k).ok_or_else(|| {
        invalid(
            &format!("{}.{k}", spec.name),
            "missing",
            "every catalog parameter must be set",
        )
    })
}

/// Look up an effect by name.
pub fn info(name: &str) -> Result<EffectInfo> {
    catalog()
        .into_iter()
        .find(|e| e.name == name)
        .ok_or_else(|| PmillError::UnknownName {
            what: "effect".into(),
            name: name.into(),
            valid: catalog().iter().map(|e| e.name).collect::<Vec<_>>().join(", "),
        })
}

/// An effect with its defaults, overridden by `values` (name, value); unknown parameter
/// names and values outside the bounds are errors naming `effect.param`.
pub fn spec(name: &str, values: &[(&str, f64)]) -> Result<EffectSpec> {
    let e = info(name)?;
    for (k, _) in values {
        if !e.params.iter().any(|q| q.name == *k) {
            return Err(PmillError::UnknownName {
                what: format!("parameter of effect `{name}`"),
                name: (*k).to_string(),
                valid: e.params.iter().map(|q| q.name).collect::<Vec<_>>().join(", "),
            });
        }
    }
    let mut params = Vec::new();
    for q in &e.params {
        let v = values
            .iter()
            .find(|(k, _)| *k == q.name)
            .map(|(_, v)| *v)
            .unwrap_or(q.default);
        if !(v.is_finite() && v >= q.lower && v <= q.upper) {
            return Err(invalid(
                &format!("{name}.{}", q.name),
                v,
                &format!("must be in [{:e}, {:e}] {}", q.lower, q.upper, q.unit),
            ));
        }
        params.push((q.name.to_string(), v));
    }
    Ok(EffectSpec {
        name: name.to_string(),
        params,
    })
}

/// `model` with every effect applied to its laws, body forces and kinematics, and its effect
/// list emptied. Not validated: [`crate::physics::Physics::resolve`] is the one way to the
/// physics a run uses.
pub(crate) fn resolve(model: &Model) -> Result<Model> {
    let mut m = model.clone();
    m.effects.clear();
    for e in &model.effects {
        effect(&e.name)?.apply(e, model, &mut m)?;
    }
    Ok(m)
}
