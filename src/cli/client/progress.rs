//! Progress of long server work (graph builds, cost maps) as a bar on a
//! terminal, and nothing at all when stderr is a file or pipe, so logs and
//! scripts see only the answer.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

use motioncost::service::pb;

/// Steps the bar counts per phase (fractions arrive as `[0, 1]`).
const STEPS: u64 = 1000;

/// A bar on stderr when it is a terminal, else nothing.
pub struct Progress(Option<ProgressBar>);

impl Progress {
    /// A bar labelled `what` (e.g. "build soldier"), shown only on a
    /// terminal.
    #[must_use]
    pub fn new(what: &str) -> Self {
        if !std::io::stderr().is_terminal() {
            return Self(None);
        }
        let bar = ProgressBar::new(STEPS);
        let style = ProgressStyle::with_template("{prefix} {msg:>10} [{bar:40}] {percent:>3}%")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        bar.set_style(style);
        bar.set_prefix(what.to_string());
        Self(Some(bar))
    }

    /// Shows a progress event: its phase and how far through it.
    pub fn update(&self, progress: &pb::Progress) {
        let Some(bar) = &self.0 else { return };
        bar.set_message(progress.phase.clone());
        bar.set_position((progress.fraction.clamp(0.0, 1.0) * STEPS as f64) as u64);
    }

    /// Removes the bar before the answer prints.
    pub fn finish(&self) {
        if let Some(bar) = &self.0 {
            bar.finish_and_clear();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}
