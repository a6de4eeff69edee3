//! Physics of each effect of the catalog (src/catalog/), each checked against a known
//! answer — an analytic solution, a balance of forces or energies, or a scaling law — not
//! only that it runs: floor friction, viscous drag, rolling resistance, wall friction, wall
//! damping, adhesion, the mill speed factor and the Hertz normal law. Then the energy audit
//! with each effect on, and bit-exact checkpoints with effects on.
//!
//! The measured numbers are printed (`cargo test --release --test effects -- --nocapture`).

use nalgebra::Vector2;
use pmill_rs::catalog::{book_of, catalog, Book};
use pmill_rs::droptest::{drop_test, DropTest, Surface};
use pmill_rs::effects::FLOOR_SLIP_REGULARISATION;
use pmill_rs::laws::{
    CohesionModel, ContactKinematics, ContactLaw, ContactState, NormalModel, OverlapShape, RollingModel,
    TangentialModel,
};
use pmill_rs::params::{
    PAPER_FRICTION, PAPER_NORMAL_DAMPING_E03, PAPER_NORMAL_DAMPING_E05, PAPER_TANGENTIAL_STIFFNESS,
};
use pmill_rs::sim::EnergyLedger;
use pmill_rs::{Model, Simulation, WALL};
use std::f64::consts::PI;

/// Every effect of the catalog must have a physics test: here (name listed) or as a
/// `#[test]` in its own file in src/catalog/ (checked on the file's text).
const TESTED: [&str; 8] = [
    "floor_friction",
    "rolling_resistance",
    "wall_friction",
    "wall_damping",
    "adhesion",
    "viscous_drag",
    "mill_speed_factor",
    "hertz",
];

#[test]
fn every_catalog_effect_is_tested() {
    let sources = pmill_rs::catalog::effect_sources();
    for e in catalog() {
        let own = sources
            .iter()
            .any(|(name, text)| *name == e.name && text.contains("#[test]"));
        assert!(
            TESTED.contains(&e.name) || own,
            "effect `{}` has no physics test (in tests/effects.rs or src/catalog/{}.rs)",
            e.name,
            e.name
        );
    }
    assert_eq!(
        sources.len(),
        catalog().len(),
        "every registered effect has its own file"
    );
}

/// One ball in the paper's vial with the mill almost at rest (Ω = 1e-3 rad/s): the
/// pseudo-forces (Ω² L ≈ 1e-7 m/s², Coriolis 2Ω v ≈ 1e-3 m/s² at 0.5 m/s) and the motion of
/// the floor and the air (|ω_rel| r ≲ 6e-5 m/s) are negligible against the effects tested.
fn calm_one_ball() -> Model {
    let mut m = Model::paper(1, 0.5).unwrap();
    m.mill.arm_speed = 1e-3;
    m.validate().expect("a slowly turning mill is a valid model");
    m
}

/// A lone ball at the vial centre moving at `v0` along +x, without spin.
fn launched(model: Model, v0: f64) -> Simulation {
    let mut sim = Simulation::new(model).unwrap();
    sim.set_state(&[Vector2::zeros()], &[Vector2::new(v0, 0.0)], &[0.0])
        .unwrap();
    sim
}

/// Velocity of the vial's floor (and air) at the ball, in the rotating frame.
fn floor_velocity(sim: &Simulation) -> Vector2<f64> {
    let w = sim.physics().mill.wall_speed_relative(sim.time);
    let r = sim.balls.pos[0];
    Vector2::new(-r.y, r.x) * w
}

// ---------------------------------------------------------------------------------------
// floor_friction
// ---------------------------------------------------------------------------------------

#[test]
fn floor_friction_decelerates_a_lone_ball_at_mu_g() {
    // A sliding ball on the floor: constant deceleration μ g, so v(t) = v0 − μ g t, and the
    // kinetic energy lost is booked as dissipated (the floor, nearly at rest, does no work).
    let (v0, g) = (0.5, 9.81);
    for mu in [0.1, 0.3] {
        let model = calm_one_ball()
            .with_effect("floor_friction", &[("friction", mu)])
            .unwrap();
        let mass = model.ball_mass();
        let mut sim = launched(model, v0);
        sim.run_steps(20_000).unwrap();
        let t = sim.time;
        assert!((t - 0.02).abs() < 1e-12);
        assert!(sim.contacts().is_empty(), "the ball must stay clear of the wall");
        let v = sim.balls.vel[0].norm();
        let expected = v0 - mu * g * t;
        let decel = (v0 - v) / t;
        eprintln!("floor_friction μ={mu}: v(0.02 s) = {v:.6} m/s, v0 − μgt = {expected:.6}, deceleration {decel:.5} m/s² (μg = {:.5})", mu * g);
        assert!((v - expected).abs() < 1e-3 * expected, "v = {v}, expected {expected}");
        assert!(
            (decel / (mu * g) - 1.0).abs() < 0.01,
            "deceleration {decel} vs μ g = {}",
            mu * g
        );
        assert_eq!(
            sim.balls.spin[0], 0.0,
            "floor friction in the plane exerts no torque about z"
        );
        let l = *sim.ledger();
        let lost = 0.5 * mass * (v0 * v0 - v * v);
        eprintln!(
            "  dissipated_body = {:.6e} J, ½m(v0² − v²) = {lost:.6e} J, work_body = {:.2e} J",
            l.dissipated_body, l.work_body
        );
        assert!(
            (l.dissipated_body - lost).abs() < 1e-3 * lost,
            "dissipated {} vs ½m(v0²−v²) = {lost}",
            l.dissipated_body
        );
        assert!(
            l.work_body.abs() < 1e-3 * lost,
            "a floor at rest does no work: {}",
            l.work_body
        );
    }
}

#[test]
fn floor_friction_stops_a_ball_which_then_moves_with_the_floor() {
    // Coulomb deceleration until the slip reaches the regularisation speed v_r, then an
    // exponential approach to the floor's motion: the ball stops at t = (v0 − v_r)/(μ g)
    // after sliding (v0² + v_r²)/(2 μ g), and stays with the floor.
    let (mu, g, v0) = (0.1, 9.81, 0.05);
    let vr = FLOOR_SLIP_REGULARISATION;
    let model = calm_one_ball()
        .with_effect("floor_friction", &[("friction", mu), ("gravity", g)])
        .unwrap();
    let mut sim = launched(model, v0);
    let mut t_stop = None;
    for _ in 0..100_000 {
        sim.step().unwrap();
        if t_stop.is_none() && (sim.balls.vel[0] - floor_velocity(&sim)).norm() < vr {
            t_stop = Some(sim.time);
        }
    }
    let t_stop = t_stop.expect("the ball must stop");
    let t_pred = (v0 - vr) / (mu * g);
    let slip = (sim.balls.vel[0] - floor_velocity(&sim)).norm();
    let travel = sim.balls.pos[0].norm();
    let travel_pred = (v0 * v0 + vr * vr) / (2.0 * mu * g);
    eprintln!("floor_friction stop: t_stop = {t_stop:.6} s (predicted {t_pred:.6}), slip after {:.2} s = {slip:.2e} m/s, travel {travel:.6e} m (predicted {travel_pred:.6e})", sim.time);
    assert!(
        (t_stop - t_pred).abs() < 2e-5 + 1e-3 * t_pred,
        "stopped at {t_stop} s, predicted {t_pred}"
    );
    assert!(
        slip < 1e-6,
        "the ball must move with the floor once stopped: slip {slip} m/s"
    );
    assert!(
        (travel - travel_pred).abs() < 1e-3 * travel_pred,
        "slid {travel} m, predicted {travel_pred}"
    );
}

// ---------------------------------------------------------------------------------------
// viscous_drag
// ---------------------------------------------------------------------------------------

#[test]
fn viscous_drag_relaxes_a_free_ball_exponentially() {
    // Linear drag on a free ball: v(t) = v0 exp(−c t / m), x(t) = v0 τ (1 − exp(−t/τ)).
    let (c, v0) = (0.5, 0.5);
    let model = calm_one_ball()
        .with_effect("viscous_drag", &[("coefficient", c)])
        .unwrap();
    let mass = model.ball_mass();
    let tau = mass / c;
    let mut sim = launched(model, v0);
    for (k, steps) in [5_000u64, 5_000, 10_000].into_iter().enumerate() {
        sim.run_steps(steps).unwrap();
        let t = sim.time;
        let v = sim.balls.vel[0].norm();
        let expected = v0 * (-t / tau).exp();
        let x = sim.balls.pos[0].norm();
        let x_pred = v0 * tau * (1.0 - (-t / tau).exp());
        eprintln!(
            "viscous_drag: t = {t:.3} s, v/v0 = {:.6} (exp(−ct/m) = {:.6}), x = {x:.6e} m (predicted {x_pred:.6e})",
            v / v0,
            expected / v0
        );
        assert!(sim.contacts().is_empty());
        assert!(
            (v / expected - 1.0).abs() < 1e-4,
            "sample {k}: v = {v}, expected {expected}"
        );
        assert!(
            (x / x_pred - 1.0).abs() < 1e-4,
            "sample {k}: x = {x}, expected {x_pred}"
        );
    }
    assert!(
        sim.balls.vel[0].norm() < 0.35 * v0,
        "the test must decay the speed appreciably"
    );
    let v = sim.balls.vel[0].norm();
    let l = *sim.ledger();
    let lost = 0.5 * mass * (v0 * v0 - v * v);
    assert!(
        (l.dissipated_body / lost - 1.0).abs() < 1e-3,
        "dissipated {} vs ½m(v0²−v²) = {lost}",
        l.dissipated_body
    );
}

// ---------------------------------------------------------------------------------------
// rolling_resistance
// ---------------------------------------------------------------------------------------

/// A contact held at a fixed overlap (m), no normal or sliding speed, spinning at a relative
/// rate `omega` (rad/s): the rolling-resistance unit tests' kinematics.
fn pressed_spin(overlap: f64, omega: f64, radius: f64, shape: OverlapShape, eff_mass: f64) -> ContactKinematics {
    ContactKinematics {
        overlap,
        v_n: 0.0,
        v_t: 0.0,
        rolling_rate: omega,
        radius,
        shape,
        eff_mass,
        relax: 1.0,
    }
}

#[test]
fn rolling_resistance_stops_a_spinning_ball_under_a_fixed_load() {
    // Unit level: a ball spinning at ω0 against a surface at rest, pressed with a fixed normal
    // force F_n (fixed overlap, no friction), integrated with I dω/dt = torque. The rolling
    // spring loads through θ1 = μ_r R* F_n / k_r, then the torque sits at its cap μ_r R* F_n:
    // the ball stops at t ≈ I |ω0| / (μ_r R* F_n) + θ1 / (2 |ω0|) and then stays stopped (it
    // can only swing back on the loaded spring, by at most 2 θ1, with no energy to spare).
    let model = Model::paper(1, 0.5).unwrap();
    let inertia = model.balls.inertia();
    let r = model.balls.radius;
    let dt = 1e-6;
    let mu_r = 0.02;
    let normal = model.ball_wall.normal;
    let law = ContactLaw {
        normal,
        tangential: TangentialModel::Frictionless,
        rolling: RollingModel::Epsd2 { coefficient: mu_r },
        cohesion: CohesionModel::None,
    };
    let plain = ContactLaw {
        rolling: RollingModel::None,
        ..law
    };
    for (shape, delta) in [(OverlapShape::Cap, 20e-6), (OverlapShape::Lens, 30e-6)] {
        for omega0 in [2000.0, -1500.0] {
            let mut kin = pressed_spin(delta, omega0, r, shape, model.ball_mass());
            let (f_n, _) = normal.force(&kin);
            let rs = shape.effective_radius(r);
            let cap = mu_r * rs * f_n;
            let (kn, _) = normal.linearised(delta, r, shape);
            let kr = 2.25 * mu_r * mu_r * rs * rs * kn;
            let theta1 = cap / kr;
            assert!(
                kr.sqrt() * theta1 / inertia.sqrt() < 0.1 * omega0.abs(),
                "the prediction needs ω0 ≫ the spring's swing speed"
            );
            let t_pred = inertia * omega0.abs() / cap + theta1 / (2.0 * omega0.abs());
            assert_eq!(plain.respond(&kin, &mut ContactState::default(), dt).torque_i, 0.0);

            let mut state = ContactState::default();
            let (mut w, mut alpha, mut angle, mut t, mut diss) = (omega0, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
            let mut stop: Option<(f64, f64)> = None;
            let (mut lo, mut hi) = (0.0f64, 0.0f64); // angle range after the stop, along ω0
            let s = omega0.signum();
            let n = (3.0 * t_pred / dt) as usize;
            for _ in 0..n {
                // Velocity Verlet with a predicted rate, as the step pipeline does.
                let predicted = w + 0.5 * alpha * dt;
                kin.rolling_rate = predicted;
                angle += predicted * dt;
                let resp = law.respond(&kin, &mut state, dt);
                assert_eq!(resp.f_n, f_n);
                assert!(resp.torque_i.abs() <= cap * (1.0 + 1e-12), "torque beyond its cap");
                alpha = resp.torque_i / inertia;
                w = predicted + 0.5 * alpha * dt;
                t += dt;
                diss += resp.dissipation.rolling;
                match stop {
                    None if w * s <= 0.0 => stop = Some((t, angle)),
                    Some((_, a0)) => {
                        lo = lo.min(s * (angle - a0));
                        hi = hi.max(s * (angle - a0));
                    }
                    None => {}
                }
            }
            let (t_stop, _) = stop.expect("rolling resistance must stop the ball");
            let stored = 0.5 * state.roll * state.roll / kr;
            let energy = 0.5 * inertia * w * w + stored;
            let e0 = 0.5 * inertia * omega0 * omega0;
            eprintln!(
                "rolling {shape:?} ω0={omega0}: F_n = {f_n:.1} N, cap {cap:.4e} N m, t_stop = {:.4} ms (predicted {:.4}), swing after stop [{lo:.3e}, {hi:.3e}] rad (2θ1 = {:.3e}), energy left {energy:.3e} J (½cap²/k_r = {:.3e})",
                t_stop * 1e3,
                t_pred * 1e3,
                2.0 * theta1,
                0.5 * cap * cap / kr
            );
            assert!(
                (t_stop - t_pred).abs() < 2.0 * dt + 1e-3 * t_pred,
                "stopped at {t_stop} s, predicted {t_pred} s"
            );
            // Stays stopped: it swings back on the spring by at most 2 θ1, never forward.
            assert!(
                lo >= -2.0 * theta1 * 1.01 && hi <= 0.01 * theta1,
                "after stopping the ball turned over [{lo}, {hi}] rad (2θ1 = {})",
                2.0 * theta1
            );
            assert!(
                energy <= 0.5 * cap * cap / kr * 1.01,
                "energy left {energy} J exceeds what the spring can hold"
            );
            // The booking closes: dissipated + kinetic + stored = initial kinetic energy, up to
            // the booking's rectangle rule (work = end-of-step torque × rate × dt), which books
            // ½ k_r (ω dt)² per elastic step as lost: 2.4e-4 of e0 here, O(dt).
            assert!(
                (diss + energy - e0).abs() < 5e-4 * e0,
                "energy: dissipated {diss} + left {energy} vs {e0}"
            );
        }
    }
}

#[test]
fn constant_torque_rolling_resistance_stops_a_spin_at_a_constant_rate_and_rests() {
    // Unit level, the catalog's law: a ball spinning at ω0 against a surface at rest (cap),
    // or two balls spinning against each other (lens), pressed with a fixed F_n (fixed
    // overlap, no friction), integrated as the step pipeline does. The torque μ_r R F_n is
    // constant, so the relative rotation falls linearly and stops at
    //     t = I* |ω0| / (μ_r R F_n),  I* = I (cap), I/2 (lens: both balls turn),
    // and then rests: no chatter about zero, no turning back. All of ½ I* ω0² is dissipated.
    let model = Model::paper(1, 0.5).unwrap();
    let inertia = model.balls.inertia();
    let (r, m) = (model.balls.radius, model.ball_mass());
    let dt = 1e-6;
    let normal = model.ball_wall.normal;
    for mu_r in [0.02, 0.3] {
        let law = ContactLaw {
            normal,
            tangential: TangentialModel::Frictionless,
            rolling: RollingModel::ConstantTorque { coefficient: mu_r },
            cohesion: CohesionModel::None,
        };
        assert!(!law.is_two_part());
        for (shape, delta, eff_mass) in [(OverlapShape::Cap, 20e-6, m), (OverlapShape::Lens, 30e-6, 0.5 * m)] {
            let both = shape == OverlapShape::Lens;
            let i_eff = if both { 0.5 * inertia } else { inertia };
            for omega0 in [2000.0, -1500.0] {
                let mut kin = pressed_spin(delta, omega0, r, shape, eff_mass);
                let (f_n, _) = normal.force(&kin);
                let tau = mu_r * r * f_n;
                let t_pred = i_eff * omega0.abs() / tau;
                let mut state = ContactState::default();
                // Ball i starts with ω0 (cap), or i with +ω0/2 and j with −ω0/2 (lens).
                let (mut wi, mut wj) = if both {
                    (0.5 * omega0, -0.5 * omega0)
                } else {
                    (omega0, 0.0)
                };
                let (mut ai, mut aj) = (0.0f64, 0.0f64);
                let e0 = 0.5 * inertia * (wi * wi + wj * wj);
                let (mut t, mut diss) = (0.0f64, 0.0f64);
                let mut stop: Option<f64> = None;
                let mut after = 0.0f64; // largest |ω_i − ω_j| once stopped (and 20 steps on)
                let mut prev = omega0;
                let s = omega0.signum();
                for k in 0..(2.0 * t_pred / dt) as usize {
                    let (pi, pj) = (wi + 0.5 * ai * dt, wj + 0.5 * aj * dt);
                    kin.rolling_rate = pi - pj;
                    let resp = law.respond(&kin, &mut state, dt);
                    assert!(resp.torque_i.abs() <= tau * (1.0 + 1e-12), "torque beyond μ_r R F_n");
                    assert!(
                        resp.torque_i * kin.rolling_rate <= 0.0,
                        "the torque drives the rotation"
                    );
                    ai = resp.torque_i / inertia;
                    aj = if both { resp.torque_j / inertia } else { 0.0 };
                    wi = pi + 0.5 * ai * dt;
                    wj = pj + 0.5 * aj * dt;
                    t += dt;
                    diss += resp.dissipation.rolling;
                    let rate = wi - wj;
                    match stop {
                        None if rate * s <= 0.5 * tau / i_eff * dt => stop = Some(t),
                        Some(t0) if t > t0 + 20.0 * dt => after = after.max(rate.abs()),
                        _ => {}
                    }
                    if (1..10).contains(&k) {
                        // Each step loses μ_r R F_n dt / I* of the rate (the first step half:
                        // its torque acts from the second half kick on).
                        assert!(((prev - rate) * s / dt / (tau / i_eff) - 1.0).abs() < 1e-9);
                    }
                    prev = rate;
                }
                let t_stop = stop.expect("rolling resistance must stop the relative rotation");
                let left = 0.5 * inertia * (wi * wi + wj * wj);
                let common = if both { inertia * (wi + wj).powi(2) / 4.0 } else { 0.0 };
                eprintln!(
                    "constant torque {shape:?} μ_r={mu_r} ω0={omega0}: F_n = {f_n:.1} N, τ = {tau:.4e} N m, t_stop = {:.4} ms (predicted {:.4}), |Δω| after {after:.2e} rad/s, dissipated {diss:.4e} J of {e0:.4e} J",
                    t_stop * 1e3,
                    t_pred * 1e3
                );
                // Within 3 steps: the first step's torque acts on its second half kick only, and
                // the last steps are under the cap.
                assert!(
                    (t_stop - t_pred).abs() < 3.0 * dt,
                    "stopped at {t_stop} s, predicted {t_pred} s"
                );
                // A chatter would swing by about one step's change, τ dt / I*; allowed 1e-3 of it.
                let step_change = tau / i_eff * dt;
                assert!(
                    after < 1e-3 * step_change,
                    "after the stop the rotation chatters: {after} rad/s"
                );
                // Both balls of a lens keep their common spin (zero here); the rest is lost.
                assert!(common < 1e-12 * e0);
                // The booking (torque × predicted rate × dt per step) closes to within one
                // step's work at the full rate, τ |ω0| dt (1e-4–2e-3 of e0 here).
                let one_step = tau * omega0.abs() * dt;
                assert!(
                    (diss + left - e0).abs() < 1.5 * one_step,
                    "energy: dissipated {diss} + left {left} vs {e0} (one step {one_step})"
                );
            }
        }
    }
}

/// Overlap δ of a lone ball at rest on the wall at polar angle φ in the rotating frame, where
/// the wall's spring balances the centrifugal force: F_n(δ) = m Ω² (R_v − R + δ + L cos φ).
fn wall_equilibrium_overlap(model: &Model, phi: f64) -> f64 {
    let (r, m) = (model.balls.radius, model.ball_mass());
    let mill = &model.mill;
    let om = mill.arm_speed * mill.speed_factor;
    let (mut lo, mut hi) = (0.0, 1e-4);
    for _ in 0..100 {
        let d = 0.5 * (lo + hi);
        let kin = ContactKinematics {
            overlap: d,
            v_n: 0.0,
            v_t: 0.0,
            rolling_rate: 0.0,
            radius: r,
            shape: OverlapShape::Cap,
            eff_mass: m,
            relax: 1.0,
        };
        let (f, _) = model.ball_wall.normal.force(&kin);
        if f < m * om * om * (mill.vial_radius - r + d + mill.arm_radius * phi.cos()) {
            lo = d
        } else {
            hi = d
        }
    }
    lo
}

/// A lone ball on the wall at angle φ and at its equilibrium overlap, at rest in the rotating
/// frame, with spin `spin` (rad/s).
fn on_the_wall(model: Model, phi: f64, spin: Option<f64>) -> Simulation {
    let delta = wall_equilibrium_overlap(&model, phi);
    let (r, rv) = (model.balls.radius, model.mill.vial_radius);
    let rho = rv - r + delta;
    // Rolling without slip on the wall: (R − δ/2) ω = ω_wall (R_v + δ/2).
    let rolling = model.mill.wall_speed_relative(0.0) * (rv + 0.5 * delta) / (r - 0.5 * delta);
    let mut sim = Simulation::new(model).unwrap();
    sim.set_state(
        &[Vector2::new(phi.cos(), phi.sin()) * rho],
        &[Vector2::zeros()],
        &[spin.unwrap_or(rolling)],
    )
    .unwrap();
    sim
}

#[test]
fn rolling_resistance_moves_a_rolling_ball_up_the_turning_wall() {
    // Mill level (the paper's mill, 300 rpm): a lone ball rolls in place on the turning wall.
    // Without rolling resistance it rests where the centrifugal field has no tangential part
    // (φ = 0, furthest from the mill axis). With it, the resisting torque μ_r R F_n must be
    // balanced by a friction force μ_r F_n R/(R − δ/2) from the wall, which holds the ball up
    // the wall in the direction the wall turns, at
    //     sin φ_eq = −μ_r R (ρ + L cos φ_eq) / ((R − δ/2) L),
    // about −1.39° for μ_r = 0.02. (The rolling rate relative to the wall is fixed by the
    // no-slip kinematics, (ω_wall (R_v + δ/2)/(R − δ/2) − ω_wall), with or without rolling
    // resistance, so it cannot show the effect; the equilibrium angle and the dissipation
    // rate μ_r R F_n |ω_ball − ω_wall| can.)
    let mu_r = 0.02;
    let base = Model::paper(1, 0.5).unwrap();
    let with = base
        .with_effect("rolling_resistance", &[("coefficient", mu_r)])
        .unwrap();
    let (r, rv, l) = (base.balls.radius, base.mill.vial_radius, base.mill.arm_radius);
    let om = base.mill.arm_speed;
    let mut phi_eq = 0.0f64;
    for _ in 0..20 {
        let d = wall_equilibrium_overlap(&with, phi_eq);
        phi_eq = (-mu_r * r * (rv - r + d + l * phi_eq.cos()) / ((r - 0.5 * d) * l)).asin();
    }
    let steps = 200_000u64;
    let every = 50u64;
    let run = |model: &Model, phi0: f64| {
        let mut sim = on_the_wall(model.clone(), phi0, None);
        let mut angles = Vec::new();
        let mut rates = Vec::new();
        let (mut d1, mut t1) = (0.0, 0.0);
        for k in 0..steps / every {
            sim.run_steps(every).unwrap();
            assert!(sim.contacts().get(0, WALL).is_some(), "the ball must stay on the wall");
            let p = sim.balls.pos[0];
            angles.push(p.y.atan2(p.x));
            rates.push(sim.balls.spin[0] - sim.physics().mill.wall_speed_relative(sim.time));
            if k + 1 == steps / every / 4 {
                d1 = sim.ledger().dissipated_rolling;
                t1 = sim.time;
            }
        }
        let power = (sim.ledger().dissipated_rolling - d1) / (sim.time - t1);
        (sim, angles, rates, power)
    };
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let (_, a_off, rate_off, _) = run(&base, 0.0);
    let (sim_on, a_on, rate_on, power) = run(&with, phi_eq);
    let (_, a_on0, _, _) = run(&with, 0.0);
    let (_, a_off_eq, _, _) = run(&base, phi_eq);
    let dev = |a: &[f64], c: f64| a.iter().map(|x| (x - c).abs()).fold(0.0, f64::max);
    let top = a_off_eq.iter().cloned().fold(f64::MIN, f64::max);
    eprintln!(
        "rolling in the mill: φ_eq predicted {:.4}°; without RR from 0: max |φ| {:.4}°, from φ_eq: mean {:.4}°, max φ {:.4}°; with RR from φ_eq mean {:.4}° (max dev {:.4}°), from 0 mean {:.4}°; rolling rate without {:.2} rad/s, with {:.2}",
        phi_eq.to_degrees(),
        dev(&a_off, 0.0).to_degrees(),
        mean(&a_off_eq).to_degrees(),
        top.to_degrees(),
        mean(&a_on).to_degrees(),
        dev(&a_on, phi_eq).to_degrees(),
        mean(&a_on0).to_degrees(),
        mean(&rate_off),
        mean(&rate_on)
    );
    assert!(
        dev(&a_off, 0.0) < 0.02 * phi_eq.abs(),
        "without rolling resistance the ball rests at φ = 0"
    );
    assert!(
        top > 0.5 * phi_eq.abs() && mean(&a_off_eq).abs() < 0.3 * phi_eq.abs(),
        "without rolling resistance φ_eq is no equilibrium: the ball swings about 0"
    );
    assert!(
        dev(&a_on, phi_eq) < 0.1 * phi_eq.abs(),
        "with rolling resistance φ_eq is an equilibrium"
    );
    assert!(
        (mean(&a_on) / phi_eq - 1.0).abs() < 0.02,
        "mean angle {} vs φ_eq {phi_eq}",
        mean(&a_on)
    );
    assert!(
        (mean(&a_on0) / phi_eq - 1.0).abs() < 0.1,
        "from φ = 0 the ball moves up to φ_eq: mean {}",
        mean(&a_on0)
    );
    // Steady dissipation μ_r R F_n |ω_rel|, F_n = m Ω² (ρ + L cos φ).
    let rec = sim_on.contacts().get(0, WALL).unwrap();
    let f_n = base.ball_mass() * om * om * (rv - r + rec.overlap + l * phi_eq.cos());
    let pred = mu_r * r * f_n * mean(&rate_on).abs();
    eprintln!("  rolling dissipation {power:.5} W, μ_r R F_n |ω_rel| = {pred:.5} W");
    assert!(
        (power / pred - 1.0).abs() < 0.02,
        "rolling dissipation {power} W vs {pred} W"
    );
    assert!(
        (mean(&rate_on) / mean(&rate_off) - 1.0).abs() < 1e-3,
        "rolling rate is set by no-slip kinematics"
    );
}

#[test]
fn rolling_resistance_books_the_energy_it_takes_from_the_ball() {
    // A ball spinning at 300 rad/s hits a frictionless wall head-on at 1 m/s (mill almost at
    // rest): the rolling torque is the only torque, the spring is empty again when the contact
    // ends, so everything the torque takes out of the spin, ½ I (ω0² − ω²), is dissipated and
    // must be what the ledger books as `dissipated_rolling`.
    let mut worst: (f64, f64, f64, f64) = (0.0, 0.0, 0.0, 0.0);
    for mu_r in [0.02, 0.1] {
        let mut model = calm_one_ball();
        model.ball_wall.tangential = TangentialModel::Frictionless;
        let model = model
            .with_effect("rolling_resistance", &[("coefficient", mu_r)])
            .unwrap();
        let inertia = model.balls.inertia();
        let mut sim = Simulation::new(model).unwrap();
        let omega0 = 300.0;
        sim.set_state(&[Vector2::new(0.025, 0.0)], &[Vector2::new(1.0, 0.0)], &[omega0])
            .unwrap();
        sim.run_steps(1_000).unwrap();
        assert!(
            sim.contacts().is_empty() && sim.observers().current.impacts == 1,
            "one impact, over"
        );
        let w = sim.balls.spin[0];
        let taken = 0.5 * inertia * (omega0 * omega0 - w * w);
        let booked = sim.ledger().dissipated_rolling;
        let off = booked / taken - 1.0;
        eprintln!("rolling booking μ_r={mu_r}: spin {omega0} -> {w:.3} rad/s, ½I(ω0² − ω²) = {taken:.4e} J, booked {booked:.4e} J ({:+.1} %)", 100.0 * off);
        assert!(w < omega0 && taken > 0.0);
        if off.abs() > worst.0.abs() {
            worst = (off, mu_r, booked, taken);
        }
    }
    let (off, mu_r, booked, taken) = worst;
    assert!(
        off.abs() < 0.01,
        "core bug: the EPSD2 booking in ContactLaw::respond takes the old spring energy with the new k_r (½ m_old²/k_r(δ_new)); while k_r changes with the overlap the booked loss is not the energy taken: μ_r = {mu_r}: booked {booked:.4e} J vs ½I(ω0²−ω²) = {taken:.4e} J ({:+.0} %)",
        100.0 * off
    );
}

// ---------------------------------------------------------------------------------------
// mill_speed_factor
// ---------------------------------------------------------------------------------------

#[test]
fn mill_speed_factor_scales_power_by_about_s_cubed_and_keeps_slip() {
    // With every force scale-free (pseudo-forces ∝ Ω², Coulomb friction, a restitution
    // independent of impact speed) the charge's motion at arm speed sΩ is the motion at Ω
    // in time scaled by 1/s: the same slip factor, energies per revolution × s², powers × s³.
    // The paper's volume law is not scale-free (e rises from 0.51 at 2 m/s to 0.61 at
    // 0.5 m/s, contact durations and the tangential spring do not scale), so the law holds
    // only approximately: allowed 15 % beyond the simulation uncertainty.
    let (warm, revs) = (3.0, 40.0);
    let run = |s: f64| {
        let m = Model::paper(8, 0.5)
            .unwrap()
            .with_effect("mill_speed_factor", &[("factor", s)])
            .unwrap();
        let mut sim = Simulation::new(m).unwrap();
        assert!(
            (sim.physics().mill.revolution_period() * s - Model::paper(8, 0.5).unwrap().mill.revolution_period()).abs()
                < 1e-12
        );
        sim.run_steps(sim.steps_for_revolutions(warm)).unwrap();
        sim.reset_observers();
        sim.run_steps(sim.steps_for_revolutions(revs)).unwrap();
        let s = sim.summary();
        assert_eq!(s.revolutions, revs as usize);
        s
    };
    let a = run(1.0);
    let b = run(0.8);
    let ratio = b.power_input.value / a.power_input.value;
    let sigma = ratio
        * ((a.power_input.stderr / a.power_input.value).powi(2) + (b.power_input.stderr / b.power_input.value).powi(2))
            .sqrt();
    let ratio_total = b.power_total.value / a.power_total.value;
    let ds = b.slip_factor.value - a.slip_factor.value;
    let ds_sigma = (a.slip_factor.stderr.powi(2) + b.slip_factor.stderr.powi(2)).sqrt();
    eprintln!(
        "speed factor: P_in {:.3}±{:.3} W (s=1), {:.3}±{:.3} W (s=0.8), ratio {ratio:.4}±{sigma:.4} (s³ = 0.512); P_total ratio {ratio_total:.4}; slip {:.3}±{:.3} vs {:.3}±{:.3}",
        a.power_input.value, a.power_input.stderr, b.power_input.value, b.power_input.stderr, a.slip_factor.value, a.slip_factor.stderr, b.slip_factor.value, b.slip_factor.stderr
    );
    assert!(
        (ratio - 0.512).abs() < 2.0 * sigma + 0.15 * 0.512,
        "power ratio {ratio} ± {sigma} vs s³ = 0.512"
    );
    assert!(
        (ratio_total - 0.512).abs() < 2.0 * sigma + 0.15 * 0.512,
        "dissipated power ratio {ratio_total} vs 0.512"
    );
    assert!(
        ds.abs() < 3.0 * ds_sigma + 0.02,
        "slip factors differ by {ds} (σ {ds_sigma})"
    );
}

// ---------------------------------------------------------------------------------------
// hertz
// ---------------------------------------------------------------------------------------

/// Hertz contact of an undamped elastic impact: duration 2.868 (m*² / (R* E*² v))^(1/5) and
/// largest overlap (15 m* v² / (16 E* √R*))^(2/5). The constant is
/// 2 (15/16)^(2/5) √π Γ(7/5) / Γ(9/10) = 2.8682.
const HERTZ_DURATION_CONSTANT: f64 = 2.8682;

#[test]
fn hertz_drop_test_gives_the_analytic_duration() {
    let base = Model::paper(8, 0.5).unwrap();
    let info = pmill_rs::catalog::info("hertz").unwrap();
    let modulus = info.params.iter().find(|p| p.name == "modulus").unwrap().default;
    let elastic = base
        .with_effect("hertz", &[("modulus", modulus), ("restitution", 1.0)])
        .unwrap();
    let m = base.ball_mass();
    let r = base.balls.radius;
    for (surface, rs, ms) in [(Surface::Wall, r, m), (Surface::Ball, 0.5 * r, 0.5 * m)] {
        for v in [0.5, 1.0, 2.0, 4.0] {
            let d = drop_test(&elastic, v, surface).unwrap();
            let t_c = HERTZ_DURATION_CONSTANT * (ms * ms / (rs * modulus * modulus * v)).powf(0.2);
            let d_max = (15.0 * ms * v * v / (16.0 * modulus * rs.sqrt())).powf(0.4);
            eprintln!(
                "hertz e=1 {surface:?} {v} m/s: duration {:.3} µs (analytic {:.3}), overlap {:.3} µm ({:.3}), e = {:.5}",
                d.contact_duration * 1e6,
                t_c * 1e6,
                d.max_overlap * 1e6,
                d_max * 1e6,
                d.restitution
            );
            assert!(
                (d.contact_duration / t_c - 1.0).abs() < 3e-3,
                "{surface:?} {v} m/s: duration {} vs {t_c}",
                d.contact_duration
            );
            assert!(
                (d.max_overlap / d_max - 1.0).abs() < 3e-3,
                "{surface:?} {v} m/s: overlap {} vs {d_max}",
                d.max_overlap
            );
            assert!((d.restitution - 1.0).abs() < 2e-3, "no dashpot: e = {}", d.restitution);
            assert!(d.dissipated.abs() < 1e-3 * 0.5 * ms * v * v);
            if surface == Surface::Wall && v == 2.0 {
                // The catalog's default E* is the one that gives the paper's 62.5 µs at 2 m/s
                // (for the elastic contact).
                assert!(
                    (d.contact_duration * 1e6 - 62.5).abs() < 0.5,
                    "{} µs",
                    d.contact_duration * 1e6
                );
            }
        }
    }
}

/// Restitution of the Hertz law with its dashpot, by an independent fine-step RK4
/// integration of the dimensionless impact (m = 1, 4/3 E* √R* = 1, v = 1: the impact is
/// self-similar, so e depends on β only): x'' = −x^1.5 − γ x^¼ x', γ = −2 √(5/6) β √1.5,
/// with the force clamped at ≥ 0 as in laws.rs when `clamp`.
fn hertz_restitution_reference(e_set: f64, clamp: bool) -> f64 {
    let l = e_set.ln();
    let beta = l / (l * l + PI * PI).sqrt();
    let g = -2.0 * (5.0f64 / 6.0).sqrt() * beta * 1.5f64.sqrt();
    let acc = |x: f64, v: f64| {
        let f = x.max(0.0).powf(1.5) + g * x.max(0.0).powf(0.25) * v;
        if clamp {
            -f.max(0.0)
        } else {
            -f
        }
    };
    let (mut x, mut v, h) = (0.0f64, 1.0f64, 1e-4);
    loop {
        let k1 = (v, acc(x, v));
        let k2 = (v + 0.5 * h * k1.1, acc(x + 0.5 * h * k1.0, v + 0.5 * h * k1.1));
        let k3 = (v + 0.5 * h * k2.1, acc(x + 0.5 * h * k2.0, v + 0.5 * h * k2.1));
        let k4 = (v + h * k3.1, acc(x + h * k3.0, v + h * k3.1));
        let xn = x + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        let vn = v + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        if xn <= 0.0 && x > 0.0 {
            return -vn;
        }
        x = xn;
        v = vn;
    }
}

#[test]
fn hertz_damped_restitution_is_independent_of_impact_speed_unlike_the_volume_law() {
    // The Tsuji-type dashpot (∝ δ^¼) keeps the Hertz impact self-similar in the impact speed,
    // so e does not depend on it; the volume law's e falls from 0.61 at 0.5 m/s to 0.45 at 4.
    let base = Model::paper(8, 0.5).unwrap();
    let hertz = base.with_effect("hertz", &[]).unwrap();
    let speeds = [0.5, 1.0, 2.0, 4.0];
    for surface in [Surface::Wall, Surface::Ball] {
        let eh: Vec<f64> = speeds
            .iter()
            .map(|&v| drop_test(&hertz, v, surface).unwrap().restitution)
            .collect();
        let ev: Vec<f64> = speeds
            .iter()
            .map(|&v| drop_test(&base, v, surface).unwrap().restitution)
            .collect();
        let spread =
            |e: &[f64]| e.iter().cloned().fold(f64::MIN, f64::max) - e.iter().cloned().fold(f64::MAX, f64::min);
        eprintln!("{surface:?}: Hertz (e set 0.5) e = {eh:.4?}, volume law e = {ev:.4?}");
        assert!(spread(&eh) < 0.005, "Hertz e varies with impact speed: {eh:?}");
        assert!(
            spread(&ev) > 0.1 && ev[0] > ev[3],
            "the volume law's e falls with speed: {ev:?}"
        );
        // And it is the restitution of the documented law (integrated independently).
        let reference = hertz_restitution_reference(0.5, false);
        assert!(
            eh.iter().all(|e| (e - reference).abs() < 0.003),
            "Hertz e {eh:?} vs the law's {reference}"
        );
    }
}

#[test]
fn hertz_restitution_parameter_is_the_drop_test_restitution() {
    // The catalog's `hertz.restitution` is "the coefficient of restitution of the dashpot". The
    // β formula gives exactly that e for the unclamped law (checked here by integration), but
    // laws.rs clamps F_n ≥ 0 at the end of the unloading, which ends the contact early and
    // raises e: 0.55 for 0.5, 0.40 for 0.3 (the paper's sensitivity case).
    let base = Model::paper(8, 0.5).unwrap();
    let mut worst: f64 = 0.0;
    for e_set in [0.3, 0.5, 0.8] {
        let unclamped = hertz_restitution_reference(e_set, false);
        assert!(
            (unclamped - e_set).abs() < 1e-3,
            "the β formula is exact without the clamp: {unclamped} for {e_set}"
        );
        let m = base.with_effect("hertz", &[("restitution", e_set)]).unwrap();
        let d = drop_test(&m, 2.0, Surface::Wall).unwrap();
        let e = d.restitution;
        eprintln!("  contact at 2 m/s lasts {:.2} µs", d.contact_duration * 1e6);
        eprintln!(
            "hertz restitution set {e_set}: drop test e = {e:.4} (law with the clamp: {:.4}, without: {unclamped:.4})",
            hertz_restitution_reference(e_set, true)
        );
        worst = worst.max((e - e_set).abs());
    }
    assert!(worst < 0.01, "core bug: hertz.restitution is not the drop-test restitution (off by up to {worst:.3}): the F_n ≥ 0 clamp in NormalModel::Hertz::force changes e; map the requested e to β for the clamped law, or drop the clamp");
}

// ---------------------------------------------------------------------------------------
// adhesion
// ---------------------------------------------------------------------------------------

/// ∫ k_a δa dδ over the unloading from δ_max to 0 for a cap: k_a π (R δm² − δm³/3).
fn adhesion_work_cap(ka: f64, r: f64, dm: f64) -> f64 {
    ka * PI * (r * dm * dm - dm * dm * dm / 3.0)
}

/// The adhesive work from the drop test's own curve: the pull is the volume spring minus the
/// returned (net) force on the samples after the largest overlap, integrated over dδ.
fn adhesion_work_from_curve(model: &Model, d: &DropTest) -> f64 {
    let r = model.balls.radius;
    let k = match model.ball_wall.normal {
        NormalModel::VolumeKelvin { stiffness, .. } => stiffness,
        _ => unreachable!(),
    };
    let i_max = d
        .overlap
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    let pull = |i: usize| k * OverlapShape::Cap.volume(d.overlap[i], r) - d.force[i];
    let mut w = 0.0;
    for i in i_max + 1..d.overlap.len() - 1 {
        // Trapezoid between samples i−1 and i, once the ball is on its way out.
        let p0 = if i - 1 == i_max { 0.0 } else { pull(i - 1) };
        w += 0.5 * (p0 + pull(i)) * (d.overlap[i - 1] - d.overlap[i]);
    }
    // The last interval, down to δ = 0 where the pull vanishes.
    let last = d.overlap.len() - 2;
    w + 0.5 * pull(last) * d.overlap[last]
}

#[test]
fn adhesion_dissipates_its_unloading_work_and_weakens_slow_rebounds_most() {
    let ka = 5e7;
    let base = Model::paper(8, 0.5).unwrap();
    let sticky = base.with_effect("adhesion", &[("strength", ka)]).unwrap();
    let m = base.ball_mass();
    let r = base.balls.radius;
    let mut ratios = Vec::new();
    for v in [0.5, 1.0, 2.0, 4.0] {
        let d0 = drop_test(&base, v, Surface::Wall).unwrap();
        let da = drop_test(&sticky, v, Surface::Wall).unwrap();
        // Loading is untouched (the pull acts only while the surfaces separate).
        assert!(
            (da.max_overlap / d0.max_overlap - 1.0).abs() < 1e-9,
            "loading changed: {} vs {}",
            da.max_overlap,
            d0.max_overlap
        );
        let analytic = adhesion_work_cap(ka, r, da.max_overlap);
        let extra = da.dissipated - d0.dissipated;
        let rebound = 0.5 * m * v * v * (d0.restitution.powi(2) - da.restitution.powi(2));
        let curve = adhesion_work_from_curve(&sticky, &da);
        eprintln!(
            "adhesion {v} m/s: e {:.4} -> {:.4}; extra dissipated {extra:.4e} J, ∫k_a δa dδ = {analytic:.4e} J (from the curve {curve:.4e}), rebound energy lost {rebound:.4e} J",
            d0.restitution, da.restitution
        );
        assert!(
            (extra / analytic - 1.0).abs() < 0.01,
            "{v} m/s: extra dissipation {extra} vs {analytic}"
        );
        assert!(
            (curve / analytic - 1.0).abs() < 0.02,
            "{v} m/s: pull from the curve {curve} vs {analytic}"
        );
        assert!(
            (rebound / analytic - 1.0).abs() < 0.02,
            "{v} m/s: rebound energy lost {rebound} vs {analytic}"
        );
        // The rebound loses exactly the adhesive work: e_a² = e² − 2 W_a / (m v²).
        let e_pred = (d0.restitution.powi(2) - 2.0 * analytic / (m * v * v)).sqrt();
        assert!(
            (da.restitution - e_pred).abs() < 1e-3,
            "{v} m/s: e = {} vs predicted {e_pred}",
            da.restitution
        );
        ratios.push(da.restitution / d0.restitution);
    }
    eprintln!("  e_adhesion / e_plain = {ratios:.4?}");
    assert!(
        ratios.windows(2).all(|w| w[0] < w[1]),
        "adhesion must lower e more at low speed: {ratios:?}"
    );
    assert!(ratios[3] - ratios[0] > 0.1, "{ratios:?}");
}

// ---------------------------------------------------------------------------------------
// wall_friction, wall_damping
// ---------------------------------------------------------------------------------------

#[test]
fn wall_friction_and_damping_change_the_ball_wall_law_only() {
    let base = Model::paper(8, 0.5).unwrap();
    let m = base
        .with_effect("wall_friction", &[("friction", 0.45)])
        .unwrap()
        .with_effect("wall_damping", &[])
        .unwrap();
    let p = m.physics().unwrap();
    assert_eq!(p.ball_ball, base.ball_ball, "ball-ball law unchanged");
    assert_eq!(p.ball_wall.tangential.friction(), 0.45);
    assert_eq!(p.ball_ball.tangential.friction(), PAPER_FRICTION);
    match (p.ball_wall.normal, p.ball_ball.normal) {
        (NormalModel::VolumeKelvin { damping: cw, .. }, NormalModel::VolumeKelvin { damping: cb, .. }) => {
            assert_eq!(cw, PAPER_NORMAL_DAMPING_E03);
            assert_eq!(cb, PAPER_NORMAL_DAMPING_E05);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(p.ball_wall.rolling, base.ball_wall.rolling);
    assert_eq!(p.ball_wall.cohesion, base.ball_wall.cohesion);
    // MODEL.md: e = 0.308 at 2 m/s with Ĉn = 1800e6 on the wall; ball-ball stays at 0.506.
    let dw = drop_test(&m, 2.0, Surface::Wall).unwrap();
    let db = drop_test(&m, 2.0, Surface::Ball).unwrap();
    eprintln!(
        "wall_damping: wall e = {:.4} ({:.2} µs), ball e = {:.4}",
        dw.restitution,
        dw.contact_duration * 1e6,
        db.restitution
    );
    assert!((dw.restitution - 0.308).abs() < 0.003, "wall e = {}", dw.restitution);
    assert!(
        (dw.contact_duration * 1e6 - 65.9).abs() < 0.5,
        "wall duration {} µs",
        dw.contact_duration * 1e6
    );
    assert!(
        (db.restitution - 0.506).abs() < 0.003,
        "ball-ball e = {}",
        db.restitution
    );
}

#[test]
fn wall_friction_sets_the_coulomb_limit_of_ball_wall_contacts_in_the_mill() {
    // A lone ball set down at rest without spin on the turning wall of the paper's mill
    // slides (slip 2.26 m/s): its tangential force is the Coulomb limit μ_w F_n of the
    // ball-wall law, and the slider dissipates μ_w F_n |v_t| per second.
    let base = Model::paper(1, 0.5).unwrap();
    for mu_w in [PAPER_FRICTION, 0.45, 0.2] {
        let model = if mu_w == PAPER_FRICTION {
            base.clone()
        } else {
            base.with_effect("wall_friction", &[("friction", mu_w)]).unwrap()
        };
        let (r, rv) = (model.balls.radius, model.mill.vial_radius);
        let mut sim = on_the_wall(model, 0.0, Some(0.0));
        sim.run_steps(300).unwrap(); // the Kelvin element relaxes to the slip limit (τ = 27 µs)
        let s0 = sim.ledger().dissipated_tangential_slider;
        let (mut expected, mut worst) = (0.0, 0.0f64);
        let dt = sim.physics().dt;
        for _ in 0..700 {
            sim.step().unwrap();
            let rec = *sim.contacts().get(0, WALL).expect("on the wall");
            let (p, v, w) = (sim.balls.pos[0], sim.balls.vel[0], sim.balls.spin[0]);
            let n = p / p.norm();
            let t = Vector2::new(-n.y, n.x);
            let delta = rec.overlap;
            let v_t = v.dot(&t) + (r - 0.5 * delta) * w
                - sim.physics().mill.wall_speed_relative(sim.time) * (rv + 0.5 * delta);
            let kin = ContactKinematics {
                overlap: delta,
                v_n: v.dot(&n),
                v_t,
                rolling_rate: 0.0,
                radius: r,
                shape: OverlapShape::Cap,
                eff_mass: 0.0,
                relax: 1.0,
            };
            let (f_n, _) = sim.physics().ball_wall.normal.force(&kin);
            assert!(rec.state.sliding, "the ball must slide");
            assert!(rec.state.xi * v_t > 0.0, "friction opposes the slip");
            worst = worst.max((PAPER_TANGENTIAL_STIFFNESS * rec.state.xi.abs() / (mu_w * f_n) - 1.0).abs());
            expected += mu_w * f_n * v_t.abs() * dt;
        }
        let slider = sim.ledger().dissipated_tangential_slider - s0;
        eprintln!("wall_friction μ_w={mu_w}: max |K_t ξ/(μ_w F_n) − 1| = {worst:.2e}; slider {slider:.5e} J vs Σ μ_w F_n |v_t| dt = {expected:.5e} J");
        assert!(
            worst < 5e-3,
            "|F_t| / F_n differs from μ_w = {mu_w} by {worst} (relative)"
        );
        assert!((slider / expected - 1.0).abs() < 5e-3, "slider {slider} vs {expected}");
    }
}

// ---------------------------------------------------------------------------------------
// Energy audit and checkpoints with effects on
// ---------------------------------------------------------------------------------------

/// Residual of `input = ΔKE + dissipated + Δstored`, the wall's work, the rolling springs'
/// share of the final stored energy, and the ledger.
fn audit(model: Model, revolutions: f64) -> (f64, f64, f64, EnergyLedger) {
    let mut sim = Simulation::new(model).unwrap();
    let ke0 = sim.kinetic_energy();
    let st0 = sim.stored_energy();
    sim.run_steps(sim.steps_for_revolutions(revolutions)).unwrap();
    let l = *sim.ledger();
    let residual = l.work_input() - (sim.kinetic_energy() - ke0) - l.dissipated() - (sim.stored_energy() - st0);
    let r = sim.physics().balls.radius;
    let rolling: f64 = sim
        .contacts()
        .records()
        .iter()
        .map(|c| {
            let law = if c.j == WALL {
                &sim.physics().ball_wall
            } else {
                &sim.physics().ball_ball
            };
            law.stored_energy(c.overlap, r, c.shape, &c.state)
                - law.normal.stored_energy(c.overlap, r, c.shape)
                - law.tangential.stored_energy(&c.state)
        })
        .sum();
    (residual, l.work_wall, rolling, l)
}

#[test]
fn energy_audit_closes_with_each_effect_on() {
    let base = Model::paper(8, 0.5).unwrap();
    let revs = 1.0;
    let (r0, w0, _, _) = audit(base.clone(), revs);
    eprintln!(
        "audit, no effect: residual {r0:.3e} J of wall work {w0:.4} J ({:.2e})",
        r0 / w0
    );
    for e in catalog() {
        let m = base.with_effect(e.name, &[]).unwrap();
        let (res, wall, rolling, l) = audit(m, revs);
        eprintln!("audit, {}: residual {res:.3e} J of wall work {wall:.4} J ({:.2e}, {:.1}× the run without effects); booked: rolling {:.3e} J, cohesion {:.3e} J, body {:.3e} J, other {:.3e} J; rolling springs hold {rolling:.2e} J at the end", e.name, res / wall, (res / wall).abs() / (r0 / w0).abs(), l.dissipated_rolling, l.dissipated_cohesion, l.dissipated_body, l.dissipated_other);
        // Each part books into the category it declares (`Effect::book`) and nowhere else.
        let declared = book_of(e.name).expect("a catalog effect");
        let own = match declared {
            Book::Rolling => Some("rolling"),
            Book::Cohesion => Some("cohesion"),
            Book::Body | Book::Workless => Some("body"),
            Book::Laws => None,
        };
        for (book, v) in [
            ("rolling", l.dissipated_rolling),
            ("cohesion", l.dissipated_cohesion),
            ("body", l.dissipated_body),
            ("other", l.dissipated_other),
        ] {
            if own != Some(book) {
                assert_eq!(v, 0.0, "{}: books {v} J as {book}, not its own", e.name);
            } else if declared == Book::Workless {
                assert!(
                    v.abs() < 1e-12 * wall,
                    "{}: a force that does no work books {v} J as {book}",
                    e.name
                );
            } else {
                assert!(v > 1e-4 * wall, "{}: books {v} J as {book}", e.name);
            }
        }
        assert!(wall > 0.1, "{}: the wall must do work on the charge: {wall}", e.name);
        assert!(
            (res / wall).abs() < 0.01,
            "{}: audit residual {res} J is {:.2e} of the wall's work",
            e.name,
            res / wall
        );
    }
}

#[test]
fn checkpoint_is_bit_exact_with_effects_on() {
    // Effects with contact history (the EPSD2 rolling spring: the catalog's constant torque
    // keeps none), body forces and changed kinematics.
    let mut m = Model::paper(8, 0.5).unwrap();
    m.ball_ball.rolling = RollingModel::Epsd2 { coefficient: 0.02 };
    m.ball_wall.rolling = RollingModel::Epsd2 { coefficient: 0.02 };
    let m = m
        .with_effect("adhesion", &[])
        .unwrap()
        .with_effect("floor_friction", &[])
        .unwrap()
        .with_effect("mill_speed_factor", &[("factor", 0.9)])
        .unwrap();
    let mut straight = Simulation::new(m.clone()).unwrap();
    straight.set_record_events(true);
    let total = straight.steps_for_revolutions(3.0);
    let half = straight.steps_for_revolutions(1.5);
    straight.run_steps(total).unwrap();

    let mut first = Simulation::new(m).unwrap();
    first.set_record_events(true);
    first.run_steps(half).unwrap();
    assert!(
        first.contacts().records().iter().any(|c| c.state.roll != 0.0),
        "the rolling springs must be loaded at the checkpoint"
    );
    let mut events = first.drain_events();
    let bytes = first.checkpoint().unwrap();
    drop(first);
    let mut second = Simulation::restore(&bytes).unwrap();
    assert_eq!(second.physics(), straight.physics());
    second.run_steps(total - half).unwrap();
    events.extend(second.drain_events());

    assert_eq!(straight.balls, second.balls);
    assert_eq!(straight.time.to_bits(), second.time.to_bits());
    assert_eq!(straight.ledger(), second.ledger());
    assert_eq!(straight.contacts(), second.contacts());
    assert_eq!(straight.drain_events(), events);
    assert_eq!(second.summary(), straight.summary());
    assert_eq!(second.summary().revolutions, 3);
    assert!(second.ledger().dissipated_rolling > 0.0 && second.ledger().dissipated_cohesion > 0.0);
    assert!(second.ledger().dissipated_body > 0.0);
    // The whole state, observers included, byte for byte. (`Observers: PartialEq` is not
    // reflexive: a ball within R/2 of the vial centre has its polar angle stored as NaN, and
    // NaN != NaN, so `assert_eq!(observers, observers)` can fail on identical states.)
    assert_eq!(straight.checkpoint().unwrap(), second.checkpoint().unwrap());
}
