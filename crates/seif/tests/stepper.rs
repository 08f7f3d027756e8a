//! Stopping a stepper early: at a wall-clock deadline (a benchmark's time budget) or a frame
//! limit (a replica stopped where another stepper stopped). What it reports is a prefix of the
//! whole run, and it says it stopped.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;

use std::time::{Duration, Instant};

use common::*;
use nekton_seif::Backend;
use nekton_seif::stepper::{RunReport, Stepper};

fn tiny() -> Inputs {
    let s = scenario("tiny", 3);
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    inputs(&s, &sim, &sim.robots[0])
}

/// Steps `i` to the end (in two halves) with `setup` applied to the stepper first and
/// `pause` slept in every observe callback.
fn stepped(i: &Inputs, setup: &dyn Fn(&mut Stepper<'_>), pause: Duration) -> RunReport {
    let times: Vec<u64> = i.frames.iter().map(|f| f.t_ns).collect();
    let mut backend = ekf(i);
    let mut stepper = Stepper::new(i.cfg.imu, &i.imu, &i.depth, &times);
    setup(&mut stepper);
    let mut observe = |k: usize, _: &mut dyn Backend| {
        std::thread::sleep(pause);
        i.frames[k].observations.clone()
    };
    let half = times[times.len() / 2];
    for until in [half, u64::MAX] {
        stepper.step_until(&mut backend, &i.rig, &i.cfg, until, &|_| {}, &mut observe);
    }
    assert!(stepper.done(), "stopped or finished");
    assert_eq!(stepper.frames_total(), times.len());
    stepper.finish()
}

/// The estimates of `part` are those of the first frames of `whole`.
fn assert_prefix(part: &RunReport, whole: &RunReport) {
    assert!(part.frames.len() <= whole.frames.len());
    for (a, b) in part.frames.iter().zip(&whole.frames) {
        assert_eq!(
            (a.t_ns, a.pose, a.covariance),
            (b.t_ns, b.pose, b.covariance)
        );
    }
}

#[test]
fn a_frame_limit_stops_the_run_after_that_many_frames() {
    let i = tiny();
    let whole = stepped(&i, &|_| {}, Duration::ZERO);
    let n = i.frames.len();
    assert_eq!((whole.frames.len(), whole.frames_total), (n, n));
    assert!(!whole.stopped_early);

    let part = stepped(&i, &|s| s.set_frame_limit(17), Duration::ZERO);
    assert_eq!((part.frames.len(), part.frames_total), (17, n));
    assert!(part.stopped_early);
    assert_prefix(&part, &whole);

    // A limit at or past the end is no early stop.
    let all = stepped(&i, &|s| s.set_frame_limit(n), Duration::ZERO);
    assert_eq!(all.frames.len(), n);
    assert!(!all.stopped_early);
}

#[test]
fn a_deadline_stops_the_run_between_frames() {
    let i = tiny();
    let whole = stepped(&i, &|_| {}, Duration::ZERO);
    let n = i.frames.len();

    // Already passed: nothing is processed.
    let none = stepped(&i, &|s| s.set_deadline(Instant::now()), Duration::ZERO);
    assert_eq!((none.frames.len(), none.frames_total), (0, n));
    assert!(none.stopped_early);

    // Passing during the run: 5 ms per frame make the 101 frames take at least 0.5 s, so a
    // deadline 50 ms away stops the run with frames left, whatever the load.
    let deadline = |s: &mut Stepper<'_>| s.set_deadline(Instant::now() + Duration::from_millis(50));
    let part = stepped(&i, &deadline, Duration::from_millis(5));
    assert!(part.frames.len() < n, "{} of {n} frames", part.frames.len());
    assert!(part.stopped_early);
    assert_prefix(&part, &whole);

    // Far away: the same as no deadline.
    let far = |s: &mut Stepper<'_>| s.set_deadline(Instant::now() + Duration::from_secs(3600));
    let all = stepped(&i, &far, Duration::ZERO);
    assert!(!all.stopped_early);
    assert_eq!(all.frames.len(), n);
    assert_prefix(&all, &whole);
}

/// A stepper told not to compute the pose covariance reports NaN for it and exactly the same
/// estimates otherwise (the SEIF's local covariance is a read-out, not part of the filter).
#[test]
fn skipping_the_pose_covariance_leaves_the_estimate_unchanged() {
    let i = tiny();
    let times: Vec<u64> = i.frames.iter().map(|f| f.t_ns).collect();
    let report = |with: bool| {
        let mut backend = seif(&i, nekton_seif::SeifConfig::default());
        let mut stepper = Stepper::new(i.cfg.imu, &i.imu, &i.depth, &times);
        if !with {
            stepper.without_pose_covariance();
        }
        let mut observe = |k: usize, _: &mut dyn Backend| i.frames[k].observations.clone();
        stepper.step_until(
            &mut backend,
            &i.rig,
            &i.cfg,
            u64::MAX,
            &|_| {},
            &mut observe,
        );
        (stepper.finish(), backend.landmarks())
    };
    let (with, map_with) = report(true);
    let (without, map_without) = report(false);
    assert_eq!(with.frames.len(), without.frames.len());
    for (a, b) in with.frames.iter().zip(&without.frames) {
        assert_eq!((a.t_ns, a.pose), (b.t_ns, b.pose));
        assert!(a.covariance.iter().all(|x| x.is_finite()));
        assert!(b.covariance.iter().all(|x| x.is_nan()));
    }
    assert_eq!(map_with, map_without);
}
