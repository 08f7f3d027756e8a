//! Progress bars: drawn on a terminal, silent otherwise (indicatif hides itself when stderr is
//! not a TTY, so CI logs and pipes stay clean). [`Terminal`] is the library's
//! [`Observer`]: a bar per task, warnings and notes as lines on stderr.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nekton_pipeline::Observer;

/// Steps of a fractional progress bar.
const STEPS: u64 = 1000;

/// A bar for work reported as a fraction in [0, 1].
pub(crate) fn fraction_bar(label: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(STEPS), ProgressDrawTarget::stderr());
    let style = ProgressStyle::with_template("{prefix:>10} [{bar:40}] {percent:>3}% {elapsed}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(label.to_owned());
    bar
}

/// Sets a fraction bar to `fraction` of the way.
// The clamp keeps the position in 0..=STEPS: nothing truncates.
#[allow(clippy::cast_possible_truncation)]
pub(crate) fn set_fraction(bar: &ProgressBar, fraction: f64) {
    bar.set_position((fraction.clamp(0.0, 1.0) * STEPS as f64).round() as u64);
}

/// The command line's observer: one bar per task while it runs, warnings as
/// `warning: …` lines and notes as plain lines on stderr (stdout stays for results).
#[derive(Default)]
pub(crate) struct Terminal {
    bars: Mutex<BTreeMap<String, ProgressBar>>,
}

impl Terminal {
    fn with_bars<R>(&self, f: impl FnOnce(&mut BTreeMap<String, ProgressBar>) -> R) -> R {
        // A panic elsewhere while the lock was held leaves bars that are still usable.
        let mut bars = self
            .bars
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        f(&mut bars)
    }
}

impl Observer for Terminal {
    fn progress(&self, task: &str, fraction: f64) {
        self.with_bars(|bars| {
            let bar = bars
                .entry(task.to_owned())
                .or_insert_with(|| fraction_bar(task));
            set_fraction(bar, fraction);
        });
    }

    fn done(&self, task: &str) {
        if let Some(bar) = self.with_bars(|bars| bars.remove(task)) {
            bar.finish_and_clear();
        }
    }

    fn warning(&self, message: &str) {
        warn(message);
    }

    fn note(&self, message: &str) {
        note(message);
    }
}

impl Drop for Terminal {
    fn drop(&mut self) {
        // Bars of tasks that never said they were done (an error stopped them) go too.
        for bar in self.with_bars(std::mem::take).into_values() {
            bar.finish_and_clear();
        }
        let _ = std::io::stderr().flush();
    }
}

/// A progress note on stderr (stdout stays for results).
pub(crate) fn note(message: &str) {
    let _ = writeln!(std::io::stderr(), "{message}");
}

/// A one-line warning on stderr (the run goes on).
pub(crate) fn warn(message: &str) {
    let _ = writeln!(std::io::stderr(), "warning: {}", message.replace('\n', " "));
}
