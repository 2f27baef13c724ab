//! Progress of long work (data generation, training, the demo's runs): a
//! bar ([`indicatif`]) when standard error is a terminal, and plain lines
//! otherwise — about ten per job, so that a log or a CI run shows where a
//! job is without drowning in updates.
//!
//! ```
//! use infeat_sim::world::progress::Progress;
//!
//! let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::<u8>::new()));
//! let sink = infeat_sim::world::progress::SharedSink(lines.clone());
//! let p = Progress::plain_to("demo: runs", 20, Box::new(sink));
//! for k in 0..20 {
//!     p.inc(|| format!("run {k}"));
//! }
//! let text = String::from_utf8(lines.lock().unwrap().clone()).unwrap();
//! assert_eq!(text.lines().count(), 10);
//! assert!(text.ends_with("demo: runs 20/20 (100 %) run 19\n"));
//! ```

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use indicatif::{ProgressBar, ProgressStyle};

/// A job of `total` steps; shared by reference between threads.
pub struct Progress {
    label: String,
    total: u64,
    done: AtomicU64,
    out: Output,
}

enum Output {
    Bar(ProgressBar),
    /// Plain lines at every tenth of the job, into the sink.
    Lines(Mutex<Box<dyn Write + Send>>),
}

/// A `Write` into a shared buffer (for tests and examples of the plain
/// output).
#[derive(Debug, Clone, Default)]
pub struct SharedSink(pub Arc<Mutex<Vec<u8>>>);

impl Write for SharedSink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self.0.lock() {
            Ok(mut v) => {
                v.extend_from_slice(buf);
                Ok(buf.len())
            }
            Err(_) => Err(std::io::Error::other("sink poisoned")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Progress {
    /// A bar on standard error if it is a terminal, else plain lines there.
    pub fn new(label: &str, total: u64) -> Self {
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new(total);
            if let Ok(style) =
                ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {wide_msg} {eta}")
            {
                bar.set_style(style.progress_chars("=> "));
            }
            bar.set_prefix(label.to_owned());
            Progress {
                label: label.to_owned(),
                total,
                done: AtomicU64::new(0),
                out: Output::Bar(bar),
            }
        } else {
            Self::plain_to(label, total, Box::new(std::io::stderr()))
        }
    }

    /// Plain lines into `sink`, whatever standard error is.
    pub fn plain_to(label: &str, total: u64, sink: Box<dyn Write + Send>) -> Self {
        Progress {
            label: label.to_owned(),
            total,
            done: AtomicU64::new(0),
            out: Output::Lines(Mutex::new(sink)),
        }
    }

    /// One more step done; `message` (built only when shown) says what.
    /// Steps beyond the total are counted but not shown.
    pub fn inc(&self, message: impl FnOnce() -> String) {
        match &self.out {
            Output::Bar(bar) => {
                let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
                if done <= self.total {
                    bar.set_message(message());
                    bar.inc(1);
                }
                if done == self.total {
                    bar.finish();
                }
            }
            Output::Lines(sink) => {
                // Counted under the sink's lock, so that lines from several
                // threads come out in the order of their counts.
                let Ok(mut w) = sink.lock() else {
                    return;
                };
                let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
                // A line each time the count crosses a tenth of the total.
                let tenth = |d: u64| d.saturating_mul(10) / self.total.max(1);
                if done <= self.total && (tenth(done) > tenth(done - 1) || done == self.total) {
                    let pct = done.saturating_mul(100) / self.total.max(1);
                    let _ = writeln!(
                        w,
                        "{} {done}/{} ({pct} %) {}",
                        self.label,
                        self.total,
                        message()
                    );
                }
            }
        }
    }
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Progress")
            .field("label", &self.label)
            .field("done", &self.done.load(Ordering::Relaxed))
            .field("total", &self.total)
            .field("bar", &matches!(self.out, Output::Bar(_)))
            .finish()
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        // A job left early (an error) keeps its bar where it stopped.
        if let Output::Bar(bar) = &self.out {
            if !bar.is_finished() {
                bar.abandon();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines_for(total: u64, threads: u64) -> Vec<String> {
        let sink = SharedSink::default();
        let p = Progress::plain_to("job", total, Box::new(sink.clone()));
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(|| {
                    for _ in 0..total / threads {
                        p.inc(|| "step".into());
                    }
                });
            }
        });
        let text = String::from_utf8(sink.0.lock().expect("sink").clone()).expect("utf-8");
        text.lines().map(str::to_owned).collect()
    }

    /// A line at every tenth of the job (every step of a short one), once
    /// each and in order even when two threads count, the last at 100 %.
    #[test]
    fn plain_lines_come_at_each_tenth() {
        for (total, threads, expected) in [
            (1, 1, 1),
            (3, 1, 3),
            (7, 1, 7),
            (1000, 1, 10),
            (1000, 2, 10),
        ] {
            let lines = lines_for(total, threads);
            assert_eq!(lines.len(), expected, "total {total}: {lines:?}");
            let counts: Vec<u64> = lines
                .iter()
                .map(|l| {
                    l.split(['/', ' '])
                        .nth(1)
                        .and_then(|c| c.parse().ok())
                        .expect("count")
                })
                .collect();
            assert!(
                counts.windows(2).all(|w| w[0] < w[1]),
                "in order: {lines:?}"
            );
            assert_eq!(
                lines.last().map(String::as_str),
                Some(format!("job {total}/{total} (100 %) step").as_str())
            );
        }
    }
}
