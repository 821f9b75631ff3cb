//! Stopping a job on a signal: the error a stopped run returns ([`Interrupted`]), work run on
//! a thread of its own that a signal can leave behind while the job returns, and the points
//! where a test can have the process killed ([`kill_point`]).

use anyhow::Result;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Arc;
use std::time::Duration;

/// A run stopped by a signal; the finished chunks are staged for `run --resume`. The binary
/// exits with 128 + the signal number (130 for SIGINT, 143 for SIGTERM).
#[derive(Debug, thiserror::Error)]
#[error(
    "interrupted by {}: {done} of {total} chunks are finished and kept in {}; run the same command with --resume to finish the run",
    signal_name(*.signal),
    .staging.display()
)]
pub struct Interrupted {
    pub signal: i32,
    pub done: usize,
    pub total: usize,
    pub staging: PathBuf,
}

/// `SIGINT`, `SIGTERM` or `signal N`.
pub fn signal_name(signal: i32) -> String {
    match signal {
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}

/// Which signal, if any, asked the run to stop.
pub fn stopped(stop: Option<&Arc<AtomicUsize>>) -> Option<i32> {
    stop.map(|s| s.load(Ordering::SeqCst) as i32).filter(|&s| s != 0)
}

/// Runs `f` on a thread of its own and waits for it, unless `stop` is raised first: then
/// the thread is left to itself (the binary exits, ending it) and the signal is returned.
pub fn unless_stopped<T: Send + 'static>(
    stop: Option<&Arc<AtomicUsize>>,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<std::result::Result<T, i32>> {
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::Builder::new().name("sweep-chunk".into()).spawn(move || {
        let _ = tx.send(f());
    })?;
    loop {
        let got = match stop {
            Some(_) => rx.recv_timeout(Duration::from_millis(25)),
            None => rx.recv().map_err(|_| RecvTimeoutError::Disconnected),
        };
        match got {
            Ok(v) => {
                let _ = handle.join();
                return Ok(Ok(v));
            }
            Err(RecvTimeoutError::Timeout) => {
                if let Some(sig) = stopped(stop) {
                    return Ok(Err(sig));
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                return match handle.join() {
                    Err(panic) => std::panic::resume_unwind(panic),
                    Ok(()) => Err(anyhow::anyhow!("the worker thread ended without a result")),
                };
            }
        }
    }
}

/// The environment variable that names a [`KILL_POINTS`] step at which the process kills
/// itself (fault injection for the tests of publishing; unset, nothing happens).
pub const KILL_AT_ENV: &str = "SWEEP_GPU_KILL_AT";

/// Every step of publishing a run, in order, where [`kill_point`] can stop the process: before
/// each piece of staging bookkeeping is dropped, before the swap into place, and before the
/// previous run is removed. A kill at any of them must leave what `run --resume` completes.
pub const KILL_POINTS: &[&str] = &[
    "publish:run.json",
    "publish:journal.jsonl",
    "publish:history.jsonl",
    "publish:parts",
    "publish:swap",
    "publish:old",
];

/// Kills the process with SIGKILL, which nothing can catch or clean up after, when
/// [`KILL_AT_ENV`] names `point`.
pub fn kill_point(point: &str) {
    debug_assert!(KILL_POINTS.contains(&point), "{point} is not a kill point");
    if std::env::var_os(KILL_AT_ENV).is_some_and(|v| v == point) {
        // SAFETY: kill(2) on this process; no memory is touched.
        unsafe {
            libc::kill(libc::getpid(), libc::SIGKILL);
        }
    }
}
