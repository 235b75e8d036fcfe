//! A bounded, deterministic mutation-fuzz pass over the case parser and the
//! HDF5 readers used by resume, run in CI. The same entry points back the
//! cargo-fuzz targets in `fuzz/` for long runs. Iterations:
//! `SPLAT_FUZZ_CASES` (default 100 000) and `SPLAT_FUZZ_H5` (default 3 000).
//! With `SPLAT_FUZZ_SEED_DIR` set, each pass also writes its seed files to
//! `$SPLAT_FUZZ_SEED_DIR/<target>/`, the starting corpus `fuzz/run` gives the
//! cargo-fuzz target of the same name.

use splat::fuzzing;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const TOKENS: [&[u8]; 14] = [
    b"1e308",
    b"-1e308",
    b"nan",
    b"inf",
    b"-0.0",
    b"0",
    b"18446744073709551616",
    b"\"\"",
    b"[]",
    b"{}",
    b"\"1 parsec\"",
    b"[[probes]]\n",
    b"[solver]\n",
    b"\n=\n",
];

fn mutate(rng: &mut Rng, seed: &[u8], corpus: &[Vec<u8>]) -> Vec<u8> {
    let mut d = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let n = d.len().max(1);
        match rng.below(7) {
            0 => {
                let i = rng.below(n);
                if i < d.len() {
                    d[i] ^= 1 << rng.below(8);
                }
            }
            1 => {
                let i = rng.below(n);
                d.insert(i.min(d.len()), rng.next() as u8);
            }
            2 => {
                let i = rng.below(n);
                let j = (i + rng.below(64)).min(d.len());
                d.drain(i.min(d.len())..j);
            }
            3 => {
                let t = TOKENS[rng.below(TOKENS.len())];
                let i = rng.below(n).min(d.len());
                d.splice(i..i, t.iter().copied());
            }
            4 => {
                let other = &corpus[rng.below(corpus.len())];
                if !other.is_empty() {
                    let a = rng.below(other.len());
                    let b = (a + rng.below(200)).min(other.len());
                    let i = rng.below(n).min(d.len());
                    d.splice(i..i, other[a..b].iter().copied());
                }
            }
            5 => d.truncate(rng.below(n)),
            _ => {
                // Replace a run of digits with an extreme value.
                if let Some(i) = (0..d.len())
                    .map(|k| (k + rng.below(n)) % d.len())
                    .find(|&k| d[k].is_ascii_digit())
                {
                    let mut j = i;
                    while j < d.len() && (d[j].is_ascii_digit() || d[j] == b'.') {
                        j += 1;
                    }
                    let t = TOKENS[rng.below(7)];
                    d.splice(i..j, t.iter().copied());
                }
            }
        }
    }
    d
}

fn iters(var: &str, default: usize) -> usize {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn toml_corpus() -> Vec<Vec<u8>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for dir in ["cases/seed", "cases/verification", "tests/bad_cases"] {
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            }
        }
    }
    files.sort();
    files.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// Write the seeds of target `name` for the cargo-fuzz pass, when asked to.
fn export_seeds(name: &str, corpus: &[Vec<u8>]) {
    let Some(root) = std::env::var_os("SPLAT_FUZZ_SEED_DIR") else {
        return;
    };
    let dir = Path::new(&root).join(name);
    std::fs::create_dir_all(&dir).unwrap();
    for (k, seed) in corpus.iter().enumerate() {
        std::fs::write(dir.join(format!("seed-{k:03}")), seed).unwrap();
    }
}

/// Run `n` mutated inputs through `f`; save and report any input that panics.
fn fuzz(name: &str, corpus: &[Vec<u8>], n: usize, mut f: impl FnMut(&[u8])) {
    export_seeds(name, corpus);
    let mut rng = Rng(0x5eed_0000 + name.len() as u64);
    let mut crashes: Vec<PathBuf> = Vec::new();
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("fuzz-{name}"));
    let _ = std::fs::create_dir_all(&out);
    let t = std::time::Instant::now();
    for k in 0..n {
        let seed = &corpus[rng.below(corpus.len())];
        let input = mutate(&mut rng, seed, corpus);
        if catch_unwind(AssertUnwindSafe(|| f(&input))).is_err() {
            let p = out.join(format!("crash-{k}.bin"));
            std::fs::write(&p, &input).unwrap();
            crashes.push(p);
        }
    }
    println!(
        "fuzz {name}: {n} inputs in {:.1} s, {} panics",
        t.elapsed().as_secs_f64(),
        crashes.len()
    );
    assert!(crashes.is_empty(), "{name}: inputs that panic: {crashes:?}");
}

#[test]
fn fuzz_case_parser() {
    let corpus = toml_corpus();
    std::panic::set_hook(Box::new(|_| {}));
    fuzz(
        "case_parser",
        &corpus,
        iters("SPLAT_FUZZ_CASES", 100_000),
        fuzzing::case_bytes,
    );
    let _ = std::panic::take_hook();
}

/// Seeds for the HDF5 readers: a real checkpoint and a real partial fields file.
fn h5_corpus(dir: &Path) -> (Vec<u8>, Vec<u8>) {
    use micro::{Fields, StateBlob};
    use splat::metrics::{MetricKind, MetricsTracker};
    let _ = std::fs::create_dir_all(dir);
    let mut blob = StateBlob::default();
    blob.put_f64("x", vec![1.0, 2.0, 3.0]);
    blob.put_u64("step", vec![7]);
    let state = splat::run::LoopState {
        next_frame: 1e-9,
        frame_dt: 1e-9,
        sample_every: 1,
        last_sampled_step: 7,
        frames_written: 1,
        history_rows: 1,
        wall_before_s: 0.0,
        metrics: MetricsTracker::new(MetricKind::Taylor { bar_body: 0 }),
        first_dt: 1e-12,
        window_start: (0.0, 0),
    };
    let ck = splat::checkpoint::write(dir, 7, 1e-9, &blob, &state).unwrap();
    let f = Fields {
        kind: Some(micro::CellKind::Hex8),
        coords0: vec![[0.0; 3]; 8],
        coords: vec![[0.0; 3]; 8],
        velocity: vec![[0.0; 3]; 8],
        node_mass: vec![1.0; 8],
        node_body: vec![0; 8],
        node_contact: vec![false; 8],
        cells: vec![[0, 1, 2, 3, 4, 5, 6, 7]],
        cell_body: vec![0],
        eroded: vec![false],
        eps_p: vec![0.0],
        temperature: vec![300.0],
        damage: vec![0.0],
        pressure: vec![0.0],
        von_mises: vec![0.0],
        volume: vec![1.0],
        ..Default::default()
    };
    let snap = splat::sim::Snapshot::Fe(f);
    let mut w = splat::output::h5::FieldWriter::create(dir, "fuzz", &snap).unwrap();
    w.write_frame(&snap).unwrap();
    w.flush().unwrap();
    drop(w);
    (
        std::fs::read(ck).unwrap(),
        std::fs::read(dir.join("fields.h5.partial")).unwrap(),
    )
}

#[test]
fn fuzz_hdf5_readers() {
    fuzzing::quiet_hdf5();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-h5-seeds");
    let (ck, fields) = h5_corpus(&dir);
    let n = iters("SPLAT_FUZZ_H5", 3_000);
    let scratch = dir.join("scratch-ck.h5");
    fuzz("checkpoint_reader", &[ck], n, |d| {
        fuzzing::checkpoint_bytes(d, &scratch)
    });
    let fdir = dir.join("scratch-fields");
    fuzz("fields_reader", &[fields], n, |d| {
        fuzzing::fields_bytes(d, &fdir)
    });
}

/// A real (short) coupled recording as the seed of the handshake reader.
fn handshake_seed(dir: &Path) -> Vec<u8> {
    let out = dir.join("coupled-seed");
    let _ = std::fs::remove_dir_all(&out);
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/coupled/fe_sph_small.toml");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_splat"))
        .args(["run"])
        .arg(&case)
        .args(["--set", "end_time=0.03 ns", "--out"])
        .arg(&out)
        .output()
        .expect("run splat");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    std::fs::read(out.join("handshake.h5")).expect("handshake.h5")
}

#[test]
fn fuzz_handshake_reader() {
    fuzzing::quiet_hdf5();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-handshake");
    let _ = std::fs::create_dir_all(&dir);
    let seed = handshake_seed(&dir);
    let n = iters("SPLAT_FUZZ_HANDSHAKE", 1_000);
    let scratch = dir.join("scratch-handshake.h5");
    fuzz("handshake_reader", &[seed], n, |d| {
        fuzzing::handshake_bytes(d, &scratch)
    });
}

/// Inputs the cargo-fuzz pass (`fuzz/run`) found, kept as regressions. This
/// checkpoint has a matching `.sum` and a dataset whose element type claims
/// gigabytes: before the bounded read it made HDF5 allocate over 4 GiB.
#[test]
fn fuzz_found_checkpoint_with_a_huge_element_type_is_refused() {
    fuzzing::quiet_hdf5();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-regressions");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("checkpoint_dtype_oom.h5");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(
        root.join("tests/fuzz_regressions/checkpoint_dtype_oom.h5"),
        &path,
    )
    .unwrap();
    splat::checkpoint::write_sum(&path).unwrap();
    let err = match splat::checkpoint::read(&path) {
        Ok(_) => panic!("a corrupt checkpoint was accepted"),
        Err(e) => e,
    };
    println!("refused: {err}");
    assert!(
        err.contains("more data than its") || err.contains("byte elements"),
        "{err}"
    );
}

/// Found by the guarded checkpoint target (`checkpoint_guarded`): a 5 KB
/// checkpoint whose f64 dataset claims 1,023,410,184-byte elements. libhdf5
/// read it, allocating 1 GB in the trial's child and again in the process
/// (1.7 s); `read_all` now refuses elements wider than splat writes.
#[test]
fn fuzz_found_checkpoint_with_gigabyte_elements_is_refused() {
    fuzzing::quiet_hdf5();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-regressions");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("checkpoint_dtype_1gb_elements.h5");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(
        root.join("tests/fuzz_regressions/checkpoint_dtype_1gb_elements.h5"),
        &path,
    )
    .unwrap();
    splat::checkpoint::write_sum(&path).unwrap();
    let clock = std::time::Instant::now();
    let err = match splat::checkpoint::read(&path) {
        Ok(_) => panic!("a corrupt checkpoint was accepted"),
        Err(e) => e,
    };
    let s = clock.elapsed().as_secs_f64();
    println!("refused in {s:.3} s (was 1.7 s and 1 GB): {err}");
    assert!(err.contains("1023410184-byte elements"), "{err}");
}

/// Found by the guarded checkpoint target: a 5 KB checkpoint whose
/// superblock makes libhdf5 1.10 allocate (and fill) 3.8 GB in `H5Fopen`.
/// Under the old fixed 4 GiB allowance the trial's child read it, and then
/// the process did too; the allowance is now 512 MiB + 4 × the file size.
#[test]
fn fuzz_found_checkpoint_whose_open_takes_gigabytes_is_refused() {
    fuzzing::quiet_hdf5();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-regressions");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("checkpoint_superblock_3_8gb.h5");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(
        root.join("tests/fuzz_regressions/checkpoint_superblock_3_8gb.h5"),
        &path,
    )
    .unwrap();
    splat::checkpoint::write_sum(&path).unwrap();
    let before = splat::output::summary::peak_rss_bytes();
    let clock = std::time::Instant::now();
    let err = match splat::checkpoint::read(&path) {
        Ok(_) => panic!("a checkpoint that takes 3.8 GB to open was accepted"),
        Err(e) => e,
    };
    let grew = splat::output::summary::peak_rss_bytes().saturating_sub(before);
    println!(
        "refused in {:.2} s, this process's peak grew {} MiB (tolerance 256): {err}",
        clock.elapsed().as_secs_f64(),
        grew >> 20
    );
    assert!(err.contains(path.to_str().unwrap()), "{err}");
    assert!(grew < 256 << 20);
}

/// A partial fields.h5 whose mesh arrays have the wrong rank: `reopen`
/// indexed the shape without checking it and panicked (found by `fuzz/run`).
#[test]
fn fuzz_found_fields_file_with_a_bad_mesh_shape_is_refused() {
    fuzzing::quiet_hdf5();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-regressions-fields");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(
        root.join("tests/fuzz_regressions/fields_bad_mesh_shape.h5"),
        dir.join("fields.h5.partial"),
    )
    .unwrap();
    match splat::output::h5::FieldWriter::reopen(&dir, 1) {
        Ok(_) => panic!("a corrupt fields file was accepted"),
        Err(e) => println!("refused: {e}"),
    }
}
