//! Run output: fields.h5 (+ fields.xdmf), history.csv and summary.json.
//!
//! Every file is written under a temporary name and renamed into place only
//! when it is whole, so a run that dies never leaves a file that looks done.

pub mod h5;
pub mod history;
pub mod lammps;
pub mod summary;
pub mod xdmf;

use std::path::Path;

/// Write `bytes` to `path` atomically: a temporary file, fsync, then rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}
