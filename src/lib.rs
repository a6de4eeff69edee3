//! # pmill_rs
//!
//! PMILL, the two-dimensional distinct-element model of grinding balls in a planetary ball
//! mill of Dallimore & McCormick, as a Rust core with Python bindings. All quantities are
//! SI (m, kg, s, N, J, W, rad).
//!
//! The core is split by concern:
//! - [`params`]: the [`Model`] (mill, balls, contact laws, frame, time step, recording) and
//!   its validation, with the paper's Fritsch Pulverisette 5 preset ([`Model::paper`]);
//! - [`laws`]: contact laws composed of normal, tangential, rolling and cohesion parts;
//! - [`effects`]: body forces (the plug-in slot for non-contact physical effects);
//! - [`catalog`]: the physical effects the paper leaves out, by name, with parameters;
//! - [`expr`]: user-defined effects as expressions evaluated in the step;
//! - [`contact`]: the persistent contact map and collision events;
//! - [`dissipation`]: the six channels a contact's dissipation is booked in;
//! - [`geometry`] and [`broad_phase`]: the narrow phase (closed-form, held equal to parry's)
//!   and the neighbour list;
//! - [`frame`]: the wall's kinematics, the pseudo-forces and the vial-frame mapping;
//! - [`sim`]: the step pipeline ([`Simulation`]);
//! - [`books`]: the energy ledger and one step's books;
//! - [`starts`]: the start states (the lattice at rest and an ensemble's starts);
//! - [`free_flight`]: the acceleration of a ball touching nothing ([`FreeFlight`]);
//! - [`observe`]: departures, slip factor, energies, maps, histograms;
//! - [`droptest`]: the paper's calibration experiment;
//! - [`timestep`]: the accuracy-controlled time step (`dt = "auto"`);
//! - [`checkpoint`]: bit-exact save and restore.
//!
//! ```
//! use pmill_rs::{Model, Simulation};
//! let model = Model::paper(8, 0.5).unwrap();
//! let mut sim = Simulation::new(model).unwrap();
//! sim.run_steps(1000).unwrap();
//! assert!(sim.time > 0.0);
//! ```
#![warn(missing_docs)]

pub mod batch;
pub mod books;
pub mod broad_phase;
pub mod catalog;
pub mod checkpoint;
pub mod contact;
pub mod dissipation;
pub mod droptest;
pub mod effects;
pub mod error;
pub mod expr;
pub mod frame;
pub mod free_flight;
pub mod geometry;
pub mod laws;
pub mod observe;
pub mod params;
pub mod physics;
pub mod sim;
pub mod starts;
pub mod timestep;

#[cfg(feature = "python")]
mod python;

pub use batch::{Batch, LanePlan};
pub use contact::{CollisionEvent, ContactKind, WALL};
pub use dissipation::Dissipation;
pub use error::{PmillError, Result};
pub use free_flight::FreeFlight;
pub use params::Model;
pub use physics::{Physics, GRAVITY};
pub use sim::Simulation;
