//! The energy books: the [`EnergyLedger`] of a run (cumulative flows since t = 0) and the
//! [`StepBooks`] one step's force evaluation adds up and closes into it.
//!
//! The work the wall, the pseudo-forces and effects do on the balls is booked as power × dt
//! at the force evaluation; the contact laws book what they dissipate by channel
//! ([`Dissipation`]); body effects book their slip against the vial's floor and medium.

use crate::dissipation::Dissipation;
use crate::laws::ContactResponse;
use crate::observe::StepFlows;
use serde::{Deserialize, Serialize};

/// Cumulative energy flows since t = 0 (J).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyLedger {
    /// Work done on the balls by the vial wall.
    pub work_wall: f64,
    /// Work done by the pseudo-forces (rotating frame).
    pub work_pseudo: f64,
    /// Work done by body-force effects.
    pub work_body: f64,
    /// Dissipated in normal dashpots.
    pub dissipated_normal: f64,
    /// Dissipated in tangential dashpots.
    pub dissipated_tangential_dashpot: f64,
    /// Dissipated in Coulomb sliders.
    pub dissipated_tangential_slider: f64,
    /// Dissipated by the rolling-resistance part of the contact laws (its springs' energy
    /// at the parting included).
    pub dissipated_rolling: f64,
    /// Dissipated by the cohesion part of the contact laws.
    pub dissipated_cohesion: f64,
    /// Dissipated by body-force effects and body expressions: −(F·(v − v_vial) + τ ω) dt,
    /// the slip against the vial's floor and medium.
    pub dissipated_body: f64,
    /// Dissipated by contact expressions.
    pub dissipated_other: f64,
}

impl EnergyLedger {
    /// Total work input (J).
    pub fn work_input(&self) -> f64 {
        self.work_wall + self.work_pseudo + self.work_body
    }
    /// Total dissipated (J).
    pub fn dissipated(&self) -> f64 {
        self.dissipated_normal
            + self.dissipated_tangential_dashpot
            + self.dissipated_tangential_slider
            + self.dissipated_rolling
            + self.dissipated_cohesion
            + self.dissipated_body
            + self.dissipated_other
    }

    /// Book one step: its work terms, its contacts' dissipation channel by channel, and
    /// the body effects' dissipation.
    #[inline]
    pub(crate) fn book_step(&mut self, books: &StepBooks) {
        self.work_wall += books.work_wall;
        self.work_pseudo += books.work_pseudo;
        self.work_body += books.work_body;
        self.book_contacts(&books.contacts);
        self.dissipated_body += books.dissipated_body;
    }

    /// Book contacts' dissipation, each channel into its own sum.
    #[inline]
    pub(crate) fn book_contacts(&mut self, d: &Dissipation) {
        self.dissipated_normal += d.normal;
        self.dissipated_tangential_dashpot += d.tangential_dashpot;
        self.dissipated_tangential_slider += d.tangential_slider;
        self.dissipated_rolling += d.rolling;
        self.dissipated_cohesion += d.cohesion;
        self.dissipated_other += d.other;
    }
}

/// What one step's force evaluation adds up: the work done on the balls, the energy the laws
/// and body effects dissipated (booked into the ledger once per step) and the first
/// divergence seen.
#[derive(Debug, Default)]
pub(crate) struct StepBooks {
    /// Work done by the vial wall this step (J).
    pub(crate) work_wall: f64,
    /// Work done by the pseudo-forces this step (J).
    pub(crate) work_pseudo: f64,
    /// Work done by body-force effects this step (J).
    pub(crate) work_body: f64,
    /// Dissipated by the contact laws and contact expressions this step, by channel (J).
    pub(crate) contacts: Dissipation,
    /// Dissipated by body effects and body expressions this step (J).
    pub(crate) dissipated_body: f64,
    /// The first divergence seen: ball and reason.
    pub(crate) diverged: Option<(usize, String)>,
    /// Contacts seen this step: each touches its own record, so when this equals the
    /// map's size no contact ceased and the sweep has nothing to do.
    pub(crate) touched: usize,
}

impl StepBooks {
    /// Book one contact's response. With `two_part`, the response's rolling, cohesion and
    /// other energies are zero and are not added (as in
    /// [`crate::contact::ContactRecord::accumulate`]).
    #[inline(always)]
    pub(crate) fn book_response(&mut self, resp: &ContactResponse, two_part: bool) {
        self.contacts.add_response(&resp.dissipation, two_part);
    }

    /// Note the first ball whose overlap exceeds `max_overlap` (m), for the divergence guard.
    #[inline]
    pub(crate) fn overlap_guard(
        &mut self,
        ball: usize,
        overlap: f64,
        max_overlap: f64,
        reason: impl FnOnce() -> String,
    ) {
        if overlap > max_overlap && self.diverged.is_none() {
            self.diverged = Some((ball, reason()));
        }
    }

    /// The step's flows as the observers take them (J): work terms, normal, tangential
    /// (dashpot + slider) and the rest (rolling, cohesion, body effects, contact
    /// expressions, added in that order).
    pub(crate) fn flows(&self) -> StepFlows {
        let s = &self.contacts;
        StepFlows {
            work_wall: self.work_wall,
            work_pseudo: self.work_pseudo,
            work_body: self.work_body,
            e_normal: s.normal,
            e_tangential: s.tangential(),
            e_other: s.rolling + s.cohesion + self.dissipated_body + s.other,
        }
    }
}
