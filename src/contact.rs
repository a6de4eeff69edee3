//! The persistent contact map and collision events.
//!
//! Each contact episode (new → continuing → ceased) lives in a [`ContactRecord`] in the
//! map from the step its overlap first appears until the first step without overlap, when
//! it becomes one [`CollisionEvent`]. The record carries the law's history (the tangential
//! spring) next to the pair it belongs to, as parry/rapier keep user data on tracked
//! contact points. Lookup is a dense slot table indexed by pair (no hashing in the step
//! loop); the records themselves are a compact list in creation order, so iteration and
//! checkpointing are deterministic.

use crate::dissipation::Dissipation;
use crate::laws::{ContactResponse, ContactState, OverlapShape};
use serde::{Deserialize, Serialize};

/// Sentinel for "the vial wall" in place of a second ball index.
pub const WALL: u32 = u32::MAX;
const NONE: u32 = u32::MAX;

/// Kind of contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ContactKind {
    /// Two balls.
    BallBall,
    /// A ball and the vial wall.
    BallWall,
}

impl ContactKind {
    /// Name used in tables ("ball-ball", "ball-wall").
    pub fn name(self) -> &'static str {
        match self {
            ContactKind::BallBall => "ball-ball",
            ContactKind::BallWall => "ball-wall",
        }
    }
}

/// One finished contact episode. All quantities SI; positions in the vial frame (origin at
/// the vial centre, axes turning with the arm, +x pointing away from the mill axis).
#[derive(Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CollisionEvent {
    /// Ball-ball or ball-wall.
    pub kind: ContactKind,
    /// First ball (the lower index for ball-ball).
    pub ball_i: u32,
    /// Second ball, or [`WALL`].
    pub ball_j: u32,
    /// Time of the first step with overlap (s).
    pub start_time: f64,
    /// Duration (s): from the first step with overlap to the first step without.
    pub duration: f64,
    /// Impact point x (m): the contact point at the first step.
    pub impact_x: f64,
    /// Impact point y (m).
    pub impact_y: f64,
    /// Approach speed v_n at the first step (m/s).
    pub impact_normal_speed: f64,
    /// Tangential slip speed v_t at the first step (m/s).
    pub impact_tangential_speed: f64,
    /// Largest overlap during the contact (m).
    pub max_overlap: f64,
    /// Largest normal force F_n during the contact (N).
    pub peak_normal_force: f64,
    /// Energy dissipated during the contact, by channel (J): normal dashpot, tangential
    /// dashpot, Coulomb slider, rolling-resistance part (its spring's energy at the parting
    /// included), cohesion part, contact expressions. Printed (`Debug`) and saved as the
    /// six fields [`Dissipation::NAMES`] of the event.
    pub dissipation: Dissipation,
}

/// Field by field as the derived `Debug` would print the event with its channels written
/// out (`e_normal: …, …, e_other: …`): the golden runs hash this text.
impl std::fmt::Debug for CollisionEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut s = f.debug_struct("CollisionEvent");
        s.field("kind", &self.kind)
            .field("ball_i", &self.ball_i)
            .field("ball_j", &self.ball_j)
            .field("start_time", &self.start_time)
            .field("duration", &self.duration)
            .field("impact_x", &self.impact_x)
            .field("impact_y", &self.impact_y)
            .field("impact_normal_speed", &self.impact_normal_speed)
            .field("impact_tangential_speed", &self.impact_tangential_speed)
            .field("max_overlap", &self.max_overlap)
            .field("peak_normal_force", &self.peak_normal_force);
        for (name, value) in self.dissipation.iter() {
            s.field(name, &value);
        }
        s.finish()
    }
}

impl CollisionEvent {
    /// Tangential dissipation, dashpot plus slider (J).
    pub fn e_tangential(&self) -> f64 {
        self.dissipation.tangential()
    }
}

/// A contact in progress.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactRecord {
    /// First ball.
    pub i: u32,
    /// Second ball or [`WALL`].
    pub j: u32,
    /// The law's history (tangential spring, ...).
    pub state: ContactState,
    /// Step index at which this contact was last seen with overlap.
    pub last_step: u64,
    /// Current overlap (m), for the stored-energy audit.
    pub overlap: f64,
    /// Overlap shape (cap for the wall, lens between balls).
    pub shape: OverlapShape,
    /// The episode so far, finished into an event when the contact ceases.
    pub event: CollisionEvent,
}

impl ContactRecord {
    /// Fold one step's response into the episode. With `two_part` (the response of a
    /// two-part law, [`crate::laws::ContactLaw::is_two_part`], without contact expressions)
    /// the rolling, cohesion and other energies are zero and are not added: the sums start
    /// at +0 and adding +0 leaves them as they are, so the skip changes no bit.
    #[inline(always)]
    pub fn accumulate(&mut self, overlap: f64, resp: &ContactResponse, two_part: bool) {
        let ev = &mut self.event;
        // Plain comparisons, not `f64::max`: its NaN handling costs five instructions per
        // call in the step's contact loops, and a NaN here comes from a NaN state, which the
        // step's guard stops the run on.
        if overlap > ev.max_overlap {
            ev.max_overlap = overlap;
        }
        if resp.f_n_contact > ev.peak_normal_force {
            ev.peak_normal_force = resp.f_n_contact;
        }
        ev.dissipation.add_response(&resp.dissipation, two_part);
        self.overlap = overlap;
    }
}

/// The persistent contact map: records in creation order plus a dense slot table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactMap {
    n_balls: usize,
    /// Slot of ball-ball pair (i, j), i < j, at `i * n + j`; NONE when not in contact.
    pair_slot: Vec<u32>,
    /// Slot of the wall contact of ball i.
    wall_slot: Vec<u32>,
    records: Vec<ContactRecord>,
}

impl ContactMap {
    /// An empty map for `n_balls` balls.
    pub fn new(n_balls: usize) -> Self {
        ContactMap {
            n_balls,
            pair_slot: vec![NONE; n_balls * n_balls],
            wall_slot: vec![NONE; n_balls],
            records: Vec::new(),
        }
    }

    #[inline]
    fn slot_mut(&mut self, i: u32, j: u32) -> &mut u32 {
        if j == WALL {
            &mut self.wall_slot[i as usize]
        } else {
            &mut self.pair_slot[i as usize * self.n_balls + j as usize]
        }
    }

    /// The record of pair (i, j) (j = [`WALL`] for the wall), creating it with `init` when the
    /// contact is new. Returns the record and whether it is new.
    #[inline]
    pub fn touch(&mut self, i: u32, j: u32, init: impl FnOnce() -> ContactRecord) -> (&mut ContactRecord, bool) {
        let slot = *self.slot_mut(i, j);
        if slot != NONE {
            (&mut self.records[slot as usize], false)
        } else {
            let idx = self.records.len() as u32;
            *self.slot_mut(i, j) = idx;
            self.records.push(init());
            (self.records.last_mut().unwrap(), true)
        }
    }

    /// Remove every contact not seen at `step`, handing each to `ceased` in record order.
    pub fn sweep_ceased(&mut self, step: u64, mut ceased: impl FnMut(&ContactRecord)) {
        let mut k = 0;
        while k < self.records.len() {
            if self.records[k].last_step == step {
                k += 1;
                continue;
            }
            let rec = self.records.swap_remove(k);
            *self.slot_mut(rec.i, rec.j) = NONE;
            if k < self.records.len() {
                let moved = self.records[k];
                *self.slot_mut(moved.i, moved.j) = k as u32;
            }
            ceased(&rec);
        }
    }

    /// A map holding `records` (contacts in progress, in creation order, no pair twice).
    pub(crate) fn from_records(n_balls: usize, records: Vec<ContactRecord>) -> Self {
        let mut map = ContactMap::new(n_balls);
        for (k, rec) in records.iter().enumerate() {
            *map.slot_mut(rec.i, rec.j) = k as u32;
        }
        map.records = records;
        map
    }

    /// The contacts in progress.
    pub fn records(&self) -> &[ContactRecord] {
        &self.records
    }

    /// The record of pair (i, j), if in contact.
    pub fn get(&self, i: u32, j: u32) -> Option<&ContactRecord> {
        let slot = if j == WALL {
            self.wall_slot[i as usize]
        } else {
            self.pair_slot[i as usize * self.n_balls + j as usize]
        };
        (slot != NONE).then(|| &self.records[slot as usize])
    }

    /// Number of contacts in progress.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// Whether no contact is in progress.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(i: u32, j: u32, step: u64) -> ContactRecord {
        ContactRecord {
            i,
            j,
            state: ContactState::default(),
            last_step: step,
            overlap: 0.0,
            shape: OverlapShape::Lens,
            event: CollisionEvent {
                kind: ContactKind::BallBall,
                ball_i: i,
                ball_j: j,
                start_time: 0.0,
                duration: 0.0,
                impact_x: 0.0,
                impact_y: 0.0,
                impact_normal_speed: 0.0,
                impact_tangential_speed: 0.0,
                max_overlap: 0.0,
                peak_normal_force: 0.0,
                dissipation: Dissipation::default(),
            },
        }
    }

    #[test]
    fn event_saves_and_prints_as_its_fields_written_out() {
        // The checkpoint format: postcard writes a struct as its fields in turn, so the
        // event with its channels in one `Dissipation` must give the bytes of the fields
        // written out one by one (as the event had them before), and `Debug` the same text.
        let mut ev = rec(3, WALL, 7).event;
        ev.kind = ContactKind::BallWall;
        ev.dissipation = Dissipation::from_array([1e-3, 2e-4, -3e-5, 4e-6, 5e-7, 6e-8]);
        let d = ev.dissipation;
        let flat = (
            (ev.kind, ev.ball_i, ev.ball_j, ev.start_time, ev.duration, ev.impact_x),
            (ev.impact_y, ev.impact_normal_speed, ev.impact_tangential_speed),
            (ev.max_overlap, ev.peak_normal_force),
            (
                d.normal,
                d.tangential_dashpot,
                d.tangential_slider,
                d.rolling,
                d.cohesion,
                d.other,
            ),
        );
        assert_eq!(postcard::to_stdvec(&ev).unwrap(), postcard::to_stdvec(&flat).unwrap());
        let text = format!("{ev:?}");
        assert!(text.starts_with("CollisionEvent { kind: BallWall, ball_i: 3, ball_j: 4294967295, start_time: 0.0,"));
        assert!(text.ends_with(
            "peak_normal_force: 0.0, e_normal: 0.001, e_tangential_dashpot: 0.0002, \
             e_tangential_slider: -3e-5, e_rolling: 4e-6, e_cohesion: 5e-7, e_other: 6e-8 }"
        ));
    }

    #[test]
    fn state_persists_and_resets_on_separation() {
        let mut map = ContactMap::new(4);
        let (r, new) = map.touch(0, 1, || rec(0, 1, 1));
        assert!(new);
        r.state.xi = 1e-6;
        map.touch(2, WALL, || rec(2, WALL, 1));
        // Step 2: both still in contact; the spring persists.
        for (i, j) in [(0, 1), (2, WALL)] {
            let (r, new) = map.touch(i, j, || unreachable!());
            assert!(!new);
            r.last_step = 2;
        }
        assert_eq!(map.get(0, 1).unwrap().state.xi, 1e-6);
        // Step 3: only the wall contact continues; (0, 1) ceases.
        map.touch(2, WALL, || unreachable!()).0.last_step = 3;
        let mut gone = Vec::new();
        map.sweep_ceased(3, |r| gone.push((r.i, r.j)));
        assert_eq!(gone, vec![(0, 1)]);
        assert!(map.get(0, 1).is_none());
        assert!(map.get(2, WALL).is_some());
        // A new contact of the same pair starts from a fresh spring.
        let (r, new) = map.touch(0, 1, || rec(0, 1, 4));
        assert!(new);
        assert_eq!(r.state.xi, 0.0);
    }
}
