//! Golden runs: the step pipeline must give bit-identical results when it is restructured
//! for speed or clarity. Each case runs a fixed model for a fixed number of steps and hashes
//! everything a user can read afterwards — every ball's state, the energy ledger, the
//! contact map (with its spring states), the drained collision events and the summary — as
//! their `Debug` text (Rust prints an `f64` with the shortest digits that read back to the
//! same bits, so equal text means equal bits).
//!
//! The digests were recorded from the engine before the step was restructured (commit
//! 4b5187e); [`GOLDEN`] was re-recorded once since, when the energy books were split,
//! with [`GOLDEN_STATE`] (the physical state alone) unchanged. A change that alters floating-point results on purpose (a different summation
//! order, a new integrator) must say so and re-record them with
//! `PMILL_GOLDEN_PRINT=1 cargo test --release --test golden -- --nocapture`; a change that
//! is meant to be a pure refactor must leave them alone.

use pmill_rs::expr::{ExpressionKind, ExpressionSpec};
use pmill_rs::laws::RollingModel;
use pmill_rs::params::{DepartureRule, Frame};
use pmill_rs::{Model, Simulation};

/// FNV-1a, 64 bit: a stable hash with no dependency (std's hasher may change between
/// releases).
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn digest(model: Model, steps: u64) -> (u64, usize) {
    let mut sim = Simulation::new(model).unwrap();
    sim.set_record_events(true);
    let mut text = String::new();
    let mut events = 0;
    let chunk = steps / 4;
    for _ in 0..4 {
        sim.run_steps(chunk).unwrap();
        let ev = sim.drain_events();
        events += ev.len();
        text.push_str(&format!("{ev:?}"));
    }
    text.push_str(&format!("{:?}", sim.balls));
    text.push_str(&format!("{:?} {:?}", sim.time, sim.step));
    text.push_str(&format!("{:?}", sim.ledger()));
    text.push_str(&format!("{:?}", sim.contacts().records()));
    text.push_str(&format!("{:?}", sim.summary()));
    text.push_str(&format!("{:?}", sim.observers()));
    (fnv1a(text.as_bytes()), events)
}

/// The physical state alone, without the energy books: balls, time, every contact's pair,
/// overlap and spring state, and each drained event's kinematics, forces and the normal
/// and tangential dissipation, plus the ledger's work terms and those dissipations. A
/// change of the books (a new category split from another) leaves it alone while it
/// re-records [`GOLDEN`].
fn state_digest(model: Model, steps: u64) -> u64 {
    let mut sim = Simulation::new(model).unwrap();
    sim.set_record_events(true);
    let mut text = String::new();
    let chunk = steps / 4;
    for _ in 0..4 {
        sim.run_steps(chunk).unwrap();
        for e in sim.drain_events() {
            text.push_str(&format!(
                "{:?} {} {} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?};",
                e.kind,
                e.ball_i,
                e.ball_j,
                e.start_time,
                e.duration,
                e.impact_x,
                e.impact_y,
                e.impact_normal_speed,
                e.impact_tangential_speed,
                e.max_overlap,
                e.peak_normal_force,
                e.dissipation.normal,
                e.dissipation.tangential_dashpot,
                e.dissipation.tangential_slider
            ));
        }
    }
    text.push_str(&format!("{:?} {:?} {:?}", sim.balls, sim.time, sim.step));
    for r in sim.contacts().records() {
        text.push_str(&format!(
            "{} {} {:?} {:?} {:?} {:?};",
            r.i, r.j, r.state, r.last_step, r.overlap, r.shape
        ));
    }
    let l = sim.ledger();
    text.push_str(&format!(
        "{:?} {:?} {:?} {:?} {:?} {:?}",
        l.work_wall,
        l.work_pseudo,
        l.work_body,
        l.dissipated_normal,
        l.dissipated_tangential_dashpot,
        l.dissipated_tangential_slider
    ));
    fnv1a(text.as_bytes())
}

fn cases() -> Vec<(&'static str, Model, u64)> {
    let paper8 = Model::paper(8, 0.5).unwrap();
    let steps = Simulation::new(paper8.clone()).unwrap().steps_for_revolutions(1.5);

    let mut lab = Model::paper(8, 0.5).unwrap();
    lab.frame = Frame::Lab;

    // The rolling part is EPSD2, set directly: the catalog's rolling resistance was EPSD2
    // when the digests were recorded (it is a constant torque now: `rolling_torque_8`).
    let mut effects = Model::paper(8, 0.5).unwrap();
    effects.ball_ball.rolling = RollingModel::Epsd2 { coefficient: 0.02 };
    effects.ball_wall.rolling = RollingModel::Epsd2 { coefficient: 0.02 };
    let effects = effects
        .with_effect("adhesion", &[])
        .unwrap()
        .with_effect("viscous_drag", &[("coefficient", 0.02)])
        .unwrap()
        .with_effect("wall_damping", &[])
        .unwrap()
        .with_effect("floor_friction", &[])
        .unwrap();

    let mut hertz_lab = Model::paper(12, 0.5)
        .unwrap()
        .with_effect("hertz", &[])
        .unwrap()
        .with_effect("mill_speed_factor", &[("factor", 0.95)])
        .unwrap();
    hertz_lab.frame = Frame::Lab;
    hertz_lab.mill.spin_up_time = 0.02;
    hertz_lab.recording.departure_rule = DepartureRule::Radial;

    let expressions = Model::paper(6, 0.5)
        .unwrap()
        .with_expression(ExpressionSpec {
            name: "drag".into(),
            kind: ExpressionKind::Body,
            terms: vec!["-c*ux".into(), "-c*uy".into(), "-0.0000001*spin".into()],
            params: vec![("c".into(), 0.01)],
        })
        .unwrap()
        .with_expression(ExpressionSpec {
            name: "soft".into(),
            kind: ExpressionKind::Contact,
            terms: vec!["-0.05*fn*wall".into(), "0".into()],
            params: vec![],
        })
        .unwrap();

    // Many small balls: the sort-and-sweep broad phase (more than 48 balls).
    let small = Model::paper(1, 0.5).unwrap();
    let mut small = Model { dt: 2e-7, ..small };
    small.balls.radius = 1.5e-3;
    small.balls.count = 120;
    small.validate().unwrap();

    // The catalog's rolling resistance (a constant torque), beside a wall friction.
    let rolling_torque = Model::paper(8, 0.5)
        .unwrap()
        .with_effect("rolling_resistance", &[("coefficient", 0.05)])
        .unwrap()
        .with_effect("wall_friction", &[("friction", 0.3)])
        .unwrap();

    vec![
        ("paper_8_rotating", paper8, steps),
        ("paper_8_lab", lab, steps),
        ("effects_8", effects, steps),
        ("hertz_12_lab_spin_up_radial", hertz_lab, steps),
        ("expressions_6", expressions, steps),
        ("small_120_sweep", small, 200_000),
        ("rolling_torque_8", rolling_torque, steps),
    ]
}

/// (case, digest, events), re-recorded when the rolling, cohesion and body dissipation got
/// books of their own (ledger and event fields); the physical state is the same bit for
/// bit as at 4b5187e ([`GOLDEN_STATE`]). `rolling_torque_8` was added, the others left
/// alone, when the catalog's rolling resistance became a constant torque.
const GOLDEN: [(&str, u64, usize); 7] = [
    ("paper_8_rotating", 0x228a98bc6d575118, 647),
    ("paper_8_lab", 0xb29d72f95cdda127, 642),
    ("effects_8", 0x032e3092425f4da1, 260),
    ("hertz_12_lab_spin_up_radial", 0x6de7bf6f3a8f5b2f, 1197),
    ("expressions_6", 0x0d34b0992ac3dd6e, 422),
    ("small_120_sweep", 0x7b90759add96a5af, 5950),
    ("rolling_torque_8", 0xbe322b088d4ebbe4, 812),
];

#[test]
fn golden_runs_are_bit_identical() {
    let print = std::env::var_os("PMILL_GOLDEN_PRINT").is_some();
    let mut failed = Vec::new();
    for ((name, model, steps), (gname, want, want_events)) in cases().into_iter().zip(GOLDEN) {
        assert_eq!(name, gname);
        let (got, events) = digest(model, steps);
        if print {
            println!("    (\"{name}\", 0x{got:016x}, {events}),");
        }
        if (got, events) != (want, want_events) {
            failed.push(format!(
                "{name}: digest 0x{got:016x} with {events} events, recorded 0x{want:016x} with {want_events}"
            ));
        }
    }
    assert!(
        failed.is_empty() || print,
        "results changed bit for bit:\n{}",
        failed.join("\n")
    );
}

/// (case, [`state_digest`]), recorded at commit 4b5187e (the engine before the step was
/// restructured), before the rolling, cohesion and body dissipation got books of their own;
/// `rolling_torque_8` since the catalog's rolling resistance became a constant torque.
const GOLDEN_STATE: [(&str, u64); 7] = [
    ("paper_8_rotating", 0x0508e6fa77761261),
    ("paper_8_lab", 0xd73b194ea97d1bb0),
    ("effects_8", 0xf942da2f30ca9896),
    ("hertz_12_lab_spin_up_radial", 0x20f63225409e3154),
    ("expressions_6", 0x3d33de5a737fab61),
    ("small_120_sweep", 0x30ee08e94c384a65),
    ("rolling_torque_8", 0xb5d6b4396417409e),
];

#[test]
fn golden_physical_state_is_bit_identical() {
    let print = std::env::var_os("PMILL_GOLDEN_PRINT").is_some();
    let mut failed = Vec::new();
    for ((name, model, steps), (gname, want)) in cases().into_iter().zip(GOLDEN_STATE) {
        assert_eq!(name, gname);
        let got = state_digest(model, steps);
        if print {
            println!("    (\"{name}\", 0x{got:016x}),");
        }
        if got != want {
            failed.push(format!("{name}: state digest 0x{got:016x}, recorded 0x{want:016x}"));
        }
    }
    assert!(
        failed.is_empty() || print,
        "physical state changed bit for bit:\n{}",
        failed.join("\n")
    );
}
