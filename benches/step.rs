//! Step throughput on the paper's mill (Fritsch P5, 300 rpm, e = 0.5) with a tumbling
//! charge: 3, 8, 12 and 16 balls, after a warm-up of 3 vial revolutions, with the contact
//! map and event recording on (events drained as a streaming consumer would).
//!
//! `cargo bench --bench step` prints criterion's time per batch of 10 000 steps and its
//! throughput in elements (= steps) per second; the last line per size gives simulated mill
//! seconds per wall second (= steps/s × dt). Floors of the engine issue, one core: 16 balls
//! ≥ 1.5 M steps/s, 8 balls ≥ 4 M steps/s.
//!
//! Further groups: `effect_cost` (a built-in effect against the same effect as
//! expressions), `auto_dt` (simulated seconds per wall second with `dt = "auto"` against
//! dt = 1e-6 s) and `many_balls` (cost per ball-step from 16 to 1000 balls).
//! `batch`: eight paper-model variants per ball count stepped alone and as SIMD lanes of
//! a `Batch` (mill-steps per second; the ratio is the batch's gain per core).
//! `cargo bench --bench step -- auto_dt` runs one group.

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

/// Simulated mill seconds per wall second with the accuracy-controlled time step against
/// the fixed dt = 1e-6 s (issue: ≥ 2× at the stated accuracy). Throughput is in simulated
/// microseconds, so criterion's elements/s divided by 1e6 is simulated s per wall s.
fn bench_auto_time_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("auto_dt");
    group.sample_size(20);
    const SIMULATED: f64 = 0.01; // s per batch
    group.throughput(Throughput::Elements((SIMULATED * 1e6) as u64));
    for n in [3usize, 8, 16] {
        let fixed = Model::paper(n, 0.5).unwrap();
        let choice = pmill_rs::timestep::auto_time_step(&fixed, 0.003, 1e-3).unwrap();
        let auto = Model {
            dt: choice.dt,
            ..fixed.clone()
        };
        for (name, model) in [("fixed_1e-6", fixed), ("auto", auto)] {
            let mut sim = Simulation::new(model).unwrap();
            sim.run_steps(sim.steps_for_revolutions(3.0)).unwrap();
            let steps = (SIMULATED / sim.model().dt).round() as u64;
            group.bench_function(format!("{n}_balls_{name}"), |b| {
                b.iter(|| sim.run_steps(steps).unwrap())
            });
        }
    }
    group.finish();
}

/// Cost per ball-step from 16 to 1000 balls (the broad phase's scaling): 2 mm balls
/// (radius 1 mm) in the P5 vial and in a vial of twice its radius, one batch = 200 steps;
/// throughput in ball-steps, so criterion's time per element is the cost per ball-step.
fn bench_many_balls(c: &mut Criterion) {
    let mut group = c.benchmark_group("many_balls");
    group.sample_size(10);
    const STEPS_PER_BATCH: u64 = 200;
    let base = Model::paper(1, 0.5).unwrap();
    for (vial_scale, n) in [(1.0, 16usize), (1.0, 100), (1.0, 300), (1.0, 600), (2.0, 1000)] {
        let mut m = base.clone();
        m.mill.vial_radius *= vial_scale;
        m.balls.radius = 1e-3;
        m.balls.count = n;
        m.dt = 1e-6f64.min(0.5 * m.max_time_step());
        let mut sim = Simulation::new(m).unwrap();
        sim.run_steps(sim.steps_for_revolutions(1.0)).unwrap();
        group.throughput(Throughput::Elements(STEPS_PER_BATCH * n as u64));
        group.bench_function(format!("{n}_balls_vial_x{vial_scale}"), |b| {
            b.iter(|| sim.run_steps(STEPS_PER_BATCH).unwrap())
        });
    }
    group.finish();
}

/// Eight paper-model variants of `n` balls (e = 0.5 and 0.3, wall damping, wall friction,
/// drag, a slow mill), warmed up 3 revolutions.
fn variants(n: usize) -> Vec<Simulation> {
    let b = Model::paper(n, 0.5).unwrap();
    let h = Model::paper(n, 0.3).unwrap();
    let ms = vec![
        b.clone(),
        h.clone(),
        b.with_effect("wall_damping", &[("normal_damping", 1.5e9)]).unwrap(),
        b.with_effect("wall_friction", &[("friction", 0.3)]).unwrap(),
        b.with_effect("wall_friction", &[("friction", 0.6)]).unwrap(),
        b.with_effect("viscous_drag", &[("coefficient", 0.03)]).unwrap(),
        b.with_effect("mill_speed_factor", &[("factor", 0.95)]).unwrap(),
        h.with_effect("wall_friction", &[("friction", 0.4)]).unwrap(),
    ];
    ms.into_iter()
        .map(|m| {
            let mut s = Simulation::new(m).unwrap();
            s.run_steps(s.steps_for_revolutions(3.0)).unwrap();
            s
        })
        .collect()
}

/// Many mills per step: eight variants stepped one after another as `Simulation`s
/// (`alone_N`) and together as lanes of `Batch`es as wide as this CPU allows (`lanes_N`),
/// dt = 1e-6 s; throughput in mill-steps. The ratio of the two is the batch's gain per core.
fn bench_batch(c: &mut Criterion) {
    use pmill_rs::{Batch, LanePlan};
    const PER_MILL: u64 = 2_500;
    let width = pmill_rs::batch::lane_width();
    let mut group = c.benchmark_group("batch");
    group.throughput(Throughput::Elements(8 * PER_MILL));
    group.sample_size(20);
    for n in [4usize, 8, 12, 16] {
        let start = variants(n);
        group.bench_function(format!("alone_{n}"), |b| {
            b.iter_batched(
                || start.clone(),
                |mut sims| {
                    for s in &mut sims {
                        s.run_steps(PER_MILL).unwrap();
                    }
                    black_box(sims)
                },
                BatchSize::LargeInput,
            )
        });
        group.bench_function(format!("lanes_{n}"), |b| {
            b.iter_batched(
                || {
                    start
                        .chunks(width)
                        .map(|chunk| {
                            let mut batch = Batch::new(chunk.to_vec()).unwrap();
                            for (k, s) in chunk.iter().enumerate() {
                                let plan = LanePlan {
                                    reset_at: None,
                                    record_events_after_reset: false,
                                    until: s.step + PER_MILL,
                                };
                                batch.set_plan(k, plan).unwrap();
                            }
                            batch
                        })
                        .collect::<Vec<_>>()
                },
                |mut batches| {
                    for batch in &mut batches {
                        while batch.advance(u64::MAX) {}
                    }
                    black_box(batches)
                },
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

criterion_group!(
    benches,
    bench_steps,
    bench_batch,
    bench_expression_cost,
    bench_auto_time_step,
    bench_many_balls
);
criterion_main!(benches);
