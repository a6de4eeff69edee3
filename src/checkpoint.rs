//! Checkpoints: the format of a saved simulation. The simulation hands over its state as a
//! serialisable value (`Simulation` with its per-step scratch skipped: model, balls,
//! contact map with its spring states, time, energy ledger, observers, undrained events);
//! this module owns how it is written: a magic tag, a format version (so that a file from
//! another version is refused with a clear error rather than misread) and the postcard
//! encoding. It knows nothing of the simulation, so the simulation depends on it and not
//! the reverse.

use crate::error::{PmillError, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;

const MAGIC: &[u8; 8] = b"PMILLCK\0";
/// Checkpoint format version; bump when any saved structure changes.
pub const FORMAT_VERSION: u32 = 3;

/// `state` behind the header (magic tag, [`FORMAT_VERSION`] little-endian) in postcard.
pub fn encode<S: Serialize>(state: &S) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(4096);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    let body = postcard::to_stdvec(state).map_err(|e| PmillError::Checkpoint(format!("could not serialise: {e}")))?;
    out.extend_from_slice(&body);
    Ok(out)
}

/// The state [`encode`] wrote; a bad header, another format version or a corrupt body is
/// refused.
pub fn decode<S: DeserializeOwned>(bytes: &[u8]) -> Result<S> {
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return Err(PmillError::Checkpoint("not a pmill_rs checkpoint (bad header)".into()));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if version != FORMAT_VERSION {
        return Err(PmillError::Checkpoint(format!(
            "checkpoint format version {version}, this pmill_rs reads version {FORMAT_VERSION}"
        )));
    }
    postcard::from_bytes(&bytes[12..]).map_err(|e| PmillError::Checkpoint(format!("corrupt checkpoint: {e}")))
}
