//! Steering long work from outside it: a cancel flag another thread can
//! set, a deadline, a budget of work, and a sink for progress. Graph
//! builds and cost maps take a [`Control`] and check it as they go, so a
//! server can stop work whose caller has gone, whose deadline has passed
//! or that has cost more than its request may, and stream how far it has
//! got.
//!
//! A `Control` is a cheap handle: clones share the cancel flag and the
//! budget, so the worker keeps one and whoever may cancel keeps another.
//!
//! # Units of work
//! A [`WorkBudget`] counts units, not seconds, so that whether a request
//! fits its budget is the same on every machine and every run. Each
//! algorithm charges what it does, scaled so that a unit is about the same
//! work everywhere (about 2 µs of one core on the development machine):
//! - the exact search, one unit per state expanded;
//! - Monte Carlo, one unit per [`FRAMES_PER_UNIT`] frames its walks play;
//! - grassfire, one unit per [`CELLS_PER_UNIT`] cells of its grid.
//!
//! [`FRAMES_PER_UNIT`]: crate::costmap::monte_carlo::FRAMES_PER_UNIT
//! [`CELLS_PER_UNIT`]: crate::costmap::grassfire::CELLS_PER_UNIT

use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

/// Why work stopped before it finished.
///
/// Stored maps hold it (postcard, by variant index), so new variants go at
/// the end.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error, serde::Serialize, serde::Deserialize,
)]
pub enum Interrupted {
    #[error("cancelled")]
    Cancelled,
    #[error("deadline exceeded")]
    DeadlineExceeded,
    /// The work passed its [`WorkBudget`].
    #[error("over its work budget")]
    OverBudget,
}

/// Units of work one request may spend, shared by every piece of work it
/// runs (on any thread): clones share the count.
#[derive(Clone)]
pub struct WorkBudget {
    spent: Arc<AtomicU64>,
    limit: u64,
}

impl fmt::Debug for WorkBudget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "WorkBudget({} of {})", self.spent(), self.limit)
    }
}

impl WorkBudget {
    /// A budget of `limit` units, none spent.
    #[must_use]
    pub fn new(limit: u64) -> Self {
        Self { spent: Arc::default(), limit }
    }

    /// The most units the work may spend.
    #[must_use]
    pub fn limit(&self) -> u64 {
        self.limit
    }

    /// Units spent so far, by every holder of the budget.
    #[must_use]
    pub fn spent(&self) -> u64 {
        self.spent.load(Ordering::Relaxed)
    }

    /// Whether more than the limit has been spent.
    #[must_use]
    pub fn is_spent(&self) -> bool {
        self.spent() > self.limit
    }

    /// Adds `units` to what was spent; false once the total is past the
    /// limit. One atomic add, whatever the number of threads spending.
    pub fn charge(&self, units: u64) -> bool {
        let before = self.spent.fetch_add(units, Ordering::Relaxed);
        before.saturating_add(units) <= self.limit
    }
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

/// Cancel flag, deadline, work budget and progress sink for one piece of
/// work.
#[derive(Clone, Default)]
pub struct Control {
    cancelled: Arc<AtomicBool>,
    deadline: Option<Instant>,
    budget: Option<WorkBudget>,
    progress: Option<Sink>,
}

impl fmt::Debug for Control {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Control")
            .field("cancelled", &self.is_cancelled())
            .field("deadline", &self.deadline)
            .field("budget", &self.budget)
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

    /// The same control, charging the work to `budget` (see
    /// [`spend`](Self::spend)); without one, work is never over budget.
    #[must_use]
    pub fn with_budget(mut self, budget: WorkBudget) -> Self {
        self.budget = Some(budget);
        self
    }

    /// The budget the work is charged to, if any.
    #[must_use]
    pub fn budget(&self) -> Option<&WorkBudget> {
        self.budget.as_ref()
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
    /// row or every thousand search steps (two atomic loads and a clock
    /// read).
    ///
    /// # Errors
    /// [`Interrupted::Cancelled`] once cancelled, else
    /// [`Interrupted::DeadlineExceeded`] once past the deadline, else
    /// [`Interrupted::OverBudget`] once the budget is spent past its limit
    /// (by this work or any other sharing the budget).
    pub fn check(&self) -> Result<(), Interrupted> {
        if self.is_cancelled() {
            return Err(Interrupted::Cancelled);
        }
        if self.deadline.is_some_and(|d| Instant::now() >= d) {
            return Err(Interrupted::DeadlineExceeded);
        }
        if self.budget.as_ref().is_some_and(WorkBudget::is_spent) {
            return Err(Interrupted::OverBudget);
        }
        Ok(())
    }

    /// Charges `units` of work done to the budget (if any), then
    /// [`check`](Self::check)s. As cheap as `check` plus one atomic add, for
    /// the same places: every thousand search steps, every round of walks.
    ///
    /// # Errors
    /// As [`check`](Self::check): [`Interrupted::OverBudget`] once these
    /// units take the total past the limit.
    pub fn spend(&self, units: u64) -> Result<(), Interrupted> {
        if let Some(budget) = &self.budget {
            budget.charge(units);
        }
        self.check()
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
    fn spending_from_many_threads_adds_up_and_stops_everyone_past_the_limit() {
        let budget = WorkBudget::new(8 * 1000 * 1024);
        let control = Control::new().with_budget(budget.clone());
        let threads: Vec<_> = (0..8)
            .map(|_| {
                let control = control.clone();
                std::thread::spawn(move || {
                    (0..1000).filter(|_| control.spend(1024).is_ok()).count()
                })
            })
            .collect();
        let fine: usize = threads.into_iter().map(|t| t.join().expect("spender")).sum();
        assert_eq!(fine, 8 * 1000, "exactly the limit is within it");
        assert_eq!(budget.spent(), 8 * 1000 * 1024, "no charge is lost");
        assert_eq!(control.check(), Ok(()));

        assert_eq!(control.spend(1), Err(Interrupted::OverBudget), "one unit more is past it");
        let other = Control::new().with_budget(budget.clone());
        assert_eq!(
            other.check(),
            Err(Interrupted::OverBudget),
            "a spent budget stops every holder"
        );
        assert_eq!(Control::new().spend(u64::MAX), Ok(()), "no budget, no limit");

        let cancelled = Control::new().with_budget(WorkBudget::new(0));
        cancelled.cancel();
        assert_eq!(cancelled.spend(1), Err(Interrupted::Cancelled), "the caller's cancel says why");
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
