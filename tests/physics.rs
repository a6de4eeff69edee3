//! Physics verification of the engine: reference numbers, energy audits, conservation
//! laws, frame consistency, contact history, determinism and checkpoints.

use nalgebra::Vector2;
use pmill_rs::droptest::{drop_test, Surface};
use pmill_rs::effects::BodyForce;
use pmill_rs::laws::TangentialModel;
use pmill_rs::params::Frame;
use pmill_rs::{Model, PmillError, Simulation, WALL};

/// MODEL.md's drop-test table (independent fine-step integration): damping, speed, e,
/// duration (µs), max overlap (µm).
const DROP_TABLE: [(f64, f64, f64, f64, f64); 5] = [
    (0.5, 0.5, 0.610, 97.7, 12.2),
    (0.5, 1.0, 0.558, 78.1, 18.2),
    (0.5, 2.0, 0.506, 62.5, 27.1),
    (0.5, 4.0, 0.454, 50.1, 40.0),
    (0.3, 2.0, 0.308, 65.9, 19.4),
];

#[test]
fn drop_test_matches_model_md_table() {
    for (e_preset, v, e_ref, dur_ref, ov_ref) in DROP_TABLE {
        let m = Model::paper(8, e_preset).unwrap();
        for surface in [Surface::Wall, Surface::Ball] {
            let d = drop_test(&m, v, surface).unwrap();
            assert!(
                (d.restitution - e_ref).abs() <= 0.003,
                "{surface:?} e at {v} m/s: {} vs {e_ref}",
                d.restitution
            );
            assert!(
                (d.contact_duration * 1e6 - dur_ref).abs() <= 0.5,
                "{surface:?} duration at {v} m/s: {} µs vs {dur_ref}",
                d.contact_duration * 1e6
            );
            // The table's overlap is for the flat wall; ball-ball overlaps are shared by two lenses.
            if surface == Surface::Wall {
                assert!(
                    (d.max_overlap * 1e6 - ov_ref).abs() <= 0.2,
                    "overlap at {v} m/s: {} µm vs {ov_ref}",
                    d.max_overlap * 1e6
                );
            }
            // Energy: ½ m_eff v² (1 − e²) is what the dashpot took.
            let m_eff = if surface == Surface::Wall {
                m.ball_mass()
            } else {
                0.5 * m.ball_mass()
            };
            let lost = 0.5 * m_eff * v * v * (1.0 - d.restitution * d.restitution);
            assert!(
                (d.dissipated - lost).abs() < 0.01 * lost,
                "dissipated {} vs {lost}",
                d.dissipated
            );
        }
    }
}

#[test]
fn drop_test_restitution_at_paper_step_is_accurate() {
    // The integrator requirement: e within 0.003 of 0.506 at dt = 1e-6 s (symplectic Euler: 0.496).
    let m = Model::paper(8, 0.5).unwrap();
    let d = drop_test(&m, 2.0, Surface::Wall).unwrap();
    assert!((d.restitution - 0.506).abs() < 0.003, "{}", d.restitution);
    // And it holds at twice the step.
    let mut m2 = m.clone();
    m2.dt = 2e-6;
    let d2 = drop_test(&m2, 2.0, Surface::Wall).unwrap();
    assert!((d2.restitution - 0.506).abs() < 0.003, "{}", d2.restitution);
}

fn audit(model: Model, revolutions: f64) -> (f64, f64) {
    let mut sim = Simulation::new(model).unwrap();
    let ke0 = sim.kinetic_energy();
    let st0 = sim.stored_energy();
    let n = sim.steps_for_revolutions(revolutions);
    sim.run_steps(n).unwrap();
    let l = *sim.ledger();
    let residual = l.work_input() - (sim.kinetic_energy() - ke0) - l.dissipated() - (sim.stored_energy() - st0);
    (residual, l.work_wall)
}

#[test]
fn energy_audit_closes_and_shrinks_with_dt() {
    let coarse = Model::paper(8, 0.5).unwrap();
    let mut fine = coarse.clone();
    fine.dt = 1e-7;
    let (r1, w1) = audit(coarse, 1.0);
    let (r2, w2) = audit(fine, 1.0);
    assert!(
        w1 > 0.1 && w2 > 0.1,
        "the wall must do work on a tumbling charge: {w1} {w2}"
    );
    let (rel1, rel2) = ((r1 / w1).abs(), (r2 / w2).abs());
    assert!(rel1 < 0.01, "dt = 1e-6: residual {rel1:.2e} of the wall's work");
    assert!(rel2 < 0.001, "dt = 1e-7: residual {rel2:.2e} of the wall's work");
    assert!(
        rel2 < rel1 / 10.0,
        "residual must shrink with dt: {rel1:.2e} -> {rel2:.2e}"
    );
}

#[test]
fn energy_audit_closes_with_a_body_force_effect() {
    let mut m = Model::paper(8, 0.5).unwrap();
    m.body_forces.push(BodyForce::ViscousDrag { coefficient: 0.05 });
    let mut sim = Simulation::new(m).unwrap();
    let ke0 = sim.kinetic_energy();
    sim.run_steps(sim.steps_for_revolutions(0.5)).unwrap();
    let l = *sim.ledger();
    assert!(
        l.work_body > 0.0,
        "the co-rotating air drags the charge along: {}",
        l.work_body
    );
    assert!(l.dissipated_body > 0.0, "drag dissipates: {}", l.dissipated_body);
    assert_eq!(
        l.dissipated_other, 0.0,
        "no contact expression: nothing booked as other"
    );
    let residual = l.work_input() - (sim.kinetic_energy() - ke0) - l.dissipated() - sim.stored_energy();
    assert!(
        (residual / l.work_wall).abs() < 0.01,
        "residual {residual} of {}",
        l.work_wall
    );
}

fn one_ball(frictionless: bool, damping: f64) -> Model {
    let mut m = Model::paper(1, 0.5).unwrap();
    for law in [&mut m.ball_wall, &mut m.ball_ball] {
        if let pmill_rs::laws::NormalModel::VolumeKelvin { damping: c, .. } = &mut law.normal {
            *c = damping;
        }
        if frictionless {
            law.tangential = TangentialModel::Frictionless;
        }
    }
    m
}

fn jacobi_drift(dt: f64) -> (f64, u64, f64) {
    let mut m = one_ball(true, 0.0);
    m.dt = dt;
    let mut sim = Simulation::new(m.clone()).unwrap();
    sim.set_state(&[Vector2::new(-0.01, 0.005)], &[Vector2::new(0.3, 1.2)], &[5.0])
        .unwrap();
    let omega = m.mill.arm_speed;
    let mass = m.ball_mass();
    let jacobi = |s: &Simulation| {
        let x = s.balls.pos[0] + Vector2::new(m.mill.arm_radius, 0.0);
        s.kinetic_energy() - 0.5 * mass * omega * omega * x.norm_squared() + s.stored_energy()
    };
    let j0 = jacobi(&sim);
    let scale = 0.5 * mass * (omega * m.mill.arm_radius).powi(2); // ~ the energies involved
    let chunk = (0.2 / dt) as u64 / 200;
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        sim.run_steps(chunk).unwrap();
        // Compared between contacts: inside a contact the discrete spring energy carries a
        // phase error of the stiff contact oscillation that depends on where it is sampled.
        if sim.contacts().is_empty() {
            worst = worst.max((jacobi(&sim) - j0).abs() / scale);
        }
    }
    assert_eq!(sim.balls.spin[0], 5.0, "no torque without friction");
    assert!(
        sim.ledger().work_wall.abs() < 1e-12,
        "a frictionless turning wall does no work"
    );
    let o = sim.observers();
    let contacts = o.current.impacts + o.revolutions.iter().map(|t| t.impacts).sum::<u64>();
    (worst, contacts, sim.ledger().dissipated())
}

#[test]
fn jacobi_integral_conserved_without_damping_and_friction() {
    // One ball in the rotating frame at constant Ω: with no dashpot and no friction the wall
    // does no work (its normal force is radial, its motion tangential) and the Jacobi
    // integral E_J = ½ m v² + ½ I ω² − ½ m Ω² |r + L e_x|² + U_spring is constant. The
    // integrator conserves it up to an error that must vanish as dt → 0.
    let (d1, contacts, diss) = jacobi_drift(1e-6);
    let (d2, _, _) = jacobi_drift(5e-7);
    assert!(
        contacts >= 4,
        "the ball must bounce off the wall several times: {contacts}"
    );
    assert_eq!(diss, 0.0);
    assert!(
        d1 < 1e-5,
        "Jacobi integral drifted by {d1:.2e} of the energy scale at dt = 1e-6"
    );
    assert!(d2 < d1 / 2.5, "drift must shrink with dt: {d1:.2e} -> {d2:.2e}");
}

#[test]
fn rotating_and_lab_frames_agree_for_one_ball() {
    // A ball released at rest in the vial frame near the wall: centrifugal force presses it on
    // the turning wall, friction drags it along. Integrated in both frames, its vial-frame
    // trajectory must agree to round-off and integrator differences.
    let mut out = Vec::new();
    for frame in [Frame::Rotating, Frame::Lab] {
        let mut m = one_ball(false, 700e6);
        m.frame = frame;
        let mut sim = Simulation::new(m).unwrap();
        sim.run_steps(80_000).unwrap();
        let (p, v) = sim.vial_frame_state();
        out.push((p[0], v[0], sim.ledger().dissipated()));
    }
    let (pr, vr, dr) = out[0];
    let (pl, vl, dl) = out[1];
    assert!(pr.norm() > 0.02, "the ball should have reached the wall: {pr:?}");
    // Observed: 4.6e-8 m and 2.4e-5 m/s at dt = 1e-6, ten times less at 5e-7: integrator
    // differences between the two forms of the equations, not a model difference.
    assert!((pr - pl).norm() < 2e-7, "positions differ: {pr:?} vs {pl:?}");
    assert!((vr - vl).norm() < 1e-4, "velocities differ: {vr:?} vs {vl:?}");
    assert!(
        (dr - dl).abs() <= 1e-3 * dr.abs().max(1e-9),
        "dissipation differs: {dr} vs {dl}"
    );
}

#[test]
fn free_ball_moves_in_a_straight_line_in_the_lab_during_spin_up() {
    // With Ω ramping up (Euler term on), a ball at rest at the vial centre at t = 0 is at rest
    // in the lab; in the rotating frame its path is r(t) = R(−θ)(L, 0) − (L, 0).
    // This checks the centrifugal, Coriolis and Euler terms together.
    let mut m = one_ball(false, 700e6);
    m.mill.spin_up_time = 0.1;
    let l = m.mill.arm_radius;
    let mut sim = Simulation::new(m.clone()).unwrap();
    sim.set_state(&[Vector2::zeros()], &[Vector2::zeros()], &[0.0]).unwrap();
    sim.run_steps(30_000).unwrap();
    assert!(sim.contacts().is_empty());
    let theta = m.mill.arm_angle(sim.time);
    let (s, c) = theta.sin_cos();
    let expected = Vector2::new(c * l, -s * l) - Vector2::new(l, 0.0);
    let got = sim.balls.pos[0];
    assert!(expected.norm() > 0.01, "test must move the ball appreciably");
    assert!((got - expected).norm() < 1e-8, "got {got:?}, expected {expected:?}");
}

#[test]
fn tangential_spring_persists_and_resets_on_separation() {
    let m = Model::paper(1, 0.5).unwrap();
    let mut sim = Simulation::new(m).unwrap();
    // Place the ball on the wall at the bottom of the vial (+x), at rest.
    let x0 = Vector2::new(0.032 - 0.00635 + 1e-6, 0.0);
    sim.set_state(&[x0], &[Vector2::zeros()], &[0.0]).unwrap();
    sim.run_steps(50).unwrap();
    let xi1 = sim.contacts().get(0, WALL).expect("in contact").state.xi;
    sim.run_steps(50).unwrap();
    let rec = sim.contacts().get(0, WALL).expect("still in contact");
    assert_ne!(xi1, 0.0, "the turning wall loads the spring");
    assert_ne!(rec.state.xi, xi1, "the spring state carries over and evolves");
    assert_eq!(
        sim.observers().current.impacts,
        0,
        "one continuing contact, no event yet"
    );
    // Lift the ball off the wall: the contact ceases and becomes one event.
    let v = sim.balls.vel[0];
    sim.set_state(&[Vector2::zeros()], &[v], &[0.0]).unwrap();
    sim.step().unwrap();
    assert!(sim.contacts().get(0, WALL).is_none());
    assert_eq!(sim.observers().current.impacts, 1);
    // Back on the wall: a fresh contact with a fresh spring (one step of slip, not the old ξ).
    sim.set_state(&[x0], &[Vector2::zeros()], &[0.0]).unwrap();
    sim.step().unwrap();
    let fresh = sim.contacts().get(0, WALL).expect("new contact").state.xi;
    assert!(
        fresh.abs() < xi1.abs(),
        "fresh spring {fresh} should start near zero (old {xi1})"
    );
}

fn run_events(model: &Model, steps: u64) -> (Simulation, Vec<pmill_rs::CollisionEvent>) {
    let mut sim = Simulation::new(model.clone()).unwrap();
    sim.set_record_events(true);
    sim.run_steps(steps).unwrap();
    let ev = sim.drain_events();
    (sim, ev)
}

#[test]
fn determinism() {
    let m = Model::paper(10, 0.5).unwrap();
    let (a, ea) = run_events(&m, 40_000);
    let (b, eb) = run_events(&m, 40_000);
    assert!(!ea.is_empty());
    assert_eq!(ea, eb);
    assert_eq!(a.balls, b.balls);
    assert_eq!(a.ledger(), b.ledger());
    assert_eq!(a.observers(), b.observers());
}

#[test]
fn checkpoint_is_bit_exact() {
    // 10 revolutions straight equals 5, save, load, 5 more — bit for bit.
    let m = Model::paper(8, 0.5).unwrap();
    let mut straight = Simulation::new(m.clone()).unwrap();
    straight.set_record_events(true);
    let total = straight.steps_for_revolutions(10.0);
    let half = straight.steps_for_revolutions(5.0);
    straight.run_steps(total).unwrap();

    let mut first = Simulation::new(m).unwrap();
    first.set_record_events(true);
    first.run_steps(half).unwrap();
    let mut events = first.drain_events();
    let bytes = first.checkpoint().unwrap();
    drop(first);
    let mut second = Simulation::restore(&bytes).unwrap();
    second.run_steps(total - half).unwrap();
    events.extend(second.drain_events());

    assert_eq!(straight.balls, second.balls);
    assert_eq!(straight.time.to_bits(), second.time.to_bits());
    assert_eq!(straight.ledger(), second.ledger());
    assert_eq!(straight.observers(), second.observers());
    assert_eq!(straight.contacts(), second.contacts());
    assert_eq!(straight.drain_events(), events);
    assert_eq!(second.summary().revolutions, 10);
}

#[test]
fn corrupt_checkpoint_is_an_error() {
    assert!(matches!(
        Simulation::restore(b"nonsense"),
        Err(PmillError::Checkpoint(_))
    ));
    let sim = Simulation::new(Model::paper(3, 0.5).unwrap()).unwrap();
    let mut bytes = sim.checkpoint().unwrap();
    bytes.truncate(bytes.len() / 2);
    assert!(matches!(Simulation::restore(&bytes), Err(PmillError::Checkpoint(_))));
}

#[test]
fn divergence_names_step_and_ball() {
    let mut m = Model::paper(8, 0.5).unwrap();
    m.recording.max_overlap_fraction = 1e-4; // trips on the first real collision
    let mut sim = Simulation::new(m).unwrap();
    sim.set_record_events(true);
    let err = sim.run_steps(200_000).unwrap_err();
    match &err {
        PmillError::Diverged { step, ball, .. } => {
            assert!(*step > 0 && *ball < 8);
            let msg = err.to_string();
            assert!(
                msg.contains(&format!("step {step}")) && msg.contains(&format!("ball {ball}")),
                "{msg}"
            );
        }
        other => panic!("expected Diverged, got {other:?}"),
    }
}

#[test]
fn non_finite_state_stops_at_the_step_naming_the_ball() {
    // A free ball's spin made NaN or infinite touches no force, so only the state guard can
    // see it: the next step must fail naming that step and ball.
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut sim = Simulation::new(Model::paper(8, 0.5).unwrap()).unwrap();
        sim.run_steps(10).unwrap();
        let (pos, vel, mut spin) = (sim.balls.pos.clone(), sim.balls.vel.clone(), sim.balls.spin.clone());
        spin[5] = bad;
        sim.set_state(&pos, &vel, &spin).unwrap();
        match sim.step().unwrap_err() {
            PmillError::Diverged { step, ball, reason, .. } => {
                assert_eq!((step, ball), (11, 5), "{bad}: {reason}");
                assert!(reason.contains("non-finite"), "{bad}: {reason}");
            }
            other => panic!("{bad}: expected Diverged, got {other:?}"),
        }
    }
}

#[test]
fn bad_inputs_are_named() {
    let base = Model::paper(8, 0.5).unwrap();
    type Change = Box<dyn Fn(&mut Model)>;
    let cases: Vec<(&str, Change)> = vec![
        ("ball_radius", Box::new(|m| m.balls.radius = -1.0)),
        ("ball_radius", Box::new(|m| m.balls.radius = 0.05)),
        // A speck of a ball would make a lattice of 10^20 sites: refused before counting them.
        ("ball_radius", Box::new(|m| m.balls.radius = 1e-12)),
        ("ball_radius", Box::new(|m| m.balls.radius = 5e-324)),
        ("ball_density", Box::new(|m| m.balls.density = f64::NAN)),
        ("arm_radius", Box::new(|m| m.mill.arm_radius = 0.0)),
        ("arm_speed", Box::new(|m| m.mill.arm_speed = f64::INFINITY)),
        ("vial_radius", Box::new(|m| m.mill.vial_radius = -0.03)),
        ("n_balls", Box::new(|m| m.balls.count = 0)),
        ("n_balls", Box::new(|m| m.balls.count = 20)),
        ("dt", Box::new(|m| m.dt = 1e-4)),
        ("dt", Box::new(|m| m.dt = 0.0)),
        (
            "ball_wall.friction",
            Box::new(|m| m.ball_wall = pmill_rs::laws::ContactLaw::paper(3250e10, 700e6, 17.3e6, 460.0, -0.1)),
        ),
        (
            "ball_ball.normal_stiffness",
            Box::new(|m| m.ball_ball = pmill_rs::laws::ContactLaw::paper(0.0, 700e6, 17.3e6, 460.0, 0.65)),
        ),
    ];
    for (field, change) in cases {
        let mut m = base.clone();
        change(&mut m);
        let err = m.validate().expect_err(field);
        let msg = err.to_string();
        assert!(msg.contains(&format!("`{field}`")), "{field}: {msg}");
        assert!(Simulation::new(m).is_err());
    }
}

#[test]
fn trajectory_samples_match_state() {
    for frame in [Frame::Rotating, Frame::Lab] {
        let mut m = Model::paper(4, 0.5).unwrap();
        m.frame = frame;
        let mut sim = Simulation::new(m).unwrap();
        sim.set_trajectory_sampling(100);
        sim.run_steps(1000).unwrap();
        let samples = sim.drain_trajectory();
        assert_eq!(samples.len(), 10 * 4);
        let (p, v) = sim.vial_frame_state();
        let last: Vec<_> = samples.iter().filter(|s| s.time == sim.time).collect();
        assert_eq!(last.len(), 4);
        for s in last {
            assert!((s.x - p[s.ball as usize].x).abs() < 1e-15 && (s.vy - v[s.ball as usize].y).abs() < 1e-12);
        }
        assert!(sim.drain_trajectory().is_empty());
    }
}

#[test]
fn auto_time_step_meets_its_own_tolerances() {
    use pmill_rs::timestep::{
        audit_error, auto_time_step, LimitedBy, AUDIT_TOLERANCE, DROP_SPEEDS, RESTITUTION_TOLERANCE,
    };
    let model = Model::paper(8, 0.5).unwrap();
    let c = auto_time_step(&model, RESTITUTION_TOLERANCE, AUDIT_TOLERANCE).unwrap();
    assert!(c.dt <= c.max_time_step && c.dt > 0.1 * c.max_time_step, "{c:?}");
    // Checked afresh, not from the search's own books: the drop tests against a fine step
    // and MODEL.md's e = 0.506 at 2 m/s, and the audit.
    let mut at = model.clone();
    at.dt = c.dt;
    let mut fine = model.clone();
    fine.dt = 1e-8;
    for surface in [Surface::Wall, Surface::Ball] {
        for v in DROP_SPEEDS {
            let (a, b) = (
                drop_test(&at, v, surface).unwrap(),
                drop_test(&fine, v, surface).unwrap(),
            );
            assert!(
                (a.restitution - b.restitution).abs() <= RESTITUTION_TOLERANCE,
                "{surface:?} {v}: {} vs {}",
                a.restitution,
                b.restitution
            );
        }
    }
    assert!((drop_test(&at, 2.0, Surface::Wall).unwrap().restitution - 0.506).abs() < 0.003);
    let audit = audit_error(&at, 1.0, 1.0).unwrap();
    assert!(audit <= AUDIT_TOLERANCE, "audit {audit:.2e} at dt = {:.3e}", c.dt);
    // The candidate before the chosen one failed a tolerance: the choice is the largest.
    // `limited_by` names the test it failed (the paper's 8 balls: the audit).
    if c.tried.len() > 1 {
        let (_, e, a) = c.tried[c.tried.len() - 2];
        assert!(e > RESTITUTION_TOLERANCE || a > AUDIT_TOLERANCE, "{:?}", c.tried);
        let named = if e > RESTITUTION_TOLERANCE {
            LimitedBy::Restitution
        } else {
            LimitedBy::EnergyAudit
        };
        assert_eq!(c.limited_by(), named, "{:?}", c.tried);
    } else {
        assert_eq!(c.limited_by(), LimitedBy::StabilityLimit);
    }
    assert_eq!(c.limited_by(), LimitedBy::EnergyAudit, "{c:?}");
    // A tighter audit asks for a smaller step; the model's own dt plays no part.
    let tight = auto_time_step(&model, RESTITUTION_TOLERANCE, AUDIT_TOLERANCE / 4.0).unwrap();
    assert!(tight.dt < c.dt, "{} vs {}", tight.dt, c.dt);
    let mut other = model.clone();
    other.dt = 5e-7;
    assert_eq!(
        auto_time_step(&other, RESTITUTION_TOLERANCE, AUDIT_TOLERANCE)
            .unwrap()
            .dt,
        c.dt
    );
    assert!(matches!(
        auto_time_step(&model, 0.0, AUDIT_TOLERANCE),
        Err(PmillError::InvalidParameter { ref field, .. }) if field == "restitution_tolerance"
    ));
}

/// What limits `dt="auto"` in a full bed (`timestep` module docs): at 16 balls, the
/// explicit tangential dashpot of many sticking contacts, not the energy booking. At 2e-6 s
/// the paper's model leaves an audit residual far beyond the 1e-3 tolerance; the same
/// run with C_t quartered (contacts otherwise alike) closes it to a few 1e-3, while at 1e-6 s
/// the paper's C_t is within the tolerance. If the dashpot is ever made implicit, the first
/// assertion fails and the docs' explanation is stale.
#[test]
fn tangential_dashpot_limits_the_step_in_a_bed() {
    use pmill_rs::laws::TangentialModel;
    use pmill_rs::timestep::audit_error;
    let audit = |dt: f64, c_t_scale: f64| {
        let mut m = Model::paper(16, 0.5).unwrap();
        m.dt = dt;
        for law in [&mut m.ball_ball, &mut m.ball_wall] {
            if let TangentialModel::KelvinCoulomb { damping, .. } = &mut law.tangential {
                *damping *= c_t_scale;
            }
        }
        audit_error(&m, 1.0, 1.0).unwrap()
    };
    let (paper, quartered, fine) = (audit(2e-6, 1.0), audit(2e-6, 0.25), audit(1e-6, 1.0));
    assert!(paper > 1e-2, "paper's C_t at 2e-6 s: audit {paper:.2e}");
    assert!(
        quartered < 5e-3 && quartered < paper / 5.0,
        "C_t / 4 at 2e-6 s: audit {quartered:.2e} (paper's {paper:.2e})"
    );
    assert!(fine < 1e-3, "paper's C_t at 1e-6 s: audit {fine:.2e}");
}

/// The frame map a₀ + J_r r + J_v v is the frame terms themselves, at any state: during
/// the spin-up (Euler term) and at speed, with a `mill_speed_factor` effect (Ω scaled), and
/// its entries are the textbook ones (Ω² on the diagonal of J_r, ±2Ω off that of J_v).
#[test]
fn frame_map_is_the_frame_terms() {
    use pmill_rs::FreeFlight;
    let mut m = Model::paper(1, 0.5).unwrap();
    m.mill.spin_up_time = 0.5;
    let m = m.with_effect("mill_speed_factor", &[("factor", 0.9)]).unwrap();
    let flight = FreeFlight::new(&m).unwrap();
    let w = 0.9 * m.mill.arm_speed;
    for t in [0.2, 3.0] {
        let (a0, jr, jv) = flight.frame_map(t);
        let mut probe = FreeFlight::new(&m).unwrap();
        for k in 0..20 {
            let f = k as f64;
            let p = Vector2::new(0.02 * (1.3 * f).sin(), 0.02 * (0.7 * f).cos());
            let v = Vector2::new(1.5 * (2.1 * f).cos(), -1.1 * (0.4 * f).sin());
            let (a, _) = probe.acceleration(p, v, 0.0, t);
            let mapped = a0 + jr * p + jv * v;
            assert!((a - mapped).norm() <= 1e-12 * a.norm(), "t = {t}: {a:?} vs {mapped:?}");
        }
        if t > 0.5 {
            let l = m.mill.arm_radius;
            assert!((jr[(0, 0)] - w * w).abs() < 1e-9 * w * w && jr[(0, 1)] == 0.0);
            assert!((jv[(0, 1)] - 2.0 * w).abs() < 1e-12 * w && (jv[(1, 0)] + 2.0 * w).abs() < 1e-12 * w);
            assert!((a0.x - w * w * l).abs() < 1e-12 * w * w * l && a0.y == 0.0);
        } else {
            // Euler term −Ω̇ ẑ × s: J_r gains an antisymmetric part.
            assert!(jr[(1, 0)] != 0.0 && (jr[(1, 0)] + jr[(0, 1)]).abs() < 1e-9 * jr[(1, 0)].abs());
        }
    }
}

/// The free-flight acceleration the analyses subtract is the frame's: centrifugal Ω² s and
/// Coriolis −2Ω ẑ × v with s measured from the mill axis, plus a body effect's force / m,
/// whatever the integration frame; the step's own acceleration of a free ball is the same.
#[test]
fn free_flight_acceleration_is_the_frames_and_the_effects() {
    use pmill_rs::FreeFlight;
    let m = Model::paper(1, 0.5).unwrap();
    let w = m.mill.arm_speed;
    let (l, mass) = (m.mill.arm_radius, m.ball_mass());
    let (p, v) = (Vector2::new(0.01, -0.005), Vector2::new(0.3, 0.7));
    let expect = Vector2::new(w * w * (p.x + l) + 2.0 * w * v.y, w * w * p.y - 2.0 * w * v.x);
    let (a, alpha) = FreeFlight::new(&m).unwrap().acceleration(p, v, 0.0, 1.0);
    assert!((a - expect).norm() < 1e-12 * expect.norm(), "{a:?} vs {expect:?}");
    assert_eq!(alpha, 0.0);
    let mut lab = m.clone();
    lab.frame = Frame::Lab;
    let (a_lab, _) = FreeFlight::new(&lab).unwrap().acceleration(p, v, 0.0, 1.0);
    assert_eq!(a, a_lab);

    // Viscous drag: −c (v − v_vial) / m, v_vial = (k − 1) Ω ẑ × r in the vial frame.
    let c = 0.02;
    let drag = m.with_effect("viscous_drag", &[("coefficient", c)]).unwrap();
    let wall = (m.mill.speed_ratio - 1.0) * w;
    let v_vial = Vector2::new(-p.y, p.x) * wall;
    let (a_drag, _) = FreeFlight::new(&drag).unwrap().acceleration(p, v, 0.0, 1.0);
    let want = expect - (v - v_vial) * (c / mass);
    assert!((a_drag - want).norm() < 1e-12 * want.norm(), "{a_drag:?} vs {want:?}");

    // The step's acceleration of a ball in free flight at rest in the vial centre region:
    // predicted velocity = velocity for a ball whose acceleration is the frame's alone.
    let mut one = Model::paper(1, 0.5).unwrap();
    one.dt = 1e-7;
    let sim = Simulation::new(one.clone()).unwrap();
    let (a_step, _) =
        FreeFlight::new(&one)
            .unwrap()
            .acceleration(sim.balls.pos[0], sim.balls.vel[0], sim.balls.spin[0], 0.0);
    assert_eq!(sim.balls.acc[0], a_step);
}
