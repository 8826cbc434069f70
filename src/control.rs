//! Steering long work from outside it: a cancel flag another thread can
//! set, a deadline, and a sink for progress. Graph builds and cost maps
//! take a [`Control`] and check it as they go, so a server can stop work
//! whose caller has gone or whose deadline has passed, and stream how far
//! it has got.
//!
//! A `Control` is a cheap handle: clones share the cancel flag, so the
//! worker keeps one and whoever may cancel keeps another.

use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Why work stopped before it finished.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error, serde::Serialize, serde::Deserialize,
)]
pub enum Interrupted {
    #[error("cancelled")]
    Cancelled,
    #[error("deadline exceeded")]
    DeadlineExceeded,
}

/// A stage of long work, as progress reports name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Graph build: transition thresholds from sampled window pairs.
    Thresholds,
    /// Graph build: the all-pairs window-distance pass.
    Distances,
    /// Graph build: exact re-check of the candidate transitions.
    Refine,
    /// Graph build: compact graph and pruning.
    Assemble,
    /// Cost map: placing the start states.
    Seed,
    /// Cost map: the exact search.
    Search,
    /// Cost map: Monte Carlo walks.
    Walk,
}

impl Phase {
    /// The phase's name, lower case, as logs and clients show it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Phase::Thresholds => "thresholds",
            Phase::Distances => "distances",
            Phase::Refine => "refine",
            Phase::Assemble => "assemble",
            Phase::Seed => "seed",
            Phase::Search => "search",
            Phase::Walk => "walk",
        }
    }
}

/// How far work has got: `fraction` of `phase`, in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub phase: Phase,
    pub fraction: f64,
}

type Sink = Arc<dyn Fn(Progress) + Send + Sync>;

/// Cancel flag, deadline and progress sink for one piece of work.
#[derive(Clone, Default)]
pub struct Control {
    cancelled: Arc<AtomicBool>,
    deadline: Option<Instant>,
    progress: Option<Sink>,
}

impl fmt::Debug for Control {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Control")
            .field("cancelled", &self.is_cancelled())
            .field("deadline", &self.deadline)
            .field("progress", &self.progress.is_some())
            .finish()
    }
}

impl Control {
    /// Work that runs to the end unless [`cancel`](Self::cancel)led.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The same control, stopping at `deadline` too.
    #[must_use]
    pub fn with_deadline(mut self, deadline: Instant) -> Self {
        self.deadline = Some(deadline);
        self
    }

    /// The same control, reporting progress to `sink`. The sink runs on
    /// the worker's threads, so it should be quick (a channel send).
    #[must_use]
    pub fn with_progress(mut self, sink: impl Fn(Progress) + Send + Sync + 'static) -> Self {
        self.progress = Some(Arc::new(sink));
        self
    }

    /// Asks the work to stop; every clone sees it.
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }

    #[must_use]
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::Relaxed)
    }

    #[must_use]
    pub fn deadline(&self) -> Option<Instant> {
        self.deadline
    }

    /// Whether the work should stop, and why. Cheap enough for every tile
    /// row or every thousand search steps (an atomic load and a clock read).
    ///
    /// # Errors
    /// [`Interrupted::Cancelled`] once cancelled, else
    /// [`Interrupted::DeadlineExceeded`] once past the deadline.
    pub fn check(&self) -> Result<(), Interrupted> {
        if self.is_cancelled() {
            return Err(Interrupted::Cancelled);
        }
        if self.deadline.is_some_and(|d| Instant::now() >= d) {
            return Err(Interrupted::DeadlineExceeded);
        }
        Ok(())
    }

    /// Reports that `fraction` (clamped to `[0, 1]`) of `phase` is done.
    pub fn report(&self, phase: Phase, fraction: f64) {
        if let Some(sink) = &self.progress {
            let fraction = if fraction.is_nan() { 0.0 } else { fraction.clamp(0.0, 1.0) };
            sink(Progress { phase, fraction });
        }
    }

    /// A reporter for one phase that passes on only steps of at least 1%
    /// (and the end), so a hot loop can call it freely.
    #[must_use]
    pub fn phase(&self, phase: Phase) -> PhaseProgress<'_> {
        PhaseProgress { control: self, phase, last: f64::NEG_INFINITY }
    }
}

/// Progress of one phase, thinned to whole percent steps.
#[derive(Debug)]
pub struct PhaseProgress<'c> {
    control: &'c Control,
    phase: Phase,
    last: f64,
}

impl PhaseProgress<'_> {
    /// `fraction` of the phase is done; reported if it moved on by 1% or
    /// reached the end. Fractions never go back.
    pub fn update(&mut self, fraction: f64) {
        if self.control.progress.is_none() || !(fraction >= self.last + 0.01 || fraction >= 1.0) {
            return;
        }
        if fraction > self.last {
            self.last = fraction;
            self.control.report(self.phase, fraction);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;
    use std::time::Duration;

    #[test]
    fn clones_share_cancellation_and_deadlines_expire() {
        let control = Control::new();
        let worker = control.clone();
        assert_eq!(worker.check(), Ok(()));
        std::thread::spawn(move || control.cancel()).join().expect("cancel thread");
        assert_eq!(worker.check(), Err(Interrupted::Cancelled));
        let past = Control::new().with_deadline(Instant::now() - Duration::from_millis(1));
        assert_eq!(past.check(), Err(Interrupted::DeadlineExceeded));
        let future = Control::new().with_deadline(Instant::now() + Duration::from_secs(60));
        assert_eq!(future.check(), Ok(()));
    }

    #[test]
    fn progress_reaches_the_sink_clamped() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&seen);
        let control = Control::new().with_progress(move |p| sink.lock().expect("sink").push(p));
        control.report(Phase::Distances, 0.5);
        control.report(Phase::Walk, 7.0);
        control.report(Phase::Walk, f64::NAN);
        let fractions: Vec<f64> = seen.lock().expect("seen").iter().map(|p| p.fraction).collect();
        assert_eq!(fractions, vec![0.5, 1.0, 0.0]);
    }

    #[test]
    fn phase_progress_reports_percent_steps_forward_only() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&seen);
        let control = Control::new().with_progress(move |p| sink.lock().expect("sink").push(p));
        let mut search = control.phase(Phase::Search);
        for f in [0.0, 0.001, 0.005, 0.02, 0.015, 0.5, 0.505, 1.0, 1.0] {
            search.update(f);
        }
        let fractions: Vec<f64> = seen.lock().expect("seen").iter().map(|p| p.fraction).collect();
        assert_eq!(fractions, vec![0.0, 0.02, 0.5, 1.0]);
    }
}
