//! Many mills per step: every lane of a [`Batch`] must give, bit for bit, what a
//! [`Simulation`] gives for that mill alone — state, events, energy books, contact map,
//! departures, maps, histograms — whatever the lane width, the other lanes, the frame, the
//! effects, and when each lane stops. The text compared is each value's `Debug` print
//! (Rust prints an `f64` with the shortest digits that read back to the same bits).

use pmill_rs::batch::{lane_refusal, lane_width};
use pmill_rs::params::{DepartureRule, Frame};
use pmill_rs::{Batch, LanePlan, Model, PmillError, Simulation};

/// Everything a user can read from a simulation, as text.
fn digest(sim: &Simulation, events: &[pmill_rs::CollisionEvent]) -> String {
    let mut text = format!("{events:?}");
    text.push_str(&format!("{:?} {:?} {:?}", sim.balls, sim.time, sim.step));
    text.push_str(&format!("{:?}", sim.ledger()));
    text.push_str(&format!("{:?}", sim.contacts().records()));
    text.push_str(&format!("{:?}", sim.summary()));
    text.push_str(&format!("{:?}", sim.observers()));
    text.push_str(&format!("{:?}", sim.physics().description()));
    text
}

/// `model` alone: `warmup` steps, observers reset, events recorded, then `steps` more.
fn alone(model: &Model, warmup: u64, steps: u64) -> (String, Option<String>) {
    let mut sim = Simulation::new(model.clone()).unwrap();
    let err = sim.run_steps(warmup).err();
    if let Some(e) = err {
        return (digest(&sim, &[]), Some(e.to_string()));
    }
    sim.reset_observers();
    sim.set_record_events(true);
    let err = sim.run_steps(steps).err().map(|e| e.to_string());
    let events = sim.drain_events();
    (digest(&sim, &events), err)
}

/// The same models as lanes of batches of `width`, each with its own plan, stepped in
/// chunks of `chunk` steps.
fn batched(models: &[Model], plans: &[(u64, u64)], width: usize, chunk: u64) -> Vec<(String, Option<String>)> {
    let mut out = Vec::new();
    for (group, group_plans) in models.chunks(width).zip(plans.chunks(width)) {
        let sims: Vec<Simulation> = group.iter().map(|m| Simulation::new(m.clone()).unwrap()).collect();
        let mut batch = Batch::with_width(sims, width).unwrap();
        for (k, &(warmup, steps)) in group_plans.iter().enumerate() {
            let plan = LanePlan {
                reset_at: Some(warmup),
                record_events_after_reset: true,
                until: warmup + steps,
            };
            batch.set_plan(k, plan).unwrap();
        }
        while batch.advance(chunk) {}
        for (sim, err) in batch.into_simulations() {
            let mut sim = sim;
            let events = sim.drain_events();
            out.push((digest(&sim, &events), err.map(|e| e.to_string())));
        }
    }
    out
}

fn models() -> Vec<Model> {
    let base = Model::paper(8, 0.5).unwrap();
    let mut faster = base.clone();
    faster.mill.arm_speed *= 1.1;
    let mut ramp = base.clone();
    ramp.mill.spin_up_time = 0.01;
    ramp.recording.departure_rule = DepartureRule::Radial;
    let mut fine = base.clone();
    fine.dt = 7e-7;
    vec![
        base.clone(),
        base.with_effect("wall_damping", &[("normal_damping", 1.6e9)]).unwrap(),
        base.with_effect("wall_friction", &[("friction", 0.3)]).unwrap(),
        base.with_effect("viscous_drag", &[("coefficient", 0.05)])
            .unwrap()
            .with_effect("floor_friction", &[("friction", 0.15)])
            .unwrap(),
        base.with_effect("mill_speed_factor", &[("factor", 0.95)]).unwrap(),
        faster,
        ramp,
        fine,
        Model::paper(8, 0.3).unwrap(),
        Model::paper(8, 0.3)
            .unwrap()
            .with_effect("wall_damping", &[("normal_damping", 9e8)])
            .unwrap(),
    ]
}

fn plans(models: &[Model], revolutions: f64) -> Vec<(u64, u64)> {
    models
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let sim = Simulation::new(m.clone()).unwrap();
            // Lanes of different lengths: each stops at its own step.
            let steps = sim.steps_for_revolutions(revolutions * (1.0 + 0.07 * k as f64));
            (sim.steps_for_revolutions(0.25), steps)
        })
        .collect()
}

fn check(models: &[Model], revolutions: f64, widths: &[usize], chunk: u64) {
    let plans = plans(models, revolutions);
    let expected: Vec<_> = models.iter().zip(&plans).map(|(m, &(w, s))| alone(m, w, s)).collect();
    // Not a vacuous comparison: the lone runs have wall and ball-ball events to compare.
    assert!(expected
        .iter()
        .all(|e| e.0.contains("BallWall") && e.0.contains("BallBall")));
    for &width in widths {
        let got = batched(models, &plans, width, chunk);
        assert_eq!(got.len(), expected.len());
        for (k, (g, e)) in got.iter().zip(&expected).enumerate() {
            assert_eq!(g.1, e.1, "lane {k} at width {width}: errors differ");
            assert!(
                g.0 == e.0,
                "lane {k} at width {width}: the batched run left the lone run's bits"
            );
        }
    }
}

fn widths() -> Vec<usize> {
    let mut w = vec![1];
    for x in [4, 8] {
        if x <= lane_width() {
            w.push(x);
        }
    }
    w
}

#[test]
fn lanes_equal_lone_runs_in_the_rotating_frame() {
    check(&models(), 0.6, &widths(), 20_000);
}

#[test]
fn lanes_equal_lone_runs_in_the_lab_frame() {
    let ms: Vec<Model> = models()
        .into_iter()
        .take(6)
        .map(|mut m| {
            m.frame = Frame::Lab;
            m
        })
        .collect();
    check(&ms, 0.5, &widths(), 7_777);
}

#[test]
fn lanes_equal_lone_runs_at_other_ball_counts() {
    for n in [3, 16] {
        let base = Model::paper(n, 0.5).unwrap();
        let ms = vec![
            base.clone(),
            base.with_effect("wall_friction", &[("friction", 0.45)]).unwrap(),
            base.with_effect("viscous_drag", &[("coefficient", 0.02)]).unwrap(),
        ];
        check(&ms, 0.3, &widths(), 50_000);
    }
}

#[test]
fn a_diverging_lane_stops_with_its_error_and_the_others_go_on() {
    let base = Model::paper(8, 0.5).unwrap();
    // A divergence guard far tighter than any real overlap: the first impact trips it.
    let mut bad = base.clone();
    bad.recording.max_overlap_fraction = 1e-4;
    let ms = vec![
        base.clone(),
        bad.clone(),
        base.with_effect("wall_friction", &[("friction", 0.4)]).unwrap(),
    ];
    let lone = alone(&bad, 0, 20_000);
    let lone_err = lone.1.clone().expect("the lone run diverges");
    let plans = vec![(10, 20_000), (0, 20_000), (10, 20_000)];
    for width in widths().into_iter().filter(|&w| w >= 4) {
        let got = batched(&ms, &plans, width, 1_000);
        assert_eq!(
            got[1].1.as_deref(),
            Some(lone_err.as_str()),
            "the diverging lane's error"
        );
        assert!(got[1].0 == lone.0, "the diverging lane's state at its error");
        for k in [0, 2] {
            let e = alone(&ms[k], plans[k].0, plans[k].1);
            assert!(e.1.is_none() && got[k].1.is_none(), "lane {k} must not fail");
            assert!(got[k].0 == e.0, "lane {k} left its lone run");
        }
    }
}

#[test]
fn refuses_what_a_lane_cannot_take_and_says_why() {
    let base = Model::paper(8, 0.5).unwrap();
    let rolling = base
        .with_effect("rolling_resistance", &[("coefficient", 0.02)])
        .unwrap();
    let sim = Simulation::new(rolling.clone()).unwrap();
    assert!(lane_refusal(&sim).unwrap().contains("rolling"));
    let err = Batch::new(vec![Simulation::new(base.clone()).unwrap(), sim])
        .err()
        .unwrap();
    assert!(matches!(err, PmillError::InvalidParameter { .. }), "{err}");
    // A width without a kernel of its own is rounded down: two mills at width 2 are too many
    // for the one-lane kernel, and say so instead of panicking.
    let two = vec![
        Simulation::new(base.clone()).unwrap(),
        Simulation::new(base.clone()).unwrap(),
    ];
    let err = Batch::with_width(two, 2).err().unwrap();
    assert!(err.to_string().contains("1 to 1"), "{err}");
    let other = Simulation::new(Model::paper(6, 0.5).unwrap()).unwrap();
    let err = Batch::new(vec![Simulation::new(base).unwrap(), other]).err().unwrap();
    assert!(err.to_string().contains("ball count"), "{err}");
}
