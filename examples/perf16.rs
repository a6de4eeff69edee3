use pmill_rs::{Model, Simulation};
fn main() {
    let n: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(16);
    let m = Model::paper(n, 0.5).unwrap();
    let mut sim = Simulation::new(m).unwrap();
    sim.set_record_events(true);
    sim.run_steps(sim.steps_for_revolutions(3.0)).unwrap();
    let steps = 3_000_000;
    let t = std::time::Instant::now();
    for _ in 0..30 { sim.run_steps(steps / 30).unwrap(); sim.drain_events(); }
    let el = t.elapsed().as_secs_f64();
    println!("N={n}: {:.3e} steps/s, contacts now {}", steps as f64 / el, sim.contacts().len());
}
