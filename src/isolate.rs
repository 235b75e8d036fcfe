//! A trial read of an untrusted HDF5 file in a child process.
//!
//! The `.sum` sidecar stops files that were damaged or cut short, but not
//! files that were crafted (or damaged and then given a new sum). On such
//! files the libhdf5 1.10 that Debian 12 ships can crash (SIGSEGV in its
//! B-tree and heap code) or allocate without bound (fuzz/README.md). So a
//! read that may meet one runs first in a forked child, under a memory and a
//! time limit; the process itself reads the file only when the child read it
//! without error. libhdf5 is deterministic on the same bytes, so that read
//! succeeds here too, within the same memory. The child's error, or how it
//! died (a crash, a loop, an exhausted limit), becomes an error naming the
//! file, and nothing is lost.

use std::path::Path;

/// What the child may use before it is stopped.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Address space the child may add to what it inherits.
    pub extra_memory_bytes: u64,
    /// Wall-clock time (SIGALRM).
    pub seconds: u32,
}

/// For files a user hands to `--resume` or `replay`: memory of 512 MiB
/// plus 4 times the file's size (reading what splat writes is linear in
/// the file size), and 120 s. Small enough to stop a loop or a runaway
/// allocation quickly: libhdf5 1.10 allocates 3.8 GB opening a crafted
/// 5 KB file whose superblock claims a huge metadata block (found by the
/// guarded checkpoint campaign), which a fixed 4 GiB allowance let through.
pub fn untrusted(path: &Path) -> Limits {
    let len = std::fs::metadata(path).map_or(0, |m| m.len());
    Limits {
        extra_memory_bytes: (512 << 20) + 4 * len,
        seconds: 120,
    }
}

/// Run `read` in a forked child under `limits`. `Ok` when it succeeded
/// there; otherwise its error (sent back through a pipe), or how it died.
pub fn trial_read(
    path: &Path,
    limits: Limits,
    read: impl FnOnce() -> Result<(), String>,
) -> Result<(), String> {
    let cannot = |what: &str| {
        format!(
            "{}: cannot {what} the process that checks it: {}",
            path.display(),
            std::io::Error::last_os_error()
        )
    };
    let mut fds = [0; 2];
    // SAFETY: fills two descriptors we then own.
    if unsafe { libc::pipe(fds.as_mut_ptr()) } != 0 {
        return Err(cannot("connect to"));
    }
    // SAFETY: fork is called with no lock of ours held. The child runs only
    // `read` (libhdf5 and Rust allocation: glibc's fork resets the malloc
    // locks, and hdf5-metno's lock is taken only by this thread) and leaves
    // with _exit, so no destructor, atexit handler or buffered output of the
    // parent runs twice.
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        return Err(cannot("start"));
    }
    if pid == 0 {
        // SAFETY: the child's own copy of the read end.
        unsafe { libc::close(fds[0]) };
        limit_child(limits);
        let code = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(read)) {
            Ok(Ok(())) => 0,
            Ok(Err(message)) => {
                // SAFETY: the write end is ours; a short write only shortens the message.
                unsafe { libc::write(fds[1], message.as_ptr().cast(), message.len()) };
                FAILED
            }
            Err(_) => PANICKED,
        };
        // SAFETY: ends the child at once, as above.
        unsafe { libc::_exit(code) };
    }
    // SAFETY: the parent's copy of the write end, closed so the read ends;
    // the read end becomes a File that closes it.
    let message = unsafe {
        libc::close(fds[1]);
        let mut pipe = <std::fs::File as std::os::fd::FromRawFd>::from_raw_fd(fds[0]);
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut pipe, &mut text);
        text
    };
    let status = wait(pid).map_err(|e| format!("{}: checking it: {e}", path.display()))?;
    if libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == FAILED {
        return Err(message);
    }
    death(status, limits).map_or(Ok(()), |how| {
        Err(format!(
            "{}: not a readable HDF5 file: {how}; the file is damaged or was not written by splat",
            path.display()
        ))
    })
}

const FAILED: i32 = 1;
const PANICKED: i32 = 3;

fn limit_child(limits: Limits) {
    // The limit is on the whole address space, so it starts from what the
    // child inherited (the parent's mesh, thread stacks).
    let inherited = std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .unwrap_or(0)
        * 4096;
    let cap = inherited.saturating_add(limits.extra_memory_bytes);
    let rl = libc::rlimit {
        rlim_cur: cap,
        rlim_max: cap,
    };
    // SAFETY: plain system calls on this process.
    unsafe {
        // Die of the signal itself: an inherited handler (std's, or a
        // fuzzer's crash reporter) must not turn the crash into an exit
        // code or write reports from the child.
        for sig in [
            libc::SIGSEGV,
            libc::SIGBUS,
            libc::SIGABRT,
            libc::SIGALRM,
            libc::SIGFPE,
            libc::SIGILL,
        ] {
            libc::signal(sig, libc::SIG_DFL);
        }
        libc::setrlimit(libc::RLIMIT_AS, &rl);
        libc::alarm(limits.seconds);
    }
}

fn wait(pid: libc::pid_t) -> Result<i32, std::io::Error> {
    let mut status = 0;
    loop {
        // SAFETY: waits for our own child.
        if unsafe { libc::waitpid(pid, &mut status, 0) } == pid {
            return Ok(status);
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

/// How the child ended, if it did not return.
fn death(status: i32, limits: Limits) -> Option<String> {
    if libc::WIFEXITED(status) {
        return match libc::WEXITSTATUS(status) {
            0 => None,
            PANICKED => Some("the reader panicked on it".into()),
            c => Some(format!("the reader exited with code {c}")),
        };
    }
    let sig = libc::WTERMSIG(status);
    Some(match sig {
        libc::SIGALRM => format!(
            "reading it did not finish within {} s (libhdf5 loops on some crafted files)",
            limits.seconds
        ),
        libc::SIGABRT => format!(
            "reading it aborted (memory use over the {} MiB allowed, or a libhdf5 assertion)",
            limits.extra_memory_bytes >> 20
        ),
        libc::SIGSEGV | libc::SIGBUS => format!("libhdf5 crashed reading it (signal {sig})"),
        _ => format!("the reader was killed by signal {sig}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUICK: Limits = Limits {
        extra_memory_bytes: 256 << 20,
        seconds: 5,
    };

    #[test]
    fn a_read_that_succeeds_passes_and_an_error_comes_back() {
        assert_eq!(trial_read(Path::new("f.h5"), QUICK, || Ok(())), Ok(()));
        let e = trial_read(Path::new("f.h5"), QUICK, || Err("f.h5: no group".into()));
        assert_eq!(e, Err("f.h5: no group".to_string()));
    }

    #[test]
    fn a_crash_a_loop_and_a_runaway_allocation_become_errors() {
        // std's stack-overflow handler returns from a raised SIGSEGV (a
        // real fault repeats and kills), so the handler is reset first.
        let crash = trial_read(Path::new("f.h5"), QUICK, || unsafe {
            libc::signal(libc::SIGSEGV, libc::SIG_DFL);
            libc::raise(libc::SIGSEGV);
            Ok(())
        });
        println!("{crash:?}");
        assert!(crash.unwrap_err().contains("crashed"));
        let looped = trial_read(
            Path::new("f.h5"),
            Limits {
                seconds: 1,
                ..QUICK
            },
            || loop {
                std::hint::spin_loop()
            },
        );
        println!("{looped:?}");
        assert!(looped.unwrap_err().contains("within 1 s"));
        let grown = trial_read(Path::new("f.h5"), QUICK, || {
            let mut keep: Vec<Vec<u8>> = Vec::new();
            loop {
                keep.push(vec![1u8; 64 << 20]);
            }
        });
        println!("{grown:?}");
        assert!(grown.unwrap_err().contains("aborted"));
        let panicked = trial_read(Path::new("f.h5"), QUICK, || -> Result<(), String> {
            panic!("on purpose")
        });
        assert!(panicked.unwrap_err().contains("panicked"));
    }
}
