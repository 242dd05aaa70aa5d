//! A progress line on standard error for long runs — only when it is a terminal and
//! without `--quiet`, so logs and CI output stay clean.

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicU64, Ordering};

/// Counts finished units of work and redraws `label done/total` in place.
pub struct Progress {
    label: String,
    total: u64,
    done: AtomicU64,
    shown: AtomicU64,
    enabled: bool,
}

impl Progress {
    /// A progress line for `total` units, shown only on a terminal (not with `--quiet`).
    pub fn new(label: impl Into<String>, total: u64) -> Self {
        Progress {
            label: label.into(),
            total,
            done: AtomicU64::new(0),
            shown: AtomicU64::new(u64::MAX),
            enabled: std::io::stderr().is_terminal() && !crate::ui::quiet(),
        }
    }

    /// One more unit done.
    pub fn tick(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        // Redraw only when the percentage changes: a run may tick a million times.
        let percent = done * 100 / self.total.max(1);
        if self.enabled && self.shown.swap(percent, Ordering::Relaxed) != percent {
            let width = 30;
            let filled = (done * width / self.total.max(1)) as usize;
            let bar: String = "█".repeat(filled) + &"·".repeat(width as usize - filled.min(width as usize));
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r{} {bar} {done}/{}", self.label, self.total);
            let _ = err.flush();
        }
    }

    /// Clears the line.
    pub fn finish(&self) {
        if self.enabled {
            let _ = write!(std::io::stderr().lock(), "\r\x1b[2K");
        }
    }
}

/// A line `label: working… 12 s` redrawn every second on a terminal, for work
/// that cannot count its units (`tune`'s bounds and searches); cleared on drop.
pub struct Ticker {
    stop: Option<std::sync::mpsc::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Ticker {
    /// Starts the line (only on a terminal, not with `--quiet`).
    pub fn start(label: &str) -> Ticker {
        if !std::io::stderr().is_terminal() || crate::ui::quiet() {
            return Ticker { stop: None, thread: None };
        }
        let (stop, stopped) = std::sync::mpsc::channel::<()>();
        let label = label.to_string();
        let thread = std::thread::Builder::new()
            .name("ticker".into())
            .spawn(move || {
                let start = std::time::Instant::now();
                loop {
                    {
                        let mut err = std::io::stderr().lock();
                        let _ = write!(err, "\r{label}: working… {} s", start.elapsed().as_secs());
                        let _ = err.flush();
                    }
                    match stopped.recv_timeout(std::time::Duration::from_secs(1)) {
                        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                        _ => break,
                    }
                }
                let _ = write!(std::io::stderr().lock(), "\r\x1b[2K");
            })
            .ok();
        Ticker { stop: Some(stop), thread }
    }
}

impl Drop for Ticker {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
