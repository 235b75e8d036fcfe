//! Entry points shared by the cargo-fuzz targets (`fuzz/`) and the bounded
//! fuzz pass CI runs (`tests/fuzz.rs`): each takes arbitrary bytes and must
//! return, never panic.

use crate::case::{parse_case, LoadedCase};
use std::path::Path;

/// Parse and validate arbitrary bytes as a case file (with the built-in materials).
pub fn case_bytes(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    if let Ok(case) = parse_case("fuzz.toml", &text, &[]) {
        let lc = LoadedCase {
            case,
            path: "fuzz.toml".into(),
            library: crate::case::builtin_library_for_fuzz(),
        };
        let _ = crate::validate::validate(&lc);
    }
}

/// Read arbitrary bytes as a checkpoint file (the reader `--resume` uses).
/// Damaged bytes stop at the `.sum` check, before HDF5 parses anything.
/// Past it (bytes given a matching sum), libhdf5 1.10 itself crashes on
/// crafted files within a thousand inputs (SIGSEGV in H5VM_memcpyvv), so
/// this target stops at the check; see fuzz/README.md.
pub fn checkpoint_bytes(data: &[u8], scratch: &Path) {
    if std::fs::write(scratch, data).is_ok() {
        let _ = crate::checkpoint::read(scratch);
    }
}

/// Read arbitrary bytes as a partial fields.h5 to resume into.
pub fn fields_bytes(data: &[u8], dir: &Path) {
    if std::fs::create_dir_all(dir).is_ok()
        && std::fs::write(dir.join("fields.h5.partial"), data).is_ok()
    {
        let _ = crate::output::h5::FieldWriter::reopen(dir, 1);
    }
}

/// Read arbitrary bytes as a recorded `handshake.h5` (the reader replay uses):
/// open each sub-domain and stream every recorded segment.
/// In process and past the `.sum` check (a crafted file can carry a
/// matching sum), so the fuzzer explores libhdf5 itself; replay reads such a
/// file in a child process first (crate::isolate).
pub fn handshake_bytes(data: &[u8], scratch: &Path) {
    if std::fs::write(scratch, data).is_ok() {
        for k in 0..2 {
            let _ = crate::coupled::HandshakeReader::read_through(scratch, k);
        }
    }
}

/// The readers exactly as `--resume` and `replay` call them, guarded: each
/// input is given a matching `.sum` (as a crafted file could carry), so it
/// passes the check and meets the trial read in a child (crate::isolate)
/// and then, if the child read it, the read in this process. A libhdf5
/// crash or runaway inside the child must come back as an error; any crash
/// of this process is a defect of splat's guard. libFuzzer sees coverage of
/// the in-process read only (a child's coverage dies with it).
pub fn checkpoint_guarded(data: &[u8], scratch: &Path) {
    if std::fs::write(scratch, data).is_ok() && crate::checkpoint::write_sum(scratch).is_ok() {
        let _ = crate::checkpoint::read(scratch);
    }
}

/// A partial `fields.h5` as resume reopens it (`FieldWriter::reopen_checked`:
/// tried in a child on a copy, then reopened read-write here).
pub fn fields_guarded(data: &[u8], dir: &Path) {
    if std::fs::create_dir_all(dir).is_ok()
        && std::fs::write(dir.join("fields.h5.partial"), data).is_ok()
    {
        let _ = crate::output::h5::FieldWriter::reopen_checked(dir, 1);
    }
}

/// A `handshake.h5` as replay opens it (`HandshakeReader::open`), then every
/// segment streamed in this process, as replay does.
pub fn handshake_guarded(data: &[u8], scratch: &Path) {
    if std::fs::write(scratch, data).is_ok() && crate::checkpoint::write_sum(scratch).is_ok() {
        for k in 0..2 {
            if let Ok(mut reader) = crate::coupled::HandshakeReader::open(scratch, k) {
                while let Ok(Some(_)) = reader.next_segment() {}
            }
        }
    }
}

/// Silence HDF5's error-stack printing for the fuzz loops.
pub fn quiet_hdf5() {
    hdf5::silence_errors(true);
}
