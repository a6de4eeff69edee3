//! The ceiling of the step: `cargo run --release --example lean_kernel -- [balls] [steps]`.
//!
//! The paper's model (two-part laws, rotating frame, no effects) stepped by a kernel that
//! does only the dynamics: the same drift, neighbour list, contact geometry, laws,
//! pseudo-forces and kick as `Simulation::step`, in the same order of floating-point
//! operations, with the tangential springs in dense per-pair arrays, and nothing else: no
//! energy books, no episodes or events, no observers (slip factor, departures, maps), no
//! divergence guard. It starts from a `Simulation` after three vial revolutions, checks
//! that both give the same state bit for bit after 20 000 steps, then times both over the
//! same steps. The ratio says how much of the step the product's outputs cost, and so how
//! far any rewrite of the dynamics alone could go.
use nalgebra::Vector2;
use pmill_rs::broad_phase::{VerletList, VERLET_SKIN};
use pmill_rs::frame::WallKinematics;
use pmill_rs::laws::{ContactKinematics, ContactLaw, ContactState, OverlapShape};
use pmill_rs::{Model, Simulation, WALL};
use std::time::Instant;

struct Lean {
    model: Model,
    law_wall: ContactLaw,
    law_ball: ContactLaw,
    dt: f64,
    step: u64,
    mass: f64,
    inertia: f64,
    radius: f64,
    vial_radius: f64,
    relax_wall: f64,
    relax_ball: f64,
    pos: Vec<Vector2<f64>>,
    vel: Vec<Vector2<f64>>,
    spin: Vec<f64>,
    acc: Vec<Vector2<f64>>,
    alpha: Vec<f64>,
    vpred: Vec<Vector2<f64>>,
    wpred: Vec<f64>,
    force: Vec<Vector2<f64>>,
    torque: Vec<f64>,
    /// Spring state and the last step each contact was seen (wall: per ball; pairs: i n + j).
    wall_state: Vec<(u64, ContactState)>,
    pair_state: Vec<(u64, ContactState)>,
    verlet: VerletList,
}

fn perp(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

impl Lean {
    fn from(sim: &Simulation) -> Self {
        let m = sim.physics().resolved().clone();
        let n = m.balls.count;
        let mut wall_state = vec![(u64::MAX, ContactState::default()); n];
        let mut pair_state = vec![(u64::MAX, ContactState::default()); n * n];
        for r in sim.contacts().records() {
            let slot = if r.j == WALL {
                &mut wall_state[r.i as usize]
            } else {
                &mut pair_state[r.i as usize * n + r.j as usize]
            };
            *slot = (sim.step, r.state);
        }
        let b = &sim.balls;
        Lean {
            law_wall: m.ball_wall,
            law_ball: m.ball_ball,
            dt: m.dt,
            step: sim.step,
            mass: m.ball_mass(),
            inertia: m.balls.inertia(),
            radius: m.balls.radius,
            vial_radius: m.mill.vial_radius,
            relax_wall: m.ball_wall.tangential.relaxation(m.dt),
            relax_ball: m.ball_ball.tangential.relaxation(m.dt),
            pos: b.pos.clone(),
            vel: b.vel.clone(),
            spin: b.spin.clone(),
            acc: b.acc.clone(),
            alpha: b.alpha.clone(),
            vpred: vec![Vector2::zeros(); n],
            wpred: vec![0.0; n],
            force: vec![Vector2::zeros(); n],
            torque: vec![0.0; n],
            wall_state,
            pair_state,
            verlet: VerletList::default(),
            model: m,
        }
    }

    fn run(&mut self, steps: u64) {
        let n = self.pos.len();
        let (dt, half_dt, r, m, inertia) = (self.dt, 0.5 * self.dt, self.radius, self.mass, self.inertia);
        let (law_wall, law_ball) = (self.law_wall, self.law_ball);
        let skin = VERLET_SKIN * r;
        let reach = self.vial_radius - r;
        let (pos, vel, spin) = (&mut self.pos[..n], &mut self.vel[..n], &mut self.spin[..n]);
        let (acc, alpha) = (&mut self.acc[..n], &mut self.alpha[..n]);
        let (vpred, wpred) = (&mut self.vpred[..n], &mut self.wpred[..n]);
        let (force, torque) = (&mut self.force[..n], &mut self.torque[..n]);
        let wall_state = &mut self.wall_state[..n];
        for _ in 0..steps {
            let mut stale = !self.verlet.is_valid_for(n);
            for i in 0..n {
                vel[i] += acc[i] * half_dt;
                pos[i] += vel[i] * dt;
                spin[i] += alpha[i] * half_dt;
                vpred[i] = vel[i] + acc[i] * half_dt;
                wpred[i] = spin[i] + alpha[i] * half_dt;
                force[i] = Vector2::zeros();
                torque[i] = 0.0;
                stale = stale || self.verlet.is_stale_for(i, pos[i], skin);
            }
            if stale {
                self.verlet.rebuild(pos, 2.0 * r + skin);
            }
            self.step += 1;
            let step = self.step;
            let w = WallKinematics::at(&self.model, step as f64 * dt);
            for i in 0..n {
                let Some((overlap, nrm)) = pmill_rs::geometry::ball_wall(pos[i] - w.centre, reach) else {
                    continue;
                };
                let tng = perp(nrm);
                let lever = r - 0.5 * overlap;
                let v_wall = w.centre_vel + tng * (w.wall_spin * (self.vial_radius + 0.5 * overlap));
                let v_rel = vpred[i] + tng * (lever * wpred[i]) - v_wall;
                let kin = ContactKinematics {
                    overlap,
                    v_n: v_rel.dot(&nrm),
                    v_t: v_rel.dot(&tng),
                    rolling_rate: wpred[i] - w.wall_spin,
                    radius: r,
                    shape: OverlapShape::Cap,
                    eff_mass: m,
                    relax: self.relax_wall,
                };
                let (seen, state) = &mut wall_state[i];
                if *seen != step - 1 {
                    *state = ContactState::default();
                }
                *seen = step;
                let resp = law_wall.respond_two_part(&kin, state, dt);
                force[i] += -nrm * resp.f_n + tng * resp.f_t;
                torque[i] += lever * resp.f_t;
            }
            for &(i, j) in &self.verlet.pairs {
                let (i, j) = (i as usize, j as usize);
                assert!(i < n && j < n);
                let Some((overlap, nrm)) = pmill_rs::geometry::ball_ball(pos[j] - pos[i], r) else {
                    continue;
                };
                let tng = perp(nrm);
                let lever = r - 0.5 * overlap;
                let v_rel = vpred[i] - vpred[j] + tng * (lever * (wpred[i] + wpred[j]));
                let kin = ContactKinematics {
                    overlap,
                    v_n: v_rel.dot(&nrm),
                    v_t: v_rel.dot(&tng),
                    rolling_rate: wpred[i] - wpred[j],
                    radius: r,
                    shape: OverlapShape::Lens,
                    eff_mass: 0.5 * m,
                    relax: self.relax_ball,
                };
                let (seen, state) = &mut self.pair_state[i * n + j];
                if *seen != step - 1 {
                    *state = ContactState::default();
                }
                *seen = step;
                let resp = law_ball.respond_two_part(&kin, state, dt);
                let f = -nrm * resp.f_n + tng * resp.f_t;
                force[i] += f;
                force[j] -= f;
                torque[i] += lever * resp.f_t;
                torque[j] += lever * resp.f_t;
            }
            for i in 0..n {
                let f = w.pseudo_acceleration(pos[i], vpred[i]) * m;
                force[i] += f;
                acc[i] = force[i] / m;
                alpha[i] = torque[i] / inertia;
                vel[i] += acc[i] * half_dt;
                spin[i] += alpha[i] * half_dt;
            }
        }
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(8, |s| s.parse().expect("balls"));
    let steps: u64 = args.next().map_or(2_000_000, |s| s.parse().expect("steps"));
    let mut sim = Simulation::new(Model::paper(n, 0.5).unwrap()).unwrap();
    sim.run_steps(sim.steps_for_revolutions(3.0)).unwrap();
    let model = sim.physics().resolved();
    assert!(
        model.ball_wall.is_two_part() && model.ball_ball.is_two_part() && model.body_forces.is_empty(),
        "the lean kernel steps the paper's model only"
    );
    // Same dynamics, bit for bit.
    let mut lean = Lean::from(&sim);
    let mut check = sim.clone();
    check.run_steps(20_000).unwrap();
    lean.run(20_000);
    let same = check.balls.pos == lean.pos && check.balls.vel == lean.vel && check.balls.spin == lean.spin;
    assert!(same, "the lean kernel left the simulation's trajectory");
    // `LEAN_ONLY=1` runs the kernel alone once (for an instruction count under callgrind).
    if std::env::var_os("LEAN_ONLY").is_some() {
        let mut l = Lean::from(&sim);
        l.run(steps);
        std::hint::black_box(&l.pos);
        return;
    }
    // Timed in turn, from the same state, the best of three each.
    let (mut t_sim, mut t_lean) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..3 {
        let mut s = sim.clone();
        let t = Instant::now();
        s.run_steps(steps).unwrap();
        t_sim = t_sim.min(t.elapsed().as_secs_f64());
        let mut l = Lean::from(&sim);
        let t = Instant::now();
        l.run(steps);
        t_lean = t_lean.min(t.elapsed().as_secs_f64());
        std::hint::black_box(&l.pos);
    }
    println!(
        "{n} balls: Simulation::run_steps {:.2} M steps/s, dynamics alone {:.2} M steps/s ({:.2}x); same state after 20000 steps",
        steps as f64 / t_sim / 1e6,
        steps as f64 / t_lean / 1e6,
        t_sim / t_lean
    );
}
