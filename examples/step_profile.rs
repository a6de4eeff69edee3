//! A plain run for a profiler: `cargo run --release --example step_profile -- 12 2000000`
//! (balls, steps; a tumbling charge after 3 warm-up revolutions, events recorded and drained
//! as a streaming consumer would), then `perf record` on the binary.
use pmill_rs::{Model, Simulation};
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(12, |s| s.parse().expect("balls"));
    let steps: u64 = args.next().map_or(2_000_000, |s| s.parse().expect("steps"));
    let mut sim = Simulation::new(Model::paper(n, 0.5).unwrap()).unwrap();
    sim.set_record_events(true);
    sim.run_steps(sim.steps_for_revolutions(3.0)).unwrap();
    sim.drain_events();
    let t = Instant::now();
    let mut done = 0;
    while done < steps {
        let k = (steps - done).min(20_000);
        sim.run_steps(k).unwrap();
        sim.drain_events();
        done += k;
    }
    let wall = t.elapsed().as_secs_f64();
    println!("{n} balls: {:.3} M steps/s", steps as f64 / wall / 1e6);
}
