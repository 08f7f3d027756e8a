//! Bounded per-frame work: the local marginals against the exact ones, the cost counter of the
//! filter as the map grows, and the sparsification at work on real data.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeSet;

use common::*;
use nalgebra::{DMatrix, Matrix3, Matrix6, UnitQuaternion, Vector3};
use nekton_geom::camera::PinholeRadtan;
use nekton_geom::{MapKey, Pose, body_from_camera_down};
use nekton_seif::backend::{MeasurementNoise, TagObservation};
use nekton_seif::imu::{ImuNoise, ImuReading, Motion, integrate};
use nekton_seif::measure::CameraRig;
use nekton_seif::seif::{ESEIF_HARD_BOUND_FACTOR, FUSION_BLOCKS};
use nekton_seif::stepper::Stepper;
use nekton_seif::{Backend, NavState, PositionFusion, Seif, SeifConfig, Sparsification};

fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// Steps `seif` through tiny in chunks of `chunk` frames; after each chunk, `check` sees the
/// filter, the keys observed so far and the index of the last frame processed.
fn stepped(
    seif: &mut Seif,
    i: &Inputs,
    chunk: usize,
    check: &mut dyn FnMut(&mut Seif, &[MapKey], usize),
) {
    let times: Vec<u64> = i.frames.iter().map(|f| f.t_ns).collect();
    let mut step = Stepper::new(i.cfg.imu, &i.imu, &i.depth, &times);
    let mut seen = BTreeSet::new();
    let mut k = 0;
    while !step.done() {
        k = (k + chunk).min(times.len());
        let until = times[k - 1];
        let mut observe = |f: usize, _: &mut dyn Backend| {
            let obs = i.frames[f].observations.clone();
            seen.extend(obs.iter().map(|o| o.key));
            obs
        };
        step.step_until(seif, &i.rig, &i.cfg, until, &|_| {}, &mut observe);
        let keys: Vec<MapKey> = seen.iter().copied().collect();
        check(seif, &keys, k - 1);
    }
}

/// The inputs of two-auvs' (seed 1) first robot.
fn two_auvs_auv0() -> Inputs {
    let s = scenario("two-auvs", 1);
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    inputs(&s, &sim, &sim.robots[0])
}

/// Without sparsification every landmark is linked to the robot, the local problem is the
/// whole state and the local marginals are the exact ones (relative 1e-9): the robot's, every
/// landmark's and every robot–landmark cross-covariance, and the pose covariance.
#[test]
fn local_marginals_equal_the_exact_ones_when_nothing_was_sparsified() {
    let s = scenario("tiny", 1);
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    let i = inputs(&s, &sim, &sim.robots[0]);
    let mut f = seif(
        &i,
        SeifConfig {
            sparsification: Sparsification::Off,
            ..SeifConfig::default()
        },
    );
    let mut checks = 0;
    stepped(&mut f, &i, 40, &mut |f, keys, _| {
        let local = f.joint_marginals(keys);
        let exact = f.exact_joint_marginals(keys).unwrap();
        assert!(rel(&local.robot, &exact.robot) < 1e-9, "robot");
        assert_eq!(local.landmarks.len(), keys.len());
        for ((ll, xl), (el, exl)) in local.landmarks.iter().zip(&exact.landmarks) {
            let (a, b) = (
                DMatrix::from_column_slice(6, 6, ll.as_slice()),
                DMatrix::from_column_slice(6, 6, el.as_slice()),
            );
            assert!(rel(&a, &b) < 1e-9, "landmark");
            assert!(rel(xl, exl) < 1e-9, "cross-covariance");
        }
        let pose = f.pose_covariance();
        let idx = [0usize, 1, 2, 6, 7, 8];
        let want = Matrix6::from_fn(|a, b| exact.robot[(idx[a], idx[b])]);
        assert!((pose - want).norm() < 1e-9 * want.norm(), "pose covariance");
        checks += 1;
    });
    assert!(checks >= 3, "{checks} checks");
}

/// With SEIF sparsification the local marginals are an approximation (docs/seif.md, "Local
/// marginals"). Against the exact marginal of the same sparsified Ω, every 20 frames of
/// two-auvs' auv0: the local pose covariance is never smaller (trace ratio ≥ 0.9; it is larger
/// where the robot's blanket carries the map's uncertainty that sparsification dropped from
/// the exact marginal), and the NEES of the true pose error under it averages no more than
/// 1.1× that under the exact one (measured: 20.6 against 28.7). The dense EKF on the same data
/// is printed for reference.
#[test]
fn seif_local_marginals_track_the_exact_ones() {
    let s = scenario("two-auvs", 1);
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    let r = &sim.robots[0];
    let i = inputs(&s, &sim, r);
    let mut f = seif(&i, SeifConfig::default());
    let (mut nees_local, mut nees_exact, mut n) = (0.0, 0.0, 0.0);
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    stepped(&mut f, &i, 20, &mut |f, _, last| {
        let idx = [0usize, 1, 2, 6, 7, 8];
        let exact = f.exact_joint_marginals(&[]).unwrap();
        let exact = Matrix6::from_fn(|a, b| exact.robot[(idx[a], idx[b])]);
        let local = f.pose_covariance();
        let ratio = local.trace() / exact.trace();
        lo = lo.min(ratio);
        hi = hi.max(ratio);
        let e = pose_error(&i, &f.nav().pose(), &r.frames[last].world_from_body);
        nees_local += (e.transpose() * local.try_inverse().unwrap() * e)[(0, 0)];
        nees_exact += (e.transpose() * exact.try_inverse().unwrap() * e)[(0, 0)];
        n += 1.0;
    });
    let (al, ae) = (nees_local / n, nees_exact / n);
    println!("pose ANEES local {al:.2}, exact {ae:.2}");
    println!("pose trace ratio local/exact in [{lo:.3}, {hi:.3}] over {n} checks");
    assert!(lo >= 0.9, "trace ratio in [{lo}, {hi}]");
    assert!(al <= 1.1 * ae, "ANEES local {al} against exact {ae}");
    let mut e = ekf(&i);
    let (ekf_anees, ekf_rmse) = score(&i, r, &run(&mut e, &i));
    let mut f = seif(&i, SeifConfig::default());
    let (seif_anees, seif_rmse) = score(&i, r, &run(&mut f, &i));
    println!(
        "every frame: SEIF (local covariance) ANEES {seif_anees:.2}, RMSE {seif_rmse:.3} m; \
         EKF ANEES {ekf_anees:.2}, RMSE {ekf_rmse:.3} m"
    );
}

/// The corner and depth noise the synthetic surveys below draw and their filters assume.
const NOISE: MeasurementNoise = MeasurementNoise {
    corner_px: 0.5,
    depth_m: 0.02,
};

/// The motion update of one 0.1 s frame from `nav` with a level IMU that reads no acceleration
/// (20 readings at 200 Hz): the propagated mean and its preintegration.
fn level_motion(mut nav: NavState) -> (NavState, Motion) {
    let imu = ImuNoise {
        gyro: 1.7e-4,
        accel: 2e-3,
        gyro_walk: 1.9e-5,
        accel_walk: 3e-3,
    };
    let level = ImuReading {
        t_ns: 0,
        gyro: Vector3::zeros(),
        accel: Vector3::new(0.0, 0.0, 9.81),
    };
    let mut motion = Motion::identity();
    for _ in 0..20 {
        integrate(&mut nav, &mut motion, &level, 0.005, &imu, 1.0);
    }
    (nav, motion)
}

/// A straight survey over a line of tags three abreast, 1 m apart, at 10 m/s (1 m a frame),
/// 2.5 m above them: every frame sees about 15 tags, 3 of them new, and the map grows by 3
/// landmarks a frame until it holds `until` landmarks. Each frame does what the pipeline does
/// (the association's joint marginals of the tags in view and its spatial query, the motion
/// and tag updates with sparsification and mean recovery, the pose covariance). Returns the
/// filter, per frame (landmarks after it, blocks touched by it) and the final position error.
/// Corners carry Gaussian noise of 0.5 px (the filter's model), from a fixed seed.
fn line_survey(cfg: SeifConfig, until: usize) -> (Seif, Vec<(usize, u64)>, f64) {
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let gauss = rand_distr::Normal::new(0.0, 0.5).unwrap();
    let rig = CameraRig {
        camera: PinholeRadtan::from_hfov(640, 480, 80.0, [-0.05, 0.01, 0.0, 0.0]),
        body_from_camera: body_from_camera_down(Vector3::new(0.1, 0.0, -0.05)),
    };
    let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let tag = |key: u32| {
        let (x, y) = (f64::from(key / 3), f64::from(key % 3) - 1.0);
        Pose::new(down, Vector3::new(x, y, -12.0))
    };
    let truth = |frame: usize| NavState {
        p: Vector3::new(frame as f64, 0.0, -9.5),
        v: Vector3::new(10.0, 0.0, 0.0),
        q: UnitQuaternion::identity(),
        bg: Vector3::zeros(),
        ba: Vector3::zeros(),
    };
    let mut f = Seif::new(cfg, truth(0), &DMatrix::from_diagonal_element(15, 15, 1e-6));
    let mut frames = Vec::new();
    let mut frame = 0;
    while f.landmark_count() < until {
        frame += 1;
        let (nav, motion) = level_motion(*f.nav());
        let before = f.blocks_touched();
        f.predict(nav, &motion);
        let now = truth(frame);
        let camera_from_world = (now.pose() * rig.body_from_camera).inverse();
        let first = u32::try_from(frame.saturating_sub(5) * 3).unwrap();
        let observations: Vec<TagObservation> = (first..first + 33)
            .filter_map(|key| {
                let t = tag(key);
                let mut corners = rig.predict(&now, &t, 0.25)?;
                for c in &mut corners {
                    c.x += gauss.sample(&mut rng);
                    c.y += gauss.sample(&mut rng);
                }
                corners
                    .iter()
                    .all(|c| rig.camera.in_image(c, 0.0))
                    .then(|| TagObservation {
                        key: MapKey(key),
                        size_m: 0.25,
                        corners,
                        camera_from_tag: camera_from_world * t,
                        camera_from_tag_cov: Matrix6::identity() * 1e-4,
                    })
            })
            .collect();
        assert!(observations.len() >= 9, "{} in view", observations.len());
        let keys: Vec<MapKey> = observations.iter().map(|o| o.key).collect();
        let _ = f.keys_in_box(
            nalgebra::Vector2::new(now.p.x - 5.0, -5.0),
            nalgebra::Vector2::new(now.p.x + 5.0, 5.0),
        );
        let _ = f.joint_marginals(&keys);
        f.update_frame(&rig, &observations, &NOISE);
        let _ = f.pose_covariance();
        let bound = match cfg.sparsification {
            Sparsification::Off => usize::MAX,
            Sparsification::Seif => cfg.max_active,
            Sparsification::Eseif => ESEIF_HARD_BOUND_FACTOR * cfg.max_active,
        };
        assert!(
            f.active_count() <= bound,
            "frame {frame}: active set {} {:?} failures {}",
            f.active_count(),
            f.stats,
            f.solver_failures()
        );
        frames.push((f.landmark_count(), f.blocks_touched() - before));
    }
    let err = (f.nav().p - truth(frame).p).norm();
    (f, frames, err)
}

/// [`line_survey`] to 5 000 landmarks: the filter's cost counter (blocks read or written,
/// [`Seif::blocks_touched`]) per frame is the same at 5 000 landmarks as at 100 (within 1.5×,
/// worst frame against worst frame), and the active set never exceeds its bound.
#[test]
fn blocks_touched_per_frame_stay_bounded_as_the_map_grows_to_5000() {
    let (_, frames, err) = line_survey(SeifConfig::default(), 5000);
    let worst = |lo: usize, hi: usize| {
        frames
            .iter()
            .filter(|(n, _)| (lo..=hi).contains(n))
            .map(|&(_, t)| t)
            .max()
            .unwrap_or(0)
    };
    let (small, large) = (worst(100, 200), worst(4900, usize::MAX));
    println!("blocks touched per frame: worst {small} at 100-200 landmarks, {large} at 4 900+");
    assert!(small > 0);
    assert!(
        large as f64 <= 1.5 * small as f64,
        "worst frame touched {large} blocks at 4 900+ landmarks against {small} at 100-200"
    );
    // The estimate is still a survey, not a divergence: visual odometry along a line with no
    // loop drifts (measured 24.7 m over the 1 666 m), but stays within 3% of the distance.
    let distance = frames.len() as f64;
    assert!(
        err < 0.03 * distance,
        "robot {err} m off after {distance} m"
    );
}

/// On two-auvs both schemes act: SEIF deactivates landmarks and ESEIF relocalises, and both
/// keep the robot linked to at most `max_active` landmarks after every frame.
#[test]
fn seif_deactivates_and_eseif_relocalises_on_two_auvs() {
    let i = two_auvs_auv0();
    for sparsification in [Sparsification::Seif, Sparsification::Eseif] {
        let cfg = SeifConfig {
            sparsification,
            ..SeifConfig::default()
        };
        let mut f = seif(&i, cfg);
        let report = run(&mut f, &i);
        assert!(report.frames.iter().all(|o| o.active <= cfg.max_active));
        match sparsification {
            Sparsification::Seif => assert!(f.stats.deactivated > 0, "{:?}", f.stats),
            _ => assert!(f.stats.relocalisations > 0, "{:?}", f.stats),
        }
        assert_eq!(f.solver_failures(), 0);
    }
}

/// Mean recovery propagates: on [`line_survey`] to 1 000 landmarks the default two sweeps
/// solve landmarks beyond the active set (the second sweep takes those the first pushed the most
/// ξ onto) and one sweep solves none; the final position error is printed for 1, 2 and 4 sweeps
/// (docs/seif.md, "Mean recovery") and is no worse with propagation.
#[test]
fn propagating_sweeps_reach_beyond_the_active_set() {
    let mut errs = Vec::new();
    for sweeps in [1, 2, 4] {
        let cfg = SeifConfig {
            recovery: nekton_seif::Recovery::Relaxation {
                sweeps,
                landmarks_per_sweep: 10,
            },
            ..SeifConfig::default()
        };
        let (f, _, err) = line_survey(cfg, 1000);
        println!(
            "{sweeps} sweeps: final error {err:.4} m, {} blocks propagated",
            f.stats.propagated
        );
        if sweeps == 1 {
            assert_eq!(f.stats.propagated, 0);
        } else {
            assert!(f.stats.propagated > 0);
        }
        errs.push(err);
    }
    assert!(errs[1] <= errs[0] * 1.05 + 1e-3, "errors {errs:?}");
}

/// ESEIF on [`line_survey`] to 1 000 landmarks keeps the robot linked to at most twice
/// `max_active` landmarks after every frame (asserted inside): it relocalises where a tag of
/// the frame is consistent, waits past the bound where none is (`eseif_overruns`), and cuts
/// the active set back by SEIF sparsification past twice it (`eseif_fallbacks`) instead of
/// letting it, and the cost of every frame, grow.
#[test]
fn eseif_keeps_its_active_bound_on_a_long_line() {
    let cfg = SeifConfig {
        sparsification: Sparsification::Eseif,
        ..SeifConfig::default()
    };
    let (f, frames, err) = line_survey(cfg, 1000);
    println!(
        "ESEIF: {} relocalisations, {} fallbacks, final error {err:.3} m after {} m",
        f.stats.relocalisations,
        f.stats.eseif_fallbacks,
        frames.len()
    );
    assert!(f.stats.relocalisations > 0, "{:?}", f.stats);
    // ESEIF drifts more than SEIF on this line, where it relocalises in most frames (measured
    // 4.0 m after 332 m, 240 relocalisations; 9.8 m when it relocalised from one tag's PnP with
    // the old pose as a prior; SEIF 0.95 m): bounded at 5% of the distance, a divergence breaks
    // it.
    assert!(err < 0.05 * frames.len() as f64, "robot {err} m off");
}

/// `landmarks_of` (a merge slot's gate: marginals of a few blocks by column solves) gives what
/// `landmarks` (the selected inverse of every block) gives for those keys, to 1e-9, with the
/// SEIF sparsified, and skips unknown keys.
#[test]
fn landmarks_of_equals_the_whole_maps_entries() {
    let i = two_auvs_auv0();
    let mut f = seif(&i, SeifConfig::default());
    let mut checks = 0;
    stepped(&mut f, &i, 150, &mut |f, keys, _| {
        if keys.len() < 4 {
            return;
        }
        let wanted = [
            keys[0],
            keys[keys.len() / 2],
            keys[keys.len() - 1],
            MapKey(1_000_000),
        ];
        let some = f.landmarks_of(&wanted);
        let all = f.landmarks();
        assert_eq!(some.len(), 3, "unknown key skipped");
        for (k, pose, cov) in &some {
            let (_, p, c) = all.iter().find(|(key, _, _)| key == k).unwrap();
            assert!(pose.approx_eq(p, 1e-9), "{k}");
            let err = (cov - c).norm() / c.norm();
            assert!(err < 1e-9, "{k}: relative error {err:e}");
        }
        checks += 1;
    });
    assert!(checks >= 3, "{checks}");
}

/// `landmarks_latest` (a merge slot's alignment screen) runs no solve and gives the means as
/// the filter stands with each landmark's latest marginal (finite and symmetric positive
/// definite); right after an exact read (`landmarks`) it gives exactly that read.
#[test]
fn landmarks_latest_is_the_filter_as_it_stands_without_a_solve() {
    let i = two_auvs_auv0();
    let mut f = seif(&i, SeifConfig::default());
    let mut checks = 0;
    stepped(&mut f, &i, 150, &mut |f, keys, _| {
        if keys.is_empty() {
            return;
        }
        let solves = f.stats.exact_solves;
        let latest = f.landmarks_latest();
        assert_eq!(f.stats.exact_solves, solves, "no solve");
        assert_eq!(latest.len(), f.landmark_count());
        for (k, pose, cov) in &latest {
            assert_eq!(*pose, f.landmark_mean(*k).unwrap(), "{k}");
            assert!((cov - cov.transpose()).norm() <= 1e-9 * cov.norm(), "{k}");
            assert!(cov.cholesky().is_some(), "{k}: not positive definite");
        }
        let exact = f.landmarks();
        let again = f.landmarks_latest();
        for ((k, p, c), (k2, p2, c2)) in exact.iter().zip(&again) {
            assert_eq!(k, k2);
            assert_eq!(p, p2, "{k}");
            assert_eq!(c, c2, "{k}");
        }
        checks += 1;
    });
    assert!(checks >= 3, "{checks}");
}

/// With relaxation recovery a fusion is a bounded local step (docs/seif.md, "Merge slots"), here
/// of every landmark of [`line_survey`] to 300: no
/// exact solve, blocks touched bounded by the fused landmarks plus the robot, the active set
/// and [`FUSION_BLOCKS`] of them whatever the map; each fused landmark's latest marginal takes
/// its term exactly, (Σ⁻¹ + HᵀΛH)⁻¹; and only the means it solves move, towards the exact
/// recovery of the fused filter.
#[test]
fn relaxation_fusion_is_a_bounded_local_step() {
    let cfg = SeifConfig::default();
    let (mut f, _, _) = line_survey(cfg, 300);
    let before = f.landmarks_latest();
    let n = before.len();
    assert!(n > FUSION_BLOCKS + 10, "{n} landmarks");
    // Another robot puts every landmark 5 cm off, with 2 cm standard deviation.
    let info = Matrix3::identity() * 2500.0;
    let fusions: Vec<PositionFusion> = before
        .iter()
        .map(|(k, p, _)| PositionFusion {
            key: *k,
            position: p.translation + Vector3::new(0.05, -0.04, 0.03),
            information: info,
        })
        .collect();
    let (solves, touched) = (f.exact_solves(), f.blocks_touched());
    f.fuse_positions(&fusions);
    assert_eq!(f.exact_solves(), solves, "a fusion made an exact solve");
    let cost = f.blocks_touched() - touched;
    let local = 1 + cfg.max_active + FUSION_BLOCKS;
    println!("fusion of {n}: {cost} blocks touched (local problem ≤ {local} blocks)");
    assert!(cost <= (n + 4 * local) as u64, "{cost} blocks touched");
    let after = f.landmarks_latest();
    let mut h = Matrix6::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(&info);
    for ((k, _, c0), (_, _, c1)) in before.iter().zip(&after) {
        let want = (c0.try_inverse().unwrap() + h).try_inverse().unwrap();
        assert!((c1 - want).norm() <= 1e-9 * want.norm(), "landmark {k}");
    }
    // Only a bounded set of means moved, each towards the exact recovery of the same fused
    // filter (the neighbours of the solved blocks were held fixed; the rest are pending for
    // the propagating sweeps of the frames that follow).
    let mut exact = f.clone();
    exact.recover_exact().unwrap();
    let truth = exact.landmarks_latest();
    let gap = |m: &[(MapKey, Pose, Matrix6<f64>)]| -> Vec<f64> {
        m.iter()
            .zip(&truth)
            .map(|((_, p, _), (_, q, _))| (p.translation - q.translation).norm())
            .collect()
    };
    let (g0, g1) = (gap(&before), gap(&after));
    let moved: Vec<usize> = (0..n)
        .filter(|&k| before[k].1.translation != after[k].1.translation)
        .collect();
    let closer = moved.iter().filter(|&&k| g1[k] < g0[k]).count();
    let (s0, s1) = (g0.iter().sum::<f64>(), g1.iter().sum::<f64>());
    println!(
        "{} means moved, {closer} closer to the exact recovery; mean gap {:.4} -> {:.4} m",
        moved.len(),
        s0 / n as f64,
        s1 / n as f64
    );
    assert!(!moved.is_empty() && moved.len() <= FUSION_BLOCKS + cfg.max_active);
    assert!(
        closer * 4 >= moved.len() * 3,
        "{closer} of {} closer",
        moved.len()
    );
    assert!(s1 < s0);
}

/// ESEIF relocalises only from two or more of the frame's tags (one small tag's corners leave
/// the pose loose along the tilt–translation ambiguity, and after relocalising they are all it
/// knows). A robot hovering 2.5 m over four tags, `max_active` 3: a frame that sees one known
/// tag among new ones stays linked to them (`eseif_overruns`) up to twice the bound, and past
/// it is cut back by SEIF sparsification (`eseif_fallbacks`); a frame that sees the four known
/// tags relocalises from two of them.
#[test]
fn eseif_relocalises_from_two_tags_or_none() {
    let rig = CameraRig {
        camera: PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]),
        body_from_camera: body_from_camera_down(Vector3::new(0.1, 0.0, -0.05)),
    };
    let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    // Keys 0–3 on a square; every other key somewhere on a ring around it.
    let tag = |key: u32| {
        let (x, y) = if key < 4 {
            (f64::from(key % 2) - 0.5, f64::from(key / 2) - 0.5)
        } else {
            let a = f64::from(key) * 0.7;
            (1.1 * a.cos(), 0.8 * a.sin())
        };
        Pose::new(down, Vector3::new(x, y, -12.0))
    };
    let nav0 = NavState {
        p: Vector3::new(0.0, 0.0, -9.5),
        v: Vector3::zeros(),
        q: UnitQuaternion::identity(),
        bg: Vector3::zeros(),
        ba: Vector3::zeros(),
    };
    let cfg = SeifConfig {
        sparsification: Sparsification::Eseif,
        max_active: 3,
        ..SeifConfig::default()
    };
    let mut f = Seif::new(cfg, nav0, &DMatrix::from_diagonal_element(15, 15, 1e-6));
    let camera_from_world = (nav0.pose() * rig.body_from_camera).inverse();
    let observe = |keys: &[u32]| -> Vec<TagObservation> {
        keys.iter()
            .map(|&key| {
                let t = tag(key);
                let corners = rig.predict(&nav0, &t, 0.25).unwrap();
                assert!(corners.iter().all(|c| rig.camera.in_image(c, 0.0)), "{key}");
                TagObservation {
                    key: MapKey(key),
                    size_m: 0.25,
                    corners,
                    camera_from_tag: camera_from_world * t,
                    camera_from_tag_cov: Matrix6::identity() * 1e-4,
                }
            })
            .collect()
    };
    let frame = |f: &mut Seif, keys: &[u32]| {
        let (nav, motion) = level_motion(*f.nav());
        f.predict(nav, &motion);
        f.update_frame(&rig, &observe(keys), &NOISE);
        assert!(f.active_count() <= 6, "{} active", f.active_count());
        f.active_count()
    };
    frame(&mut f, &[3]);
    // One known tag (3) and three new ones in each frame: 4 linked (over the bound, waiting),
    // then 7 (past twice the bound: cut back to 3), then 6, 3, 6.
    let mut linked = Vec::new();
    for k in 0..5 {
        linked.push(frame(&mut f, &[3, 10 + 3 * k, 11 + 3 * k, 12 + 3 * k]));
    }
    assert_eq!(linked, [4, 3, 6, 3, 6]);
    assert_eq!(f.stats.relocalisations, 0, "{:?}", f.stats);
    assert_eq!(f.stats.eseif_overruns, 3, "{:?}", f.stats);
    assert_eq!(f.stats.eseif_fallbacks, 2, "{:?}", f.stats);
    // Four known tags (0–3; 0–2 seen twice first, so that they are known).
    frame(&mut f, &[0, 1, 2]);
    frame(&mut f, &[0, 1, 2]);
    let before = f.stats.eseif_fallbacks;
    frame(&mut f, &[0, 1, 2, 3]);
    assert_eq!(f.stats.relocalisations, 1, "{:?}", f.stats);
    assert_eq!(f.stats.eseif_fallbacks, before, "{:?}", f.stats);
    assert_eq!(f.active_count(), 2, "relocalised from two tags");
    assert_eq!(f.solver_failures(), 0);
    let err = (f.nav().p - nav0.p).norm();
    assert!(err < 0.02, "{err} m off");
}
