//! Step throughput on the paper's mill (Fritsch P5, 300 rpm, e = 0.5) with a tumbling
//! charge: 3, 8, 12 and 16 balls, after a warm-up of 3 vial revolutions, with the contact
//! map and event recording on (events drained as a streaming consumer would).
//!
//! `cargo bench --bench step` prints criterion's time per batch of 10 000 steps and its
//! throughput in elements (= steps) per second; the last line per size gives simulated mill
//! seconds per wall second (= steps/s × dt). Floors of the engine issue, one core: 16 balls
//! ≥ 1.5 M steps/s, 8 balls ≥ 4 M steps/s.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use pmill_rs::{Model, Simulation};
use std::hint::black_box;
use std::time::Instant;

const STEPS: u64 = 10_000;

fn warmed(n: usize) -> Simulation {
    let mut sim = Simulation::new(Model::paper(n, 0.5).unwrap()).unwrap();
    sim.set_record_events(true);
    sim.run_steps(sim.steps_for_revolutions(3.0)).unwrap();
    sim.drain_events();
    sim
}

fn bench_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    group.throughput(Throughput::Elements(STEPS));
    group.sample_size(30);
    for n in [3usize, 8, 12, 16] {
        let base = warmed(n);
        let mut sim = base.clone();
        group.bench_function(format!("{n}_balls"), |b| {
            b.iter_batched_ref(
                || (),
                |_| {
                    sim.run_steps(STEPS).unwrap();
                    black_box(sim.drain_events().len())
                },
                BatchSize::SmallInput,
            )
        });
        // One plain timing of a longer stretch, for the simulated-seconds-per-second figure.
        let mut sim = base.clone();
        let steps = 2_000_000;
        let t = Instant::now();
        sim.run_steps(steps).unwrap();
        let wall = t.elapsed().as_secs_f64();
        let rate = steps as f64 / wall;
        println!(
            "step/{n}_balls: {:.2} M steps/s, {:.2} simulated mill seconds per wall second (dt = {:e} s)",
            rate / 1e6,
            rate * sim.model().dt,
            sim.model().dt
        );
    }
    group.finish();
}

/// The cost of a user-defined expression effect against the same effect built in: viscous
/// drag F = −c (v − v_vial) on 8 balls, as the catalog's `viscous_drag` and as the
/// expressions `-c*ux`, `-c*uy` (identical trajectories; see tests).
fn bench_expression_cost(c: &mut Criterion) {
    use pmill_rs::expr::{ExpressionKind, ExpressionSpec};
    let base = Model::paper(8, 0.5).unwrap();
    let builtin = base.with_effect("viscous_drag", &[("coefficient", 0.02)]).unwrap();
    let expression = base
        .with_expression(ExpressionSpec {
            name: "drag".into(),
            kind: ExpressionKind::Body,
            terms: vec!["-c*ux".into(), "-c*uy".into(), "0".into()],
            params: vec![("c".into(), 0.02)],
        })
        .unwrap();
    let mut group = c.benchmark_group("effect_cost");
    group.throughput(Throughput::Elements(STEPS));
    group.sample_size(20);
    for (name, model) in [
        ("none", base),
        ("drag_builtin", builtin),
        ("drag_expression", expression),
    ] {
        let mut sim = Simulation::new(model).unwrap();
        sim.run_steps(sim.steps_for_revolutions(3.0)).unwrap();
        group.bench_function(format!("8_balls_{name}"), |b| b.iter(|| sim.run_steps(STEPS).unwrap()));
    }
    group.finish();
}

criterion_group!(benches, bench_steps, bench_expression_cost);
criterion_main!(benches);
