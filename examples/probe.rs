use pmill_rs::droptest::{drop_test, Surface};
use pmill_rs::{Model, Simulation};
fn main() {
    for (c, v) in [(0.5, 0.5), (0.5, 1.0), (0.5, 2.0), (0.5, 4.0), (0.3, 2.0)] {
        let m = Model::paper(8, c).unwrap();
        let d = drop_test(&m, v, Surface::Wall).unwrap();
        let b = drop_test(&m, v, Surface::Ball).unwrap();
        println!(
            "e={c} v={v}: e={:.4} dur={:.2}us ov={:.2}um F={:.1} | ball e={:.4} dur={:.2}",
            d.restitution,
            d.contact_duration * 1e6,
            d.max_overlap * 1e6,
            d.peak_force,
            b.restitution,
            b.contact_duration * 1e6
        );
    }
    for dt in [1e-6, 1e-7] {
        let mut m = Model::paper(8, 0.5).unwrap();
        m.dt = dt;
        let mut sim = Simulation::new(m).unwrap();
        let ke0 = sim.kinetic_energy();
        let n = sim.steps_for_revolutions(1.0);
        let t = std::time::Instant::now();
        sim.run_steps(n).unwrap();
        let el = t.elapsed().as_secs_f64();
        let l = *sim.ledger();
        let res = l.work_input() - (sim.kinetic_energy() - ke0) - l.dissipated() - sim.stored_energy();
        println!("dt={dt:e}: steps/s={:.3e} wall={:.5} pseudo={:.5} dKE={:.5} diss={:.5} stored={:.2e} residual={:.3e} rel={:.3e}", n as f64/el, l.work_wall, l.work_pseudo, sim.kinetic_energy()-ke0, l.dissipated(), sim.stored_energy(), res, res/l.work_wall);
    }
    {
        let mut sim = Simulation::new(Model::paper(8, 0.5).unwrap()).unwrap();
        sim.set_record_events(true);
        sim.run_steps(sim.steps_for_revolutions(5.0)).unwrap();
        let ev = sim.drain_events();
        let neg_s = ev.iter().filter(|e| e.dissipation.tangential_slider < -1e-12).count();
        let neg_d = ev.iter().filter(|e| e.dissipation.tangential_dashpot < -1e-12).count();
        let worst = ev
            .iter()
            .map(|e| e.dissipation.tangential_slider.min(e.dissipation.tangential_dashpot))
            .fold(0.0f64, f64::min);
        println!(
            "events {}: negative slider {neg_s}, negative dashpot {neg_d}, most negative {worst:.3e} J",
            ev.len()
        );
    }
    for nb in [3usize, 8, 12, 16] {
        let m = Model::paper(nb, 0.5).unwrap();
        let mut sim = Simulation::new(m).unwrap();
        sim.run_steps(sim.steps_for_revolutions(5.0)).unwrap();
        sim.reset_observers();
        let n = sim.steps_for_revolutions(10.0);
        let t = std::time::Instant::now();
        sim.run_steps(n).unwrap();
        let el = t.elapsed().as_secs_f64();
        let s = sim.summary();
        println!(
            "N={nb}: {:.3e} steps/s, fs={:.3} En={:.4} Et={:.4} impacts/rev={:.0} Pin={:.2} Ptot={:.2}",
            n as f64 / el,
            s.slip_factor.value,
            s.energy_normal.value,
            s.energy_tangential.value,
            s.impacts_per_rev.value,
            s.power_input.value,
            s.power_total.value
        );
    }
}
#[allow(dead_code)]
fn unused() {}
