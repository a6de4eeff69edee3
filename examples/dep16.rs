use pmill_rs::{Model, Simulation};
fn main() {
    let mut m = Model::paper(16, 0.3).unwrap();
    m.recording.departure_rearm_time = 0.0;
    m.recording.departure_rearm_angle = 90f64.to_radians();
    let mut sim = Simulation::new(m).unwrap();
    sim.run_steps(sim.steps_for_revolutions(5.0)).unwrap();
    sim.reset_observers();
    sim.run_steps(sim.steps_for_revolutions(10.0)).unwrap();
    let d = &sim.observers().departures.departures;
    let mut hist = [0usize; 12];
    let mut per_ball = [0usize; 16];
    for x in d { let a = (x.angle.to_degrees() + 180.0) / 30.0; hist[(a as usize).min(11)] += 1; per_ball[x.ball as usize] += 1; }
    println!("n={} angle hist (from -180 by 30deg): {:?}", d.len(), hist);
    println!("per ball: {:?}", per_ball);
    let r: Vec<f64> = d.iter().map(|x| (x.x*x.x+x.y*x.y).sqrt()*1e3).collect();
    let mut rh = [0usize; 6]; for v in &r { rh[((v/5.0) as usize).min(5)] += 1; }
    println!("radius hist (5mm bins): {:?}", rh);
    let wall = d.iter().filter(|x| x.from_wall).count();
    println!("from wall: {wall}");
}
