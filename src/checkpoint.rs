//! Checkpoints: `DIR/checkpoint-<step>.h5`, written to a temporary name and
//! renamed when whole; the last two are kept. A checkpoint holds the model's
//! state arrays bit for bit and the run loop's state, so a resumed run ends
//! bitwise identical to an uninterrupted one. Beside it, a copy of the
//! partial fields file as it was at that moment (`….fields.h5`).
//!
//! Every checkpoint file has a `.sum` sidecar (length and FNV-1a 64 hash),
//! verified before any HDF5 call: fuzzing found that libhdf5 1.10 can crash
//! (a memcpy in H5Dread) on a corrupt file, so corrupt bytes must never reach it.

use crate::output::h5::read_all;
use crate::run::LoopState;
use micro::StateBlob;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// Set by SIGINT or SIGTERM; the run loop checkpoints and stops when it sees it.
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            let _ = signal_hook::flag::register(sig, Arc::clone(&flag));
        }
        flag
    })
    .clone()
}

pub struct Checkpoint {
    pub model: StateBlob,
    pub state: LoopState,
}

/// FNV-1a 64-bit hash and length of a file: enough to detect a truncated or
/// damaged file. Streamed, so that hashing a handshake recording of
/// gigabytes does not hold it in memory.
fn fnv1a64_file(path: &Path) -> std::io::Result<(u64, usize)> {
    use std::io::Read;
    let mut file = std::fs::File::open(path)?;
    let mut buf = vec![0u8; 1 << 20];
    let (mut h, mut len): (u64, usize) = (0xcbf29ce484222325, 0);
    loop {
        let n = match file.read(&mut buf) {
            Ok(0) => return Ok((h, len)),
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        for &b in &buf[..n] {
            h ^= b as u64;
            h = h.wrapping_mul(0x100000001b3);
        }
        len += n;
    }
}

fn sum_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".sum");
    PathBuf::from(s)
}

/// Write the `.sum` sidecar of a finished file.
pub fn write_sum(path: &Path) -> std::io::Result<()> {
    let (hash, len) = fnv1a64_file(path)?;
    let line = format!("fnv1a64 {hash:016x} {len}\n");
    crate::output::write_atomic(&sum_path(path), line.as_bytes())
}

/// Check a file against its `.sum` sidecar; only then may HDF5 open it.
pub fn verify_sum(path: &Path) -> Result<(), String> {
    let sum = std::fs::read_to_string(sum_path(path)).map_err(|e| format!("no checksum ({e})"))?;
    let mut it = sum.split_whitespace();
    let (algo, hash, len) = (it.next(), it.next(), it.next());
    let (actual, actual_len) = fnv1a64_file(path).map_err(|e| e.to_string())?;
    match (
        algo,
        hash.and_then(|h| u64::from_str_radix(h, 16).ok()),
        len.and_then(|l| l.parse::<usize>().ok()),
    ) {
        (Some("fnv1a64"), Some(h), Some(l)) if l == actual_len && h == actual => Ok(()),
        (Some("fnv1a64"), Some(_), Some(l)) => Err(format!(
            "damaged or truncated ({actual_len} bytes, checksum made for {l})"
        )),
        _ => Err("unreadable checksum".into()),
    }
}

fn list(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    let n = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                    n.starts_with("checkpoint-") && n.ends_with(".h5") && !n.ends_with(".fields.h5")
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The copy of the partial fields file kept with a checkpoint.
pub fn fields_copy(ckpt: &Path) -> PathBuf {
    ckpt.with_extension("fields.h5")
}

fn remove(ckpt: &Path) {
    for p in [
        ckpt.to_path_buf(),
        sum_path(ckpt),
        fields_copy(ckpt),
        sum_path(&fields_copy(ckpt)),
    ] {
        let _ = std::fs::remove_file(p);
    }
}

/// Remove all checkpoints (a fresh run, or a finished one).
pub fn clear(dir: &Path) {
    for p in list(dir) {
        remove(&p);
    }
}

pub fn write(
    dir: &Path,
    step: u64,
    time: f64,
    model: &StateBlob,
    state: &LoopState,
) -> hdf5::Result<PathBuf> {
    let path = dir.join(format!("checkpoint-{step:012}.h5"));
    let tmp = dir.join(format!("checkpoint-{step:012}.h5.tmp"));
    {
        let f = hdf5::File::create(&tmp)?;
        f.new_attr::<f64>().create("time")?.write_scalar(&time)?;
        f.new_attr::<u64>().create("step")?.write_scalar(&step)?;
        let json =
            serde_json::to_string(state).map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
        let bytes = json.as_bytes();
        f.new_dataset::<u8>()
            .shape(bytes.len())
            .create("loop_state_json")?
            .write_raw(bytes)?;
        let g = f.create_group("model")?;
        for (name, v) in &model.f64s {
            g.new_dataset::<f64>()
                .shape(v.len())
                .create(format!("f64.{name}").as_str())?
                .write_raw(&v[..])?;
        }
        for (name, v) in &model.u64s {
            g.new_dataset::<u64>()
                .shape(v.len())
                .create(format!("u64.{name}").as_str())?
                .write_raw(&v[..])?;
        }
        // Written last: a checkpoint without it was cut short.
        f.new_attr::<u8>().create("complete")?.write_scalar(&1u8)?;
        f.flush()?;
    }
    let io = |e: std::io::Error| hdf5::Error::from(e.to_string().as_str());
    std::fs::File::open(&tmp)
        .and_then(|f| f.sync_all())
        .map_err(io)?;
    // The fields file as it stands now (flushed by the caller), with its sum.
    let partial = dir.join("fields.h5.partial");
    if partial.is_file() {
        let copy = fields_copy(&path);
        std::fs::copy(&partial, &copy).map_err(io)?;
        write_sum(&copy).map_err(io)?;
    }
    std::fs::rename(&tmp, &path).map_err(io)?;
    write_sum(&path).map_err(io)?;
    let all = list(dir);
    for old in all.iter().take(all.len().saturating_sub(2)) {
        remove(old);
    }
    Ok(path)
}

/// Read one checkpoint; any defect is an error naming the file.
/// The sum is checked, then the file is read once in a child process
/// (crate::isolate) before this process reads it.
pub fn read(path: &Path) -> Result<Checkpoint, String> {
    let e = |m: String| format!("{}: not a valid checkpoint: {m}", path.display());
    verify_sum(path).map_err(e)?;
    crate::isolate::trial_read(path, crate::isolate::untrusted(path), || {
        read_in_process(path).map(|_| ())
    })?;
    read_in_process(path)
}

/// Read a checkpoint without the checks of `read`: for the fuzzer.
pub fn read_in_process(path: &Path) -> Result<Checkpoint, String> {
    let e = |m: String| format!("{}: not a valid checkpoint: {m}", path.display());
    let f = hdf5::File::open(path).map_err(|x| e(x.to_string()))?;
    let len = crate::output::h5::file_len(path).map_err(|x| e(x.to_string()))?;
    let complete: u8 = f
        .attr("complete")
        .and_then(|a| a.read_scalar())
        .map_err(|_| e("it was cut short".into()))?;
    if complete != 1 {
        return Err(e("it was cut short".into()));
    }
    let json = f
        .dataset("loop_state_json")
        .and_then(|d| read_all::<u8>(&d, len))
        .map_err(|x| e(x.to_string()))?;
    let state: LoopState = serde_json::from_slice(&json).map_err(|x| e(x.to_string()))?;
    let g = f.group("model").map_err(|x| e(x.to_string()))?;
    let mut model = StateBlob::default();
    let mut names = g.member_names().map_err(|x| e(x.to_string()))?;
    names.sort();
    for n in names {
        let d = g.dataset(&n).map_err(|x| e(x.to_string()))?;
        if let Some(name) = n.strip_prefix("f64.") {
            model.put_f64(
                name,
                read_all::<f64>(&d, len).map_err(|x| e(x.to_string()))?,
            );
        } else if let Some(name) = n.strip_prefix("u64.") {
            model.put_u64(
                name,
                read_all::<u64>(&d, len).map_err(|x| e(x.to_string()))?,
            );
        } else {
            return Err(e(format!("unknown dataset '{n}'")));
        }
    }
    Ok(Checkpoint { model, state })
}

/// The newest checkpoint that reads back whole, falling back to the older one.
pub fn newest_valid(dir: &Path) -> Result<(PathBuf, Checkpoint), String> {
    let all = list(dir);
    if all.is_empty() {
        return Err(format!(
            "{}: no checkpoint to resume from (run with --checkpoint-every)",
            dir.display()
        ));
    }
    let mut errors = Vec::new();
    for p in all.iter().rev() {
        match read(p) {
            Ok(c) => return Ok((p.clone(), c)),
            Err(m) => errors.push(m),
        }
    }
    Err(errors.join("; "))
}
