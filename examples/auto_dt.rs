//! The accuracy-controlled time step of the paper's model: `cargo run --release --example
//! auto_dt -- [balls]`. Prints every candidate tried (dt, largest drop-test restitution
//! error, audit residual / wall work) and the choice.
use pmill_rs::timestep::{audit_error, auto_time_step, AUDIT_TOLERANCE, RESTITUTION_TOLERANCE};
use pmill_rs::Model;

fn main() {
    let n: usize = std::env::args().nth(1).map_or(8, |s| s.parse().expect("balls"));
    let model = Model::paper(n, 0.5).unwrap();
    for dt in [1e-6, 2e-6] {
        let mut m = model.clone();
        m.dt = dt;
        println!(
            "dt = {dt:e}: audit residual {:.2e} of the wall's work",
            audit_error(&m, 1.0, 1.0).unwrap()
        );
    }
    let c = auto_time_step(&model, RESTITUTION_TOLERANCE, AUDIT_TOLERANCE).unwrap();
    for (dt, e, a) in &c.tried {
        println!("  tried dt = {dt:.3e} s: restitution error {e:.2e}, audit {a:.2e}");
    }
    println!(
        "{n} balls: dt = {:.3e} s (limit {:.3e} s), restitution error {:.2e}, audit {:.2e}; limited by the {}",
        c.dt,
        c.max_time_step,
        c.restitution_error,
        c.audit_error,
        c.limited_by().name()
    );
}
