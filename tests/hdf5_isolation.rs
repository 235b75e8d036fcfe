//! Files on which the system libhdf5 (1.10) crashes or allocates without
//! bound, found by `fuzz/run` (fuzz/README.md) and kept gzipped in
//! `tests/fuzz_regressions/libhdf5/`. Read in process they would kill the
//! test; through the trial read of `splat::isolate` each must come back as
//! an error naming the file, or (with a libhdf5 that reads it) as a normal
//! result. The in-process readers are what the fuzz targets drive.

use splat::isolate::{trial_read, Limits};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Tight limits, so the runaway allocations stop in about a second.
const TEST_LIMITS: Limits = Limits {
    extra_memory_bytes: 512 << 20,
    seconds: 30,
};

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("hdf5-isolation");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn gunzip(name: &str, to: &Path) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_regressions/libhdf5")
        .join(name);
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(&std::fs::read(path).unwrap()[..])
        .read_to_end(&mut out)
        .unwrap();
    std::fs::write(to, out).unwrap();
}

#[test]
fn crafted_handshake_files_come_back_as_errors() {
    splat::fuzzing::quiet_hdf5();
    for name in [
        "handshake_segv_group_btree.h5.gz",
        "handshake_local_heap_growth.h5.gz",
        "handshake_local_heap_growth_2.h5.gz",
    ] {
        let path = scratch(name.trim_end_matches(".gz"));
        gunzip(name, &path);
        for k in 0..2 {
            let clock = std::time::Instant::now();
            let r = trial_read(&path, TEST_LIMITS, || {
                splat::coupled::HandshakeReader::read_through(&path, k)
            });
            println!(
                "{name}, sub-domain {k}: {} in {:.1} s",
                r.as_ref().err().map_or("read", |e| e.as_str()),
                clock.elapsed().as_secs_f64()
            );
            if let Err(e) = r {
                assert!(e.contains(path.to_str().unwrap()), "{e}");
            }
        }
    }
}

/// The partial fields.h5 a resume reopens: `reopen_checked` tries the
/// reopen on a copy in a child, leaves no trial copy behind, and the
/// process goes on to report the error.
#[test]
fn a_crafted_fields_file_comes_back_as_an_error_from_reopen_checked() {
    splat::fuzzing::quiet_hdf5();
    let dir = scratch("fields-crafted");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    gunzip(
        "fields_segv_group_iteration.h5.gz",
        &dir.join("fields.h5.partial"),
    );
    let r = splat::output::h5::FieldWriter::reopen_checked(&dir, 1);
    let e = match r {
        Ok(_) => "reopened".to_string(),
        Err(e) => e,
    };
    println!("fields_segv_group_iteration: {e}");
    assert!(e.contains("fields.h5.partial"), "{e}");
    assert!(!dir.join(".reopen-trial").exists());
}

/// The guarded fuzz targets' entry points (the readers exactly as resume and
/// replay call them, each input given a matching `.sum`) return on the
/// kept SIGSEGV inputs, where the in-process targets die. The heap-growth
/// inputs are left out: under the real 4 GiB limit each takes ~9 s.
#[test]
fn the_guarded_fuzz_entry_points_survive_the_kept_crashes() {
    splat::fuzzing::quiet_hdf5();
    let read = |name: &str| {
        let path = scratch(&format!("guarded-{name}"));
        gunzip(name, &path);
        std::fs::read(&path).unwrap()
    };
    let btree = read("handshake_segv_group_btree.h5.gz");
    let iteration = read("fields_segv_group_iteration.h5.gz");
    splat::fuzzing::handshake_guarded(&btree, &scratch("guarded-handshake.h5"));
    splat::fuzzing::checkpoint_guarded(&btree, &scratch("guarded-checkpoint.h5"));
    let dir = scratch("guarded-fields");
    splat::fuzzing::fields_guarded(&iteration, &dir);
    assert!(
        !dir.join(".reopen-trial").exists(),
        "trial copy left behind"
    );
    println!("handshake, checkpoint and fields guarded entry points returned");
}
