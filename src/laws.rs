//! Contact laws, composed from separate parts in the manner of LIGGGHTS' granular pair
//! styles: a [`NormalModel`], a [`TangentialModel`], a [`RollingModel`] and a
//! [`CohesionModel`], each owning its parameters, its history slot in [`ContactState`]
//! and its energy bookkeeping. A [`ContactLaw`] calls them in a fixed order
//! (normal → cohesion → tangential → rolling). Each slot is an enum dispatched by `match`:
//! monomorphic, no virtual call in the inner loop. New physical effects are new enum
//! variants; the step loop (`sim.rs`) never changes.
//!
//! Sign conventions (the paper's): the normal `n` points from ball i to ball j (or from the
//! vial centre through the ball for a wall contact); the tangent `t = ẑ × n`. The approach
//! speed `v_n > 0` while the surfaces close. The normal force `f_n` is the magnitude of the
//! repulsion (force on ball i is `-f_n n + f_t t`); `f_t` is the tangential force on ball i
//! along `t`. Torques on i and j from `f_t` are both `R f_t` about +z.

use crate::dissipation::Dissipation;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Shape of the overlap region: decides the "simple geometric functions of the degree of
/// overlap" of the modified Kelvin law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum OverlapShape {
    /// A ball pressed into a flat (or large-radius) surface: a spherical cap of height δ.
    Cap,
    /// Two equal balls: a symmetric lens made of two caps of height δ/2.
    Lens,
}

impl OverlapShape {
    /// Overlap volume δvol (m³) for overlap δ (m) and ball radius `r` (m).
    #[inline]
    pub fn volume(self, delta: f64, r: f64) -> f64 {
        match self {
            OverlapShape::Cap => PI * delta * delta * (3.0 * r - delta) / 3.0,
            OverlapShape::Lens => {
                let h = 0.5 * delta;
                2.0 * PI * h * h * (3.0 * r - h) / 3.0
            }
        }
    }

    /// Contact area δa (m²): the area of the circle where the undeformed surfaces intersect.
    #[inline]
    pub fn area(self, delta: f64, r: f64) -> f64 {
        match self {
            OverlapShape::Cap => PI * (2.0 * r * delta - delta * delta),
            OverlapShape::Lens => PI * (r * delta - 0.25 * delta * delta),
        }
    }

    /// ∫₀^δ δvol(s) ds (m⁴): the elastic energy of the volume spring is K̂n times this.
    #[inline]
    pub fn volume_integral(self, delta: f64, r: f64) -> f64 {
        let d3 = delta * delta * delta;
        match self {
            OverlapShape::Cap => PI * (r * d3 - 0.25 * d3 * delta) / 3.0,
            OverlapShape::Lens => PI * (r * d3 - 0.125 * d3 * delta) / 6.0,
        }
    }

    /// Effective radius of curvature of the contact (m), for Hertz-type laws.
    #[inline]
    pub fn effective_radius(self, r: f64) -> f64 {
        match self {
            OverlapShape::Cap => r,
            OverlapShape::Lens => 0.5 * r,
        }
    }
}

/// Geometry and kinematics of one contact at one step, as the law sees it.
#[derive(Debug, Clone, Copy)]
pub struct ContactKinematics {
    /// Overlap δ (m), > 0.
    pub overlap: f64,
    /// Approach speed v_n = v_rel · n (m/s), positive while closing.
    pub v_n: f64,
    /// Tangential slip speed v_t = v_rel · t (m/s) at the contact point.
    pub v_t: f64,
    /// Relative rotation rate ω_i − ω_j (rad/s); for the wall ω_j is the wall's angular
    /// velocity. Used only by rolling resistance.
    pub rolling_rate: f64,
    /// Ball radius R (m).
    pub radius: f64,
    /// Overlap shape (cap for the wall, lens between balls).
    pub shape: OverlapShape,
    /// Effective mass of the pair m* (kg): m for the wall, m/2 between equal balls.
    pub eff_mass: f64,
    /// exp(−K_t dt / C_t) of the contact's tangential law (see
    /// [`TangentialModel::relaxation`]), computed once per simulation.
    pub relax: f64,
}

/// History of a contact that persists from step to step (the "contact map" payload).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ContactState {
    /// Tangential spring displacement ξ (m) along t.
    pub xi: f64,
    /// Rolling-resistance torque carried by the rolling spring (N m), on ball i.
    pub roll: f64,
    /// Rolling-spring stiffness k_r at the last step (N m/rad); k_r follows the overlap, so
    /// the spring's energy ½ M²/k_r is booked with the stiffness it had.
    pub roll_stiffness: f64,
    /// Whether the Coulomb slider slid at the last step.
    pub sliding: bool,
}

/// What a law returns for one contact at one step: forces and the energy booked this step.
#[derive(Debug, Clone, Copy, Default)]
pub struct ContactResponse {
    /// Normal force magnitude (N) along −n on ball i (repulsive positive; may be negative
    /// only when a cohesion model pulls).
    pub f_n: f64,
    /// Normal force without the cohesive part (N): the paper's F_n, used for friction and
    /// for the recorded peak force.
    pub f_n_contact: f64,
    /// Tangential force on ball i along t (N).
    pub f_t: f64,
    /// Extra torque on ball i about +z (N m), from rolling resistance; ball j gets the
    /// same torque for ball-ball contacts (rolling resistance opposes ω_i + ω_j … see model).
    pub torque_i: f64,
    /// Extra torque on ball j about +z (N m).
    pub torque_j: f64,
    /// Energy dissipated this step, by channel (J): normal dashpot, tangential dashpot
    /// (while sticking), Coulomb slider (while sliding), rolling-resistance part, cohesion
    /// part, contact expressions (see `expr`).
    pub dissipation: Dissipation,
}

/// The normal part of a contact law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum NormalModel {
    /// The paper's modified Kelvin law (Eqn 1): F_n = K̂n δvol + Ĉn v_n δa while approaching,
    /// K̂n δvol while separating, F_n ≥ 0.
    VolumeKelvin {
        /// K̂n, spring coefficient on overlap volume (N m⁻³).
        stiffness: f64,
        /// Ĉn, dashpot coefficient on overlap area (N s m⁻³).
        damping: f64,
    },
    /// Hertz, as LIGGGHTS' `hertz` and Yade: F_n = 4/3 E* √(R* δ) δ − γ_n v_n with the
    /// viscoelastic dashpot γ_n = −2 √(5/6) β √(S_n m*), S_n = 2 E* √(R* δ),
    /// β = ln e / √(ln² e + π²); the dashpot acts both ways (it may pull at the end of the
    /// rebound, as LIGGGHTS without `limitForce`), so the rebound is exactly e.
    Hertz {
        /// Effective Young's modulus E* (Pa).
        modulus: f64,
        /// Coefficient of restitution e the dashpot is set for (–).
        restitution: f64,
    },
}

/// β of the Hertz dashpot for a restitution e. Not inlined: inlined, the optimiser hoists
/// the logarithm out of the step's contact loops and evaluates it every step whatever the
/// normal model.
#[inline(never)]
fn hertz_beta(e: f64) -> f64 {
    if e >= 1.0 {
        0.0
    } else {
        let l = e.ln();
        l / (l * l + PI * PI).sqrt()
    }
}

impl NormalModel {
    /// Elastic energy stored at overlap δ (J).
    #[inline]
    pub fn stored_energy(&self, delta: f64, r: f64, shape: OverlapShape) -> f64 {
        match *self {
            NormalModel::VolumeKelvin { stiffness, .. } => stiffness * shape.volume_integral(delta, r),
            NormalModel::Hertz { modulus, .. } => {
                let rs = shape.effective_radius(r);
                8.0 / 15.0 * modulus * rs.sqrt() * delta.powf(2.5)
            }
        }
    }

    /// Normal force (N; ≥ 0 for the volume law, may pull at the end of a Hertz rebound) and
    /// the dashpot power (W, ≥ 0) at this overlap and approach speed.
    #[inline]
    pub fn force(&self, k: &ContactKinematics) -> (f64, f64) {
        match *self {
            NormalModel::VolumeKelvin { stiffness, damping } => {
                let spring = stiffness * k.shape.volume(k.overlap, k.radius);
                if k.v_n > 0.0 {
                    // Dashpot only while approaching: the plastic work on trapped powder.
                    let c = damping * k.shape.area(k.overlap, k.radius);
                    (spring + c * k.v_n, c * k.v_n * k.v_n)
                } else {
                    (spring, 0.0)
                }
            }
            NormalModel::Hertz { modulus, restitution } => {
                let rs = k.shape.effective_radius(k.radius);
                let root = (rs * k.overlap).sqrt();
                let spring = 4.0 / 3.0 * modulus * root * k.overlap;
                let s_n = 2.0 * modulus * root;
                let gamma = -2.0 * (5.0f64 / 6.0).sqrt() * hertz_beta(restitution) * (s_n * k.eff_mass).sqrt();
                // As LIGGGHTS' default (no `limitForce`): the dashpot acts both ways and may
                // pull at the end of the rebound; that is what makes e exactly the set value.
                (spring + gamma * k.v_n, gamma * k.v_n * k.v_n)
            }
        }
    }

    /// Tangent stiffness dF/dδ (N/m) and damping coefficient dF/dv_n (N s/m) at overlap δ,
    /// used to choose and check the time step.
    pub fn linearised(&self, delta: f64, r: f64, shape: OverlapShape) -> (f64, f64) {
        match *self {
            NormalModel::VolumeKelvin { stiffness, damping } => {
                // d(δvol)/dδ equals the contact area for both shapes (to leading order the
                // slice of the overlap region at depth δ).
                let dv = match shape {
                    OverlapShape::Cap => PI * (2.0 * r * delta - delta * delta),
                    OverlapShape::Lens => PI * (r * delta - 0.25 * delta * delta),
                };
                (stiffness * dv, damping * shape.area(delta, r))
            }
            NormalModel::Hertz { modulus, .. } => {
                let rs = shape.effective_radius(r);
                (2.0 * modulus * (rs * delta).sqrt(), 0.0)
            }
        }
    }
}

/// The tangential part of a contact law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum TangentialModel {
    /// No tangential force (frictionless contact).
    Frictionless,
    /// The paper's Kelvin couple (spring K_t, dashpot C_t) in series with a Coulomb slider μ.
    /// The Kelvin element's extension ξ is contact history. While |K_t ξ + C_t v_t| ≤ μ F_n
    /// the contact sticks (ξ follows the relative motion); beyond, it slides with
    /// |F_t| = μ F_n and the Kelvin element relaxes toward the slip limit K_t ξ = ±μ F_n.
    KelvinCoulomb {
        /// K_t (N/m).
        stiffness: f64,
        /// C_t (N s/m).
        damping: f64,
        /// Coulomb friction coefficient μ (–).
        friction: f64,
    },
}

impl TangentialModel {
    /// Elastic energy in the tangential spring (J).
    #[inline]
    pub fn stored_energy(&self, state: &ContactState) -> f64 {
        match *self {
            TangentialModel::Frictionless => 0.0,
            TangentialModel::KelvinCoulomb { stiffness, .. } => 0.5 * stiffness * state.xi * state.xi,
        }
    }

    /// Update the spring and return the tangential force on ball i along t (N), with the
    /// energy booked this step split into (dashpot, slider) (J).
    ///
    /// Booking (MODEL.md): dissipated = −F_t v_t dt − Δ(½ K_t ξ²), i.e. the work the force
    /// takes out of the relative motion minus what the spring keeps. While sticking it is the
    /// dashpot's; while sliding the slider takes μ F_n × (its slip) and the dashpot the rest.
    /// Booking the slider as μ F_n |v_t| dt would count spring energy loaded during sliding
    /// (and handed back later) as lost.
    #[inline]
    pub fn force(&self, k: &ContactKinematics, f_n: f64, state: &mut ContactState, dt: f64) -> (f64, f64, f64) {
        match *self {
            TangentialModel::Frictionless => (0.0, 0.0, 0.0),
            TangentialModel::KelvinCoulomb {
                stiffness,
                damping,
                friction,
            } => {
                let xi_old = state.xi;
                let xi_trial = xi_old + k.v_t * dt;
                let trial = -(stiffness * xi_trial + damping * k.v_t);
                let limit = friction * f_n.max(0.0);
                let (f_t, xi) = if trial.abs() <= limit {
                    state.sliding = false;
                    (trial, xi_trial)
                } else {
                    // The slider slips and the chain carries the friction force F: the Kelvin
                    // element obeys K ξ + C ξ̇ = F and relaxes toward F/K with time constant
                    // C/K (27 µs for the paper's values), integrated exactly over the step.
                    // Jumping the spring to F/K instead (LIGGGHTS' `shear = -Ft/kt`) would
                    // load it with energy no relative motion supplied while the dashpot carried
                    // the force.
                    state.sliding = true;
                    let chain = limit * (-trial).signum();
                    let target = chain / stiffness;
                    let xi = target + (xi_old - target) * k.relax;
                    (-chain, xi)
                };
                state.xi = xi;
                let e = -f_t * k.v_t * dt - 0.5 * stiffness * (xi * xi - xi_old * xi_old);
                if state.sliding {
                    // The slider takes F × slip, the dashpot the rest of the step's loss.
                    let slider = (-f_t) * (k.v_t * dt - (xi - xi_old));
                    (f_t, e - slider, slider)
                } else {
                    (f_t, e, 0.0)
                }
            }
        }
    }

    /// Decay factor exp(−K_t dt / C_t) of the Kelvin element over one step (0 without a
    /// dashpot, 1 when frictionless).
    pub fn relaxation(&self, dt: f64) -> f64 {
        match *self {
            TangentialModel::Frictionless => 1.0,
            TangentialModel::KelvinCoulomb { stiffness, damping, .. } => {
                if damping > 0.0 {
                    (-stiffness * dt / damping).exp()
                } else {
                    0.0
                }
            }
        }
    }

    /// Friction coefficient μ (0 when frictionless).
    pub fn friction(&self) -> f64 {
        match *self {
            TangentialModel::Frictionless => 0.0,
            TangentialModel::KelvinCoulomb { friction, .. } => friction,
        }
    }
}

/// The rolling-resistance part of a contact law (none in the paper's model).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RollingModel {
    /// No rolling resistance (the paper).
    None,
    /// EPSD2 (LIGGGHTS `rolling_friction epsd2`): a rolling spring k_r = 2.25 μ_r² R*² k_n
    /// loaded by the relative rotation, its torque capped at μ_r R* F_n (then it slides).
    Epsd2 {
        /// Rolling-resistance coefficient μ_r (–).
        coefficient: f64,
    },
    /// Constant directional torque (Zhou et al. 1999; type A of Ai et al. 2011; EDEM's
    /// "CDT"): a torque μ_r R F_n against the relative rotation ω_i − ω_j, R the ball's
    /// lever arm to the contact point (its radius, at the wall and between balls). Near
    /// zero relative rotation it is capped at ½ I* |ω_i − ω_j| / dt (I* = 2/5 m* R², the
    /// pair's effective inertia), so that it brings the rotation to rest without turning it
    /// back: a torque that reversed the rotation within one step would chatter.
    ConstantTorque {
        /// Rolling-resistance coefficient μ_r (–).
        coefficient: f64,
    },
}

/// The cohesion part of a contact law (none in the paper's model).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum CohesionModel {
    /// No cohesion (the paper).
    None,
    /// Powder adhesion: while the surfaces separate, a pull k_a·δa on the contact area. It
    /// acts on unloading only, so it dissipates ∫ k_a δa dδ per contact.
    Adhesion {
        /// Adhesive stress k_a (Pa).
        strength: f64,
    },
}

impl RollingModel {
    /// The rolling spring's stiffness k_r = 2.25 μ_r² R*² k_n (N m/rad) at overlap `delta`,
    /// k_n the normal part's linearised stiffness there; 0 without rolling resistance.
    #[inline]
    pub fn stiffness(&self, normal: &NormalModel, delta: f64, r: f64, shape: OverlapShape) -> f64 {
        match *self {
            RollingModel::None | RollingModel::ConstantTorque { .. } => 0.0,
            RollingModel::Epsd2 { coefficient } => {
                let rs = shape.effective_radius(r);
                let (kn, _) = normal.linearised(delta, r, shape);
                2.25 * coefficient * coefficient * rs * rs * kn
            }
        }
    }

    /// The resisting torques on ball i and ball j (N m) and the energy the part dissipates
    /// this step (J), updating the rolling spring in `state`. The spring M is loaded by the
    /// relative rolling rate and capped at μ_r R* F_n (`f_contact`, the paper's F_n).
    #[inline]
    pub fn torque(
        &self,
        normal: &NormalModel,
        k: &ContactKinematics,
        f_contact: f64,
        state: &mut ContactState,
        dt: f64,
    ) -> (f64, f64, f64) {
        match *self {
            RollingModel::None => (0.0, 0.0, 0.0),
            RollingModel::Epsd2 { coefficient } => {
                let rs = k.shape.effective_radius(k.radius);
                let kr = self.stiffness(normal, k.overlap, k.radius, k.shape);
                let old = state.roll;
                let kr_old = if state.roll_stiffness > 0.0 {
                    state.roll_stiffness
                } else {
                    kr
                };
                let stored_old = if kr_old > 0.0 { 0.5 * old * old / kr_old } else { 0.0 };
                state.roll_stiffness = kr;
                let mut m = old - kr * k.rolling_rate * dt;
                let limit = coefficient * rs * f_contact;
                if m.abs() > limit {
                    m = limit * m.signum();
                }
                state.roll = m;
                let stored_new = if kr > 0.0 { 0.5 * m * m / kr } else { 0.0 };
                // Work the torque takes out of the relative rotation, less what the spring keeps.
                (m, -m, -m * k.rolling_rate * dt - (stored_new - stored_old))
            }
            RollingModel::ConstantTorque { coefficient } => {
                let rate = k.rolling_rate;
                if rate == 0.0 {
                    return (0.0, 0.0, 0.0);
                }
                // The cap's factor ½: with the half kicks of velocity Verlet a torque
                // −c·rate damps the rotation by the roots of z² − (1 − 3k/2) z − k/2 (k =
                // c dt / I*), which reach |z| = 1 at k = 1; at k = ½ they are 0.64 and −0.39.
                let inertia = 0.4 * k.eff_mass * k.radius * k.radius;
                let cap = 0.5 * inertia * rate.abs() / dt;
                let tau = (coefficient * k.radius * f_contact.max(0.0)).min(cap);
                let m = -tau * rate.signum();
                // No spring: all the work the torque takes from the relative rotation is lost.
                (m, -m, -m * rate * dt)
            }
        }
    }

    /// Energy in the rolling spring at overlap `delta` (J): ½ M²/k_r.
    #[inline]
    pub fn stored_energy(
        &self,
        normal: &NormalModel,
        delta: f64,
        r: f64,
        shape: OverlapShape,
        state: &ContactState,
    ) -> f64 {
        match *self {
            RollingModel::None | RollingModel::ConstantTorque { .. } => 0.0,
            RollingModel::Epsd2 { .. } => {
                let kr = self.stiffness(normal, delta, r, shape);
                if kr > 0.0 {
                    0.5 * state.roll * state.roll / kr
                } else {
                    0.0
                }
            }
        }
    }
}

impl CohesionModel {
    /// The normal force with the cohesive pull added to the law's `f_law` (N, repulsive
    /// positive) and the energy the pull dissipates this step (J). The pull acts while the
    /// surfaces separate (v_n < 0) only, so over a contact it takes ∫ k_a a dδ.
    #[inline]
    pub fn force(&self, k: &ContactKinematics, f_law: f64, dt: f64) -> (f64, f64) {
        match *self {
            CohesionModel::None => (f_law, 0.0),
            CohesionModel::Adhesion { strength } => {
                if k.v_n < 0.0 {
                    let pull = strength * k.shape.area(k.overlap, k.radius);
                    (f_law - pull, -pull * k.v_n * dt)
                } else {
                    (f_law, 0.0)
                }
            }
        }
    }
}

/// A complete contact law for one kind of pair (ball-ball or ball-wall).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactLaw {
    /// Normal part.
    pub normal: NormalModel,
    /// Tangential part.
    pub tangential: TangentialModel,
    /// Rolling-resistance part.
    pub rolling: RollingModel,
    /// Cohesion part.
    pub cohesion: CohesionModel,
}

impl ContactLaw {
    /// The paper's law: modified Kelvin normal, Kelvin–Coulomb tangential.
    pub fn paper(
        normal_stiffness: f64,
        normal_damping: f64,
        tangential_stiffness: f64,
        tangential_damping: f64,
        friction: f64,
    ) -> Self {
        ContactLaw {
            normal: NormalModel::VolumeKelvin {
                stiffness: normal_stiffness,
                damping: normal_damping,
            },
            tangential: TangentialModel::KelvinCoulomb {
                stiffness: tangential_stiffness,
                damping: tangential_damping,
                friction,
            },
            rolling: RollingModel::None,
            cohesion: CohesionModel::None,
        }
    }

    /// Evaluate the law for one contact at one step, updating its history.
    #[inline]
    pub fn respond(&self, k: &ContactKinematics, state: &mut ContactState, dt: f64) -> ContactResponse {
        let (f_law, p_dashpot) = self.normal.force(k);
        // The paper's F_n for friction and the recorded peak: never negative.
        let f_contact = f_law.max(0.0);
        let (f_n, e_cohesion) = self.cohesion.force(k, f_law, dt);
        let (f_t, e_td, e_ts) = self.tangential.force(k, f_contact, state, dt);
        let (torque_i, torque_j, e_rolling) = self.rolling.torque(&self.normal, k, f_contact, state, dt);
        ContactResponse {
            f_n,
            f_n_contact: f_contact,
            f_t,
            torque_i,
            torque_j,
            dissipation: Dissipation {
                normal: p_dashpot * dt,
                tangential_dashpot: e_td,
                tangential_slider: e_ts,
                rolling: e_rolling,
                cohesion: e_cohesion,
                other: 0.0,
            },
        }
    }

    /// Whether the law has only a normal and a tangential part, as the paper's: no rolling
    /// resistance and no cohesion, so its torques and its rolling and cohesion energies are
    /// zero.
    pub fn is_two_part(&self) -> bool {
        self.rolling == RollingModel::None && self.cohesion == CohesionModel::None
    }

    /// [`ContactLaw::respond`] for a two-part law ([`ContactLaw::is_two_part`]): the same
    /// arithmetic on the same parts, always inlined. The step's contact loops call it for
    /// such laws: the general `respond` is too large to inline there without spilling their
    /// registers, and out of line its response comes back through memory. The zero fields
    /// are the ones the loops skip. `two_part_response_is_respond_bit_for_bit` holds the two
    /// equal.
    #[inline(always)]
    pub fn respond_two_part(&self, k: &ContactKinematics, state: &mut ContactState, dt: f64) -> ContactResponse {
        debug_assert!(self.is_two_part(), "respond_two_part on a law with rolling or cohesion");
        let (f_law, p_dashpot) = self.normal.force(k);
        let f_contact = f_law.max(0.0);
        let (f_t, e_td, e_ts) = self.tangential.force(k, f_contact, state, dt);
        ContactResponse {
            f_n: f_law,
            f_n_contact: f_contact,
            f_t,
            torque_i: 0.0,
            torque_j: 0.0,
            dissipation: Dissipation {
                normal: p_dashpot * dt,
                tangential_dashpot: e_td,
                tangential_slider: e_ts,
                rolling: 0.0,
                cohesion: 0.0,
                other: 0.0,
            },
        }
    }

    /// Energy stored in the contact's springs (J).
    #[inline]
    pub fn stored_energy(&self, delta: f64, r: f64, shape: OverlapShape, state: &ContactState) -> f64 {
        let rolling = self.rolling.stored_energy(&self.normal, delta, r, shape, state);
        self.normal.stored_energy(delta, r, shape) + self.tangential.stored_energy(state) + rolling
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: f64 = 0.00635;

    #[test]
    fn two_part_response_is_respond_bit_for_bit() {
        // Every field and the history, bit for bit, over random kinematics and both the
        // sticking and the sliding branch, for each two-part law the catalog can make.
        let laws = [
            ContactLaw::paper(3250e10, 700e6, 17.3e6, 460.0, 0.65),
            ContactLaw {
                normal: NormalModel::Hertz {
                    modulus: 6e10,
                    restitution: 0.5,
                },
                ..ContactLaw::paper(3250e10, 700e6, 17.3e6, 460.0, 0.4)
            },
            ContactLaw {
                tangential: TangentialModel::Frictionless,
                ..ContactLaw::paper(3250e10, 0.0, 17.3e6, 460.0, 0.65)
            },
        ];
        let mut seed = 0x9e3779b97f4a7c15u64;
        let mut uniform = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for law in laws {
            assert!(law.is_two_part());
            let (mut slid, mut stuck) = (0, 0);
            for _ in 0..2000 {
                let shape = if uniform() < 0.5 {
                    OverlapShape::Cap
                } else {
                    OverlapShape::Lens
                };
                let k = ContactKinematics {
                    overlap: 60e-6 * uniform(),
                    v_n: 4.0 * uniform() - 2.0,
                    v_t: 4.0 * uniform() - 2.0,
                    rolling_rate: 200.0 * uniform() - 100.0,
                    radius: R,
                    shape,
                    eff_mass: 8.366e-3,
                    relax: (-17.3e6f64 * 1e-6 / 460.0).exp(),
                };
                let state = ContactState {
                    xi: 4e-6 * uniform() - 2e-6,
                    sliding: uniform() < 0.5,
                    ..Default::default()
                };
                let (mut a, mut b) = (state, state);
                let ra = law.respond(&k, &mut a, 1e-6);
                let rb = law.respond_two_part(&k, &mut b, 1e-6);
                let bits = |r: &ContactResponse| {
                    [r.f_n, r.f_n_contact, r.f_t, r.torque_i, r.torque_j]
                        .into_iter()
                        .chain(r.dissipation.as_array())
                        .map(f64::to_bits)
                        .collect::<Vec<_>>()
                };
                assert_eq!(bits(&ra), bits(&rb), "{law:?} at {k:?}");
                assert_eq!(a, b, "{law:?} at {k:?}");
                if a.sliding {
                    slid += 1
                } else {
                    stuck += 1
                }
            }
            assert!(
                slid > 100 && stuck > 100,
                "{law:?}: both branches ({slid} slid, {stuck} stuck)"
            );
        }
        // A law with rolling or cohesion is not two-part.
        let paper = ContactLaw::paper(3250e10, 700e6, 17.3e6, 460.0, 0.65);
        for law in [
            ContactLaw {
                rolling: RollingModel::Epsd2 { coefficient: 0.02 },
                ..paper
            },
            ContactLaw {
                cohesion: CohesionModel::Adhesion { strength: 2e7 },
                ..paper
            },
        ] {
            assert!(!law.is_two_part());
        }
    }

    #[test]
    fn cap_and_lens_formulas() {
        // Cap of height δ: V = π δ² (3R − δ)/3; at δ = R it is a hemisphere.
        let v = OverlapShape::Cap.volume(R, R);
        assert!((v - 2.0 / 3.0 * PI * R.powi(3)).abs() < 1e-18);
        // Lens at δ = 2R (complete overlap) is the whole sphere.
        let v = OverlapShape::Lens.volume(2.0 * R, R);
        assert!((v - 4.0 / 3.0 * PI * R.powi(3)).abs() < 1e-18);
        // Area of the cap's base at δ = R is the great circle.
        assert!((OverlapShape::Cap.area(R, R) - PI * R * R).abs() < 1e-15);
        assert!((OverlapShape::Lens.area(2.0 * R, R) - PI * R * R).abs() < 1e-15);
    }

    #[test]
    fn volume_integral_is_antiderivative() {
        for shape in [OverlapShape::Cap, OverlapShape::Lens] {
            let d = 30e-6;
            let h = 1e-9;
            let num = (shape.volume_integral(d + h, R) - shape.volume_integral(d - h, R)) / (2.0 * h);
            let v = shape.volume(d, R);
            assert!((num - v).abs() / v < 1e-6, "{shape:?}: {num} vs {v}");
        }
    }

    #[test]
    fn lens_with_half_mass_matches_cap() {
        // With effective mass m/2 the lens law gives the same dynamics as the cap law
        // to leading order: K̂n·V_lens(δ) ≈ ½ K̂n·V_cap(δ) for δ ≪ R.
        let d = 1e-6;
        let ratio = OverlapShape::Lens.volume(d, R) / OverlapShape::Cap.volume(d, R);
        assert!((ratio - 0.5).abs() < 1e-3);
    }

    #[test]
    fn dashpot_only_while_approaching() {
        let m = NormalModel::VolumeKelvin {
            stiffness: 3250e10,
            damping: 700e6,
        };
        let mut k = ContactKinematics {
            overlap: 20e-6,
            v_n: 1.0,
            v_t: 0.0,
            rolling_rate: 0.0,
            radius: R,
            shape: OverlapShape::Cap,
            eff_mass: 8.366e-3,
            relax: (-17.3e6f64 * 1e-6 / 460.0).exp(),
        };
        let (f_in, p_in) = m.force(&k);
        k.v_n = -1.0;
        let (f_out, p_out) = m.force(&k);
        let spring = 3250e10 * OverlapShape::Cap.volume(20e-6, R);
        assert!((f_out - spring).abs() < 1e-9 * spring);
        assert_eq!(p_out, 0.0);
        let c = 700e6 * OverlapShape::Cap.area(20e-6, R);
        assert!((f_in - spring - c).abs() < 1e-9 * f_in);
        assert!((p_in - c).abs() < 1e-9 * c);
    }

    #[test]
    fn coulomb_slider_caps_force_and_holds_spring() {
        let law = TangentialModel::KelvinCoulomb {
            stiffness: 17.3e6,
            damping: 460.0,
            friction: 0.65,
        };
        // Slow slip (C_t v_t = 23 N < μ F_n = 65 N): it sticks at first and the spring loads.
        let k = ContactKinematics {
            overlap: 20e-6,
            v_n: 0.0,
            v_t: 0.05,
            rolling_rate: 0.0,
            radius: R,
            shape: OverlapShape::Cap,
            eff_mass: 8.366e-3,
            relax: (-17.3e6f64 * 1e-6 / 460.0).exp(),
        };
        let mut s = ContactState::default();
        let f_n = 100.0;
        let (f1, ed, es) = law.force(&k, f_n, &mut s, 1e-6);
        assert!(!s.sliding);
        assert!(f1 < 0.0 && f1.abs() < 0.65 * f_n);
        assert!(ed > 0.0 && es == 0.0);
        // Keep slipping: eventually it slides at exactly μ F_n with the spring at the limit.
        for _ in 0..1000 {
            law.force(&k, f_n, &mut s, 1e-6);
        }
        let (f2, ed2, es2) = law.force(&k, f_n, &mut s, 1e-6);
        assert!(s.sliding);
        assert!((f2 + 0.65 * f_n).abs() < 1e-12);
        assert!((17.3e6 * s.xi - 0.65 * f_n).abs() < 1e-9);
        // Sliding at constant F_n with the spring relaxed to its limit: everything goes to
        // the slider, = μ F_n |v_t| dt.
        assert!(ed2.abs() < 1e-15, "{ed2}");
        assert!((es2 - 0.65 * f_n * 0.05 * 1e-6).abs() < 1e-15);
    }

    #[test]
    fn tangential_booking_closes_with_spring() {
        // Over a load–unload cycle, Σ(−F_t v_t dt) = Σ dissipated + final stored energy.
        let law = TangentialModel::KelvinCoulomb {
            stiffness: 17.3e6,
            damping: 460.0,
            friction: 0.65,
        };
        let mut s = ContactState::default();
        let (mut work, mut diss, mut negative) = (0.0, 0.0, 0.0);
        for i in 0..4000 {
            let v_t = (i as f64 * 0.003).sin();
            let f_n = 50.0 + 40.0 * (i as f64 * 0.001).cos();
            let k = ContactKinematics {
                overlap: 1e-5,
                v_n: 0.0,
                v_t,
                rolling_rate: 0.0,
                radius: R,
                shape: OverlapShape::Cap,
                eff_mass: 8.366e-3,
                relax: (-17.3e6f64 * 1e-6 / 460.0).exp(),
            };
            let (f, ed, es) = law.force(&k, f_n, &mut s, 1e-6);
            work += -f * v_t * 1e-6;
            diss += ed + es;
            // With the series relaxation neither part should go negative beyond round-off.
            negative += (ed.min(0.0) + es.min(0.0)).abs();
        }
        let stored = law.stored_energy(&s);
        assert!((work - diss - stored).abs() < 1e-12 * work.abs().max(1e-9));
        assert!(
            diss > 0.0 && negative < 1e-6 * diss,
            "diss {diss}, negative part {negative}"
        );
    }
}
