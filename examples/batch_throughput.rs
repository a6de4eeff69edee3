//! Mill-steps per second, one core: `cargo run --release --example batch_throughput -- [steps]`.
//!
//! Eight paper-model variants (e = 0.5 and 0.3, wall damping, wall friction, drag, a slow
//! mill) at 4, 8, 12 and 16 balls, dt = 1e-6 s, after a warm-up of 3 vial revolutions:
//! stepped one after another as `Simulation`s, then together as one `Batch` (lanes as wide
//! as this CPU allows), in turn, best of three. The ratio is batched over alone.
use pmill_rs::{Batch, LanePlan, Model, Simulation};
use std::time::Instant;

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

/// A batch of `sims`, each planned to run `steps` more steps.
fn batch_of(sims: &[Simulation], steps: u64) -> Batch {
    let mut b = Batch::new(sims.to_vec()).unwrap();
    for (k, s) in sims.iter().enumerate() {
        let plan = LanePlan {
            reset_at: None,
            record_events_after_reset: false,
            until: s.step + steps,
        };
        b.set_plan(k, plan).unwrap();
    }
    b
}

fn main() {
    let steps: u64 = std::env::args().nth(1).map_or(200_000, |s| s.parse().expect("steps"));
    let width = pmill_rs::batch::lane_width();
    println!("lanes: {width}; {steps} steps per mill");
    let only: Option<usize> = std::env::var("BATCH_ONLY").ok().and_then(|s| s.parse().ok());
    for n in [4usize, 8, 12, 16] {
        if only.is_some_and(|o| o != n) {
            continue;
        }
        let start = variants(n);
        if only.is_some() {
            // For a profiler: the batched run alone, once.
            let mut b = batch_of(&start[..width.min(start.len())], steps);
            while b.advance(u64::MAX) {}
            return;
        }
        let (mut t_alone, mut t_batch) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..3 {
            let mut sims = start.clone();
            let t = Instant::now();
            for s in &mut sims {
                s.run_steps(steps).unwrap();
            }
            t_alone = t_alone.min(t.elapsed().as_secs_f64());
            let t = Instant::now();
            for chunk in start.chunks(width) {
                let mut b = batch_of(chunk, steps);
                while b.advance(u64::MAX) {}
                std::hint::black_box(b.into_simulations());
            }
            t_batch = t_batch.min(t.elapsed().as_secs_f64());
        }
        let mills = start.len() as f64 * steps as f64;
        println!(
            "{n:2} balls: alone {:.2} M mill-steps/s, batched {:.2} M mill-steps/s, ratio {:.2}x",
            mills / t_alone / 1e6,
            mills / t_batch / 1e6,
            t_alone / t_batch
        );
    }
}
