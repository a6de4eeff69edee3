//! Sensitivity of the slip factor to the departure definition's re-arm angle
//! (`cargo run --release --example departures`; 30 counted revolutions per cell).
use pmill_rs::{Model, Simulation};
fn main() {
    for e in [0.5, 0.3] {
        for n in [4usize, 5, 8, 12, 14, 16] {
            let mut line = format!("e={e} N={n:2}:");
            for deg in [0.0f64, 45.0, 90.0, 135.0] {
                let mut m = Model::paper(n, e).unwrap();
                m.recording.departure_rearm_time = 0.0;
                m.recording.departure_rearm_angle = deg.to_radians();
                let mut sim = Simulation::new(m).unwrap();
                sim.run_steps(sim.steps_for_revolutions(5.0)).unwrap();
                sim.reset_observers();
                sim.run_steps(sim.steps_for_revolutions(30.0)).unwrap();
                let s = sim.summary();
                line += &format!("  {deg:3.0}°: {:+.3}±{:.3}", s.slip_factor.value, s.slip_factor.stderr);
            }
            println!("{line}");
        }
    }
}
