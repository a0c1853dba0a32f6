//! Output writers (`docs/output.md`): VTK frames of particles, contacts and walls with their
//! `.pvd` collections ([`frames`]), the time series with its units ([`series`]), and the
//! final state ([`state`]).
//!
//! Every file except the time series is written atomically: to a temporary name in the same
//! folder, then renamed, so that a run killed at any moment leaves complete files only. The
//! time series is appended a line at a time and flushed after each line.

pub mod folder;
pub mod frames;
pub mod series;
pub mod state;

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::Path;

pub use frames::{FrameOptions, FrameWriter, Shown};
pub use series::Series;
pub use state::final_state_csv;

/// Writes `bytes` to `path` through a temporary file and a rename; the temporary file is
/// removed when the write fails (a full disk leaves nothing half written behind).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    let written = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_data()
    })();
    if let Err(e) = written.and_then(|()| fs::rename(&tmp, path)) {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    Ok(())
}
