//! The energy a contact dissipates, by channel: one [`Dissipation`] holds the six channels a
//! contact law books (normal dashpot, tangential dashpot, Coulomb slider, rolling
//! resistance, cohesion, contact expressions), for one step (a law's response), one episode
//! (a collision event) or one step's contacts (the step's books).
//!
//! Channel arithmetic is per channel and in one place, so a sum done with it is the sum the
//! channels written out one by one would give, bit for bit: `a + b` adds each channel of `b`
//! to the same channel of `a` and nothing else (no reordering across channels, no fused
//! multiply-add).

use serde::{Deserialize, Serialize};
use std::ops::{Add, AddAssign, Sub, SubAssign};

/// Energy dissipated by contacts, by channel (J). Serialised as its six numbers in
/// [`Dissipation::NAMES`] order, the order the episode's fields were written in before it
/// was one struct, so checkpoints keep their bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Dissipation {
    /// In the normal dashpot (J).
    pub normal: f64,
    /// In the tangential dashpot (J), while sticking (and its spring's energy at the
    /// parting, in an episode).
    pub tangential_dashpot: f64,
    /// In the Coulomb slider (J), while sliding.
    pub tangential_slider: f64,
    /// By the rolling-resistance part (J; its spring's energy at the parting included, in
    /// an episode).
    pub rolling: f64,
    /// By the cohesion part (J).
    pub cohesion: f64,
    /// By contact expressions (J; see `expr`).
    pub other: f64,
}

impl Dissipation {
    /// Number of channels.
    pub const COUNT: usize = 6;

    /// The channels' names as event fields and table columns, in field order.
    pub const NAMES: [&'static str; Dissipation::COUNT] = [
        "e_normal",
        "e_tangential_dashpot",
        "e_tangential_slider",
        "e_rolling",
        "e_cohesion",
        "e_other",
    ];

    /// What each channel is, in field order (for table metadata).
    pub const DESCRIPTIONS: [&'static str; Dissipation::COUNT] = [
        "energy dissipated in the normal dashpot",
        "energy dissipated in the tangential dashpot",
        "energy dissipated in the Coulomb slider",
        "energy dissipated by rolling resistance",
        "energy dissipated by cohesion (adhesion)",
        "energy dissipated by contact expressions",
    ];

    /// The unit of every channel.
    pub const UNIT: &'static str = "J";

    /// The channels in [`Dissipation::NAMES`] order (J).
    #[inline]
    pub fn as_array(&self) -> [f64; Dissipation::COUNT] {
        [
            self.normal,
            self.tangential_dashpot,
            self.tangential_slider,
            self.rolling,
            self.cohesion,
            self.other,
        ]
    }

    /// The channels from an array in [`Dissipation::NAMES`] order (J).
    #[inline]
    pub fn from_array(a: [f64; Dissipation::COUNT]) -> Self {
        let [normal, tangential_dashpot, tangential_slider, rolling, cohesion, other] = a;
        Dissipation {
            normal,
            tangential_dashpot,
            tangential_slider,
            rolling,
            cohesion,
            other,
        }
    }

    /// (name, value) of each channel, in field order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> {
        Dissipation::NAMES.into_iter().zip(self.as_array())
    }

    /// Tangential dissipation, dashpot plus slider (J).
    #[inline]
    pub fn tangential(&self) -> f64 {
        self.tangential_dashpot + self.tangential_slider
    }

    /// Add `d` channel by channel; with `two_part` (the response of a two-part law,
    /// [`crate::laws::ContactLaw::is_two_part`], without contact expressions) the normal
    /// and tangential channels only: the others of such a response are +0, and adding +0
    /// to a sum that started at +0 changes no bit, so the skip is the step's saving only.
    #[inline(always)]
    pub fn add_response(&mut self, d: &Dissipation, two_part: bool) {
        self.normal += d.normal;
        self.tangential_dashpot += d.tangential_dashpot;
        self.tangential_slider += d.tangential_slider;
        if !two_part {
            self.rolling += d.rolling;
            self.cohesion += d.cohesion;
            self.other += d.other;
        }
    }
}

impl AddAssign for Dissipation {
    #[inline(always)]
    fn add_assign(&mut self, d: Dissipation) {
        self.add_response(&d, false);
    }
}

impl SubAssign for Dissipation {
    #[inline(always)]
    fn sub_assign(&mut self, d: Dissipation) {
        self.normal -= d.normal;
        self.tangential_dashpot -= d.tangential_dashpot;
        self.tangential_slider -= d.tangential_slider;
        self.rolling -= d.rolling;
        self.cohesion -= d.cohesion;
        self.other -= d.other;
    }
}

impl Add for Dissipation {
    type Output = Dissipation;

    #[inline(always)]
    fn add(mut self, d: Dissipation) -> Dissipation {
        self += d;
        self
    }
}

impl Sub for Dissipation {
    type Output = Dissipation;

    #[inline(always)]
    fn sub(mut self, d: Dissipation) -> Dissipation {
        self -= d;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sum_of(a: Dissipation, b: Dissipation) -> Dissipation {
        let mut s = a;
        s += b;
        s
    }

    #[test]
    fn channels_add_one_by_one_in_name_order() {
        let a = Dissipation::from_array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let b = Dissipation::from_array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
        let sum = (a + b).as_array();
        for (k, (x, y)) in a.as_array().into_iter().zip(b.as_array()).enumerate() {
            assert_eq!(sum[k].to_bits(), (x + y).to_bits());
        }
        let diff = (sum_of(a, b) - b).as_array();
        for (k, (x, y)) in (a + b).as_array().into_iter().zip(b.as_array()).enumerate() {
            assert_eq!(diff[k].to_bits(), (x - y).to_bits());
        }
        let names: Vec<_> = a.iter().map(|(n, _)| n).collect();
        assert_eq!(names, Dissipation::NAMES);
        assert_eq!(a.iter().nth(3), Some(("e_rolling", 4.0)));
        let mut two = a;
        two.add_response(&b, true);
        assert_eq!(two.as_array(), [1.1, 2.2, 3.3, 4.0, 5.0, 6.0]);
    }
}
