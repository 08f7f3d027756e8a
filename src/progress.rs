//! Progress bars: drawn on a terminal, silent otherwise (indicatif hides itself when stderr is
//! not a TTY, so CI logs and pipes stay clean).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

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
pub(crate) fn set_fraction(bar: &ProgressBar, fraction: f64) {
    bar.set_position((fraction.clamp(0.0, 1.0) * STEPS as f64).round() as u64);
}
