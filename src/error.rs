//! Errors of the core. The Python layer maps each variant to one exception class
//! (`python/errors.rs`), so every message here is written for the end user: it names the
//! field, the value and what would be valid.

use thiserror::Error;

/// Everything that can go wrong in the core.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PmillError {
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{field}` = {value}: {expected}")]
    InvalidParameter {
        /// Parameter name as the user spells it (e.g. `ball_radius`).
        field: String,
        /// The offending value, formatted.
        value: String,
        /// The valid range or rule, in words.
        expected: String,
    },
    /// The time step cannot resolve a contact of the chosen law.
    #[error(
        "invalid parameter `dt` = {dt:e} s: too large for the contact law. At the reference impact \
         speed {v_ref:.2} m/s a {surface} contact lasts about {duration:.3e} s, which needs at least \
         {min_steps} steps; use dt <= {dt_max:.3e} s (the paper uses 1e-6 s)"
    )]
    TimeStepTooLarge {
        /// Requested time step (s).
        dt: f64,
        /// Largest accepted time step (s).
        dt_max: f64,
        /// Estimated shortest contact duration (s).
        duration: f64,
        /// Reference impact speed used for the estimate (m/s).
        v_ref: f64,
        /// Minimum number of steps per contact.
        min_steps: u32,
        /// "ball-wall" or "ball-ball".
        surface: &'static str,
    },
    /// A name (preset, surface, frame, effect) is not known.
    #[error("unknown {what} `{name}`; valid: {valid}")]
    UnknownName {
        /// What kind of name (e.g. "surface").
        what: String,
        /// The name given.
        name: String,
        /// Comma-separated list of the valid names.
        valid: String,
    },
    /// The integration produced a non-physical state.
    #[error(
        "simulation diverged at step {step} (t = {time:.6e} s), ball {ball}: {reason}. \
         Events emitted before this step are valid; reduce dt or check the parameters"
    )]
    Diverged {
        /// Step index at which divergence was detected.
        step: u64,
        /// Simulated time (s).
        time: f64,
        /// Index of the first offending ball.
        ball: usize,
        /// What was seen.
        reason: String,
    },
    /// A checkpoint could not be written or read.
    #[error("checkpoint error: {0}")]
    Checkpoint(String),
}

/// Shorthand result type of the core.
pub type Result<T> = std::result::Result<T, PmillError>;

pub(crate) fn invalid(field: &str, value: impl std::fmt::Display, expected: &str) -> PmillError {
    PmillError::InvalidParameter {
        field: field.to_string(),
        value: value.to_string(),
        expected: expected.to_string(),
    }
}

/// Check that `value` is finite and strictly positive.
pub(crate) fn positive(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, value, "must be finite and > 0"))
    }
}

/// Check that `value` is finite and >= 0.
pub(crate) fn non_negative(field: &str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, value, "must be finite and >= 0"))
    }
}

/// Check that `value` is finite.
pub(crate) fn finite(field: &str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, value, "must be finite"))
    }
}
