//! Broad phase: a Verlet neighbour list of ball pairs closer than 2R + skin, built by
//! brute force for small charges and by sort-and-sweep along x for large ones, and rebuilt
//! only when some ball has moved more than half the skin since the last build.
//!
//! Its pairs are kept in canonical (i < j) order, so the contacts found — and the order their
//! forces are summed in — do not depend on when the list was built. Scratch: not saved in
//! checkpoints, rebuilt after a restore.

use nalgebra::Vector2;

/// Above this many balls the list is built by sort-and-sweep instead of all pairs.
pub const SWEEP_THRESHOLD: usize = 48;
/// Skin of the list, in ball radii.
pub const VERLET_SKIN: f64 = 0.2;

/// The neighbour list.
#[derive(Debug, Clone, Default)]
pub struct VerletList {
    valid: bool,
    /// Pairs (i, j), i < j, in increasing order.
    pub pairs: Vec<(u32, u32)>,
    reference: Vec<Vector2<f64>>,
    order: Vec<u32>,
}

impl VerletList {
    /// Whether a ball at `pos` has moved more than half the `skin` (m) since the last build
    /// (the test that keeps every pair closer than the cutoff − skin on the list).
    #[inline]
    pub fn is_stale_for(&self, ball: usize, pos: Vector2<f64>, skin: f64) -> bool {
        match self.reference.get(ball) {
            Some(q) => (pos - q).norm_squared() > 0.25 * skin * skin,
            None => true,
        }
    }

    /// Whether the list must be rebuilt before use for `n` balls.
    #[inline]
    pub fn is_valid_for(&self, n: usize) -> bool {
        self.valid && self.reference.len() == n
    }

    /// Rebuild the list of pairs with centres closer than `cutoff` (m).
    pub fn rebuild(&mut self, pos: &[Vector2<f64>], cutoff: f64) {
        let n = pos.len();
        let c2 = cutoff * cutoff;
        self.pairs.clear();
        if n <= SWEEP_THRESHOLD {
            for i in 0..n {
                for j in i + 1..n {
                    if (pos[j] - pos[i]).norm_squared() < c2 {
                        self.pairs.push((i as u32, j as u32));
                    }
                }
            }
        } else {
            // Sort-and-sweep along x with a total order (x, then index).
            let order = &mut self.order;
            if order.len() != n {
                *order = (0..n as u32).collect();
            }
            order.sort_unstable_by(|&a, &c| pos[a as usize].x.total_cmp(&pos[c as usize].x).then(a.cmp(&c)));
            for a in 0..n {
                let i = order[a] as usize;
                for &jj in &order[a + 1..] {
                    let j = jj as usize;
                    if pos[j].x - pos[i].x >= cutoff {
                        break;
                    }
                    if (pos[j] - pos[i]).norm_squared() < c2 {
                        self.pairs.push((i.min(j) as u32, i.max(j) as u32));
                    }
                }
            }
            self.pairs.sort_unstable();
        }
        self.reference.clear();
        self.reference.extend_from_slice(pos);
        self.valid = true;
    }
}
