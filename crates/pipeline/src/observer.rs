//! How a long operation talks to its caller while it runs: progress, warnings, notes.

/// What the pipeline reports while it works. Every method has a default that ignores the
/// report, so an implementation overrides only what it shows. Robots advance in parallel, so
/// the methods are called from several threads at once.
pub trait Observer: Sync {
    /// `task` is `fraction` ∈ [0, 1] done. Tasks: `simulate` and `render` (generation),
    /// `<robot>/detect` (the AprilTag front-end over a robot's images), `<robot>` (its filter).
    fn progress(&self, task: &str, fraction: f64) {
        let _ = (task, fraction);
    }

    /// `task` is over: its progress display can go.
    fn done(&self, task: &str) {
        let _ = task;
    }

    /// Something the user should know that does not stop the run (a frame skipped, an IMU gap
    /// bridged, failed factorisations). One line.
    fn warning(&self, message: &str) {
        let _ = message;
    }

    /// What a step of a longer job produced (the demo's dataset summary, a run's summary
    /// lines). One line.
    fn note(&self, message: &str) {
        let _ = message;
    }
}

/// Reports nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Quiet;

impl Observer for Quiet {}
