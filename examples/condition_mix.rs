//! The mill conditions a diagnosis simulates, timed one after another on one thread:
//! `cargo run --release --example condition_mix -- 25` (vial revolutions per run; default
//! 25, a diagnosis' 5 of warm-up and 20 recorded). The paper's model at 300 rpm with 4 to
//! 16 balls, the filling sweep of `benches/diagnose_bench.py`; prints each run's steps per
//! second and the total wall time, the figure a diagnosis' time is made of.
use pmill_rs::{Model, Simulation};
use std::time::Instant;

fn main() {
    let revolutions: f64 = std::env::args()
        .nth(1)
        .map_or(25.0, |s| s.parse().expect("revolutions"));
    let mut total = 0.0;
    for n in 4..=16 {
        let mut sim = Simulation::new(Model::paper(n, 0.5).unwrap()).unwrap();
        let steps = sim.steps_for_revolutions(revolutions);
        let t = Instant::now();
        sim.run_steps(steps).unwrap();
        let wall = t.elapsed().as_secs_f64();
        total += wall;
        println!("{n:2} balls: {:.3} M steps/s", steps as f64 / wall / 1e6);
    }
    println!("total {total:.3} s");
}
