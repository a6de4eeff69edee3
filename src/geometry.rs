//! Narrow phase: the contact geometry of equal balls and of a ball inside the vial's circle.
//!
//! The ball-ball test is parry's `contact_ball_ball` written out for the one case the step
//! needs (two balls of radius R, no prediction margin), so the inner loop pays for no
//! isometry or generality; `tests` holds it equal to parry's, bit for bit.

use nalgebra::Vector2;

/// Contact between ball i and ball j of radius `radius` (m), with `dx` = x_j − x_i:
/// `Some((overlap δ > 0, unit normal from i to j))`, or `None` when they do not overlap.
#[inline]
pub fn ball_ball(dx: Vector2<f64>, radius: f64) -> Option<(f64, Vector2<f64>)> {
    let sum = radius + radius;
    let dist2 = dx.norm_squared();
    if dist2 >= sum * sum {
        return None;
    }
    // As parry: coincident centres take +x as the normal.
    let nrm = if dist2 != 0.0 { dx / dx.norm() } else { Vector2::x() };
    let overlap = -(dist2.sqrt() - sum);
    (overlap > 0.0).then_some((overlap, nrm))
}

/// Contact between a ball of radius R at offset `rel` (m) from the vial centre and the
/// inside of the vial wall, with `reach` = R_v − R: `Some((overlap δ > 0, outward unit
/// normal, distance |rel|))`.
#[inline]
pub fn ball_wall(rel: Vector2<f64>, reach: f64) -> Option<(f64, Vector2<f64>)> {
    let dist2 = rel.norm_squared();
    if dist2 <= reach * reach {
        return None;
    }
    let dist = dist2.sqrt();
    Some((dist - reach, rel / dist))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry2;
    use parry2d_f64::query::details::contact_ball_ball;
    use parry2d_f64::shape::Ball;

    /// The closed form against parry on offsets from far apart to coincident, including
    /// exact touching and sub-ulp overlaps.
    #[test]
    fn ball_ball_equals_parry_bit_for_bit() {
        let r = 6.35e-3;
        let ball = Ball::new(r);
        let mut z: u64 = 0x1234_5678;
        let mut next = || {
            z = z.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (z >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut cases: Vec<Vector2<f64>> = vec![
            Vector2::zeros(),
            Vector2::new(2.0 * r, 0.0),
            Vector2::new(0.0, -2.0 * r),
            Vector2::new(2.0 * r * (1.0 - f64::EPSILON), 0.0),
        ];
        for _ in 0..100_000 {
            let a = next() * std::f64::consts::TAU;
            let d = 2.2 * r * next();
            cases.push(Vector2::new(a.cos(), a.sin()) * d);
        }
        let mut contacts = 0;
        for dx in cases {
            let iso = Isometry2::translation(dx.x, dx.y);
            let want = contact_ball_ball(&iso, &ball, &ball, 0.0)
                .map(|c| (-c.dist, c.normal1.into_inner()))
                .filter(|(overlap, _)| *overlap > 0.0);
            let got = ball_ball(dx, r);
            match (got, want) {
                (None, None) => {}
                (Some((a, n)), Some((b, m))) => {
                    contacts += 1;
                    assert_eq!(a.to_bits(), b.to_bits(), "overlap at {dx:?}");
                    assert_eq!(
                        (n.x.to_bits(), n.y.to_bits()),
                        (m.x.to_bits(), m.y.to_bits()),
                        "normal at {dx:?}"
                    );
                }
                _ => panic!("contact disagrees with parry at {dx:?}: {got:?} vs {want:?}"),
            }
        }
        assert!(contacts > 50_000, "{contacts}");
    }

    #[test]
    fn ball_wall_is_the_distance_beyond_reach() {
        let (d, n) = ball_wall(Vector2::new(0.0, -0.03), 0.0281).unwrap();
        assert!((d - 0.0019).abs() < 1e-15);
        assert_eq!(n, Vector2::new(0.0, -1.0));
        assert!(ball_wall(Vector2::new(0.02, 0.0), 0.0281).is_none());
    }
}
