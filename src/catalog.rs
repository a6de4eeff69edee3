//! The catalog of physical effects the paper's 2D model leaves out, as plug-in parts.
//!
//! An effect is named and parametrised in SI units ([`EffectSpec`]); a [`Model`] carries a
//! list of them, and [`resolve`] turns the model into the physics the step loop runs:
//! effects swap or add parts of the contact laws ([`crate::laws`]), add body forces
//! ([`crate::effects::BodyForce`]) or change the mill's kinematics. The step loop never
//! changes. Every effect is off unless added; [`catalog`] lists them with their
//! parameters, defaults and bounds.

use crate::effects::BodyForce;
use crate::error::{invalid, PmillError, Result};
use crate::laws::{CohesionModel, NormalModel, RollingModel, TangentialModel};
use crate::params::Model;
use serde::{Deserialize, Serialize};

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

/// An effect added to a model: its catalog name and parameter values (SI).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectSpec {
    /// Catalog name.
    pub name: String,
    /// Parameter values by name, in the catalog's order.
    pub params: Vec<(String, f64)>,
}

impl EffectSpec {
    /// Value of parameter `name`.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.params.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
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

/// The catalog: every effect with its parameters.
pub fn catalog() -> Vec<EffectInfo> {
    vec![
        EffectInfo {
            name: "floor_friction",
            description: "Ball-floor friction under gravity: the vial axis is vertical, so gravity presses each ball on the vial floor, which turns with the vial. A Coulomb force −μ_f m g (v − v_floor)/|v − v_floor| in the plane (regularised below 1 mm/s of slip).",
            params: vec![
                p("friction", "-", 0.1, 0.0, 2.0, "ball-floor friction coefficient μ_f"),
                p("gravity", "m/s^2", 9.81, 0.0, 100.0, "gravitational acceleration g along the vial axis"),
            ],
        },
        EffectInfo {
            name: "rolling_resistance",
            description: "Rolling resistance at every contact (EPSD2 type, as LIGGGHTS): a torque opposing the relative rotation of the two bodies, built up by a rolling spring k_r = 2.25 μ_r² R² k_n and capped at μ_r R F_n.",
            params: vec![p("coefficient", "-", 0.02, 0.0, 0.5, "rolling-resistance coefficient μ_r")],
        },
        EffectInfo {
            name: "wall_friction",
            description: "A ball-wall friction coefficient different from ball-ball (powder coating on the vial wall).",
            params: vec![p("friction", "-", 0.45, 0.0, 2.0, "ball-wall Coulomb friction coefficient")],
        },
        EffectInfo {
            name: "wall_damping",
            description: "A ball-wall normal dashpot different from ball-ball (thicker powder on the wall, the paper's own sensitivity case: 1800e6 gives e = 0.3).",
            params: vec![p("normal_damping", "N s m^-3", 1800e6, 0.0, 1e11, "ball-wall dashpot coefficient Ĉn")],
        },
        EffectInfo {
            name: "adhesion",
            description: "Powder adhesion: while the surfaces separate, the powder bridge pulls with k_a·δa (δa the contact area), which dissipates ∫k_a δa dδ per contact; it makes the rebound weaker at low impact speed.",
            params: vec![p("strength", "Pa", 5e7, 0.0, 1e10, "adhesive stress k_a on the contact area")],
        },
        EffectInfo {
            name: "viscous_drag",
            description: "Linear drag against the air, which turns with the vial: F = −c (v − v_vial).",
            params: vec![p("coefficient", "N s/m", 0.01, 0.0, 10.0, "drag coefficient c")],
        },
        EffectInfo {
            name: "mill_speed_factor",
            description: "The mill turns below its nominal speed under load: the arm (and with it the vial) turns at s·Ω.",
            params: vec![p("factor", "-", 0.95, 0.1, 1.5, "ratio s of actual to nominal arm speed")],
        },
        EffectInfo {
            name: "hertz",
            description: "Hertz normal law instead of the volume law, as LIGGGHTS and Yade: F_n = 4/3 E* √(R* δ) δ plus a viscoelastic dashpot 2√(5/6) β √(S_n m*) v_n chosen for a restitution e (β = ln e / √(ln² e + π²), S_n = 2 E* √(R* δ)); the dashpot acts both ways, so the rebound is e at every speed. The default E* gives the paper's 62.5 µs contact at 2 m/s without damping (longer with it).",
            params: vec![
                p("modulus", "Pa", 3.36e10, 1e7, 1e13, "effective Young's modulus E*"),
                p("restitution", "-", 0.5, 0.01, 1.0, "coefficient of restitution of the dashpot"),
            ],
        },
    ]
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

/// The physics the step loop runs: the model with every effect applied to its laws, body
/// forces and kinematics.
pub fn resolve(model: &Model) -> Result<Model> {
    let mut m = model.clone();
    m.effects.clear();
    for e in &model.effects {
        let v = |k: &str| {
            e.get(k).ok_or_else(|| {
                invalid(
                    &format!("{}.{k}", e.name),
                    "missing",
                    "every catalog parameter must be set",
                )
            })
        };
        match e.name.as_str() {
            "floor_friction" => m.body_forces.push(BodyForce::FloorFriction {
                friction: v("friction")?,
                gravity: v("gravity")?,
            }),
            "rolling_resistance" => {
                let mu = v("coefficient")?;
                m.ball_ball.rolling = RollingModel::Epsd2 { coefficient: mu };
                m.ball_wall.rolling = RollingModel::Epsd2 { coefficient: mu };
            }
            "wall_friction" => {
                let mu = v("friction")?;
                match &mut m.ball_wall.tangential {
                    TangentialModel::KelvinCoulomb { friction, .. } => *friction = mu,
                    TangentialModel::Frictionless => {
                        return Err(invalid(
                            "wall_friction",
                            "frictionless ball-wall law",
                            "needs the Kelvin–Coulomb tangential law to set its friction",
                        ));
                    }
                }
            }
            "wall_damping" => {
                let c = v("normal_damping")?;
                if model.effects.iter().any(|x| x.name == "hertz") {
                    return Err(invalid(
                        "wall_damping",
                        "with hertz",
                        "sets the volume law's dashpot Ĉn; with the hertz effect set hertz.restitution instead",
                    ));
                }
                if let NormalModel::VolumeKelvin { damping, .. } = &mut m.ball_wall.normal {
                    *damping = c;
                }
            }
            "adhesion" => {
                let k = v("strength")?;
                m.ball_ball.cohesion = CohesionModel::Adhesion { strength: k };
                m.ball_wall.cohesion = CohesionModel::Adhesion { strength: k };
            }
            "viscous_drag" => m.body_forces.push(BodyForce::ViscousDrag {
                coefficient: v("coefficient")?,
            }),
            "mill_speed_factor" => m.mill.speed_factor *= v("factor")?,
            "hertz" => {
                let law = NormalModel::Hertz {
                    modulus: v("modulus")?,
                    restitution: v("restitution")?,
                };
                m.ball_ball.normal = law;
                m.ball_wall.normal = law;
            }
            other => return Err(info(other).err().unwrap()),
        }
    }
    Ok(m)
}
