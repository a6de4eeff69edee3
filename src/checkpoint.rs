//! Checkpoints: the whole [`Simulation`] (model, balls, contact map with its spring
//! states, time, energy ledger, observers, undrained events) in postcard, behind a magic
//! tag and a format version so that a file from another version is refused with a clear
//! error rather than misread.

use crate::error::{PmillError, Result};
use crate::sim::Simulation;

const MAGIC: &[u8; 8] = b"PMILLCK\0";
/// Checkpoint format version; bump when any saved structure changes.
pub const FORMAT_VERSION: u32 = 3;

pub(crate) fn save(sim: &Simulation) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(4096);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    let body = postcard::to_stdvec(sim).map_err(|e| PmillError::Checkpoint(format!("could not serialise: {e}")))?;
    out.extend_from_slice(&body);
    Ok(out)
}

pub(crate) fn load(bytes: &[u8]) -> Result<Simulation> {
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
