//! Start states: where the balls are and how they move at t = 0, in the vial frame. Start
//! 0 is the paper's: balls at rest on the hexagonal close-packed sites nearest the vial
//! centre; starts k ≥ 1 make an ensemble of reproducible, slightly different starts.

use crate::frame::rotate;
use crate::params::{hex_sites, Model};
use nalgebra::Vector2;

/// Positions (m) and velocities (m/s) of the balls at t = 0 in the vial frame, for the
/// model's [`Model::start`]: the hexagonal close-packed sites nearest the vial centre
/// (spacing 2R × 1.001, or 2R when the slack leaves too few sites), then
/// [`ensemble_start`].
pub(crate) fn vial_start(model: &Model) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    let n = model.balls.count;
    let sites = hex_sites(model.balls.radius, model.mill.vial_radius, 1.001);
    let sites = if sites.len() >= n {
        sites
    } else {
        hex_sites(model.balls.radius, model.mill.vial_radius, 1.0)
    };
    let pos_vial: Vec<Vector2<f64>> = sites.iter().take(n).map(|p| Vector2::new(p[0], p[1])).collect();
    ensemble_start(pos_vial, model.start)
}

/// Speed given to each ball of an ensemble start k ≥ 1 (m/s): small beside the wall's
/// ~1.5 m/s, enough to send a bistable charge down either branch.
const START_SPEED: f64 = 0.05;

/// Start `k` of an ensemble (see [`Model::start`]): 0 is the lattice at rest; k ≥ 1 turns
/// it by k golden angles and gives each ball [`START_SPEED`] in a direction drawn from
/// (k, ball) by splitmix64, so every start is reproducible.
fn ensemble_start(pos: Vec<Vector2<f64>>, k: u32) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
    let n = pos.len();
    if k == 0 {
        return (pos, vec![Vector2::zeros(); n]);
    }
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let turn = golden * k as f64;
    let pos = pos.into_iter().map(|p| rotate(p, turn)).collect();
    let vel = (0..n)
        .map(|i| {
            let mut z = ((k as u64) << 32 | i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            let a = (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 * std::f64::consts::PI;
            Vector2::new(a.cos(), a.sin()) * START_SPEED
        })
        .collect();
    (pos, vel)
}
