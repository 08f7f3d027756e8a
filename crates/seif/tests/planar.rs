//! The filter core with the planar models plugged in (wheel odometry, range–bearing to point
//! landmarks): on data drawn from exactly the noise the models state, the EKF and the SEIF are
//! consistent (pose NEES over x, y, yaw inside its bounds over several seeds), and the SEIF with
//! every landmark active matches the EKF. What the real data (MR.CLAM) shows beyond this is the
//! data's, not the core's.

#![allow(clippy::unwrap_used)]

use nalgebra::{DMatrix, UnitQuaternion, Vector3};
use nekton_geom::se3::pose_error;
use nekton_geom::{MapKey, Pose};
use nekton_seif::model::{
    OdometryNoise, OdometryReading, RangeBearing, RangeBearingNoise, planar_initial_covariance,
    wrap_angle,
};
use nekton_seif::seif::{Recovery, Sparsification};
use nekton_seif::stepper::{PipelineConfig, PointObservation, Stepper};
use nekton_seif::{Backend, Ekf, MeasurementNoise, NavState, Seif, SeifConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const ODOMETRY: OdometryNoise = OdometryNoise {
    v_density: 0.03,
    w_density: 0.05,
};
const SENSOR: RangeBearingNoise = RangeBearingNoise {
    range_m: 0.1,
    bearing_rad: 0.03,
};
const DT_NS: u64 = 20_000_000;
const FRAME_EVERY: usize = 10;
const STEPS: usize = 3000;
const MAX_RANGE_M: f64 = 4.0;

fn start() -> NavState {
    NavState {
        p: Vector3::zeros(),
        v: Vector3::zeros(),
        q: UnitQuaternion::identity(),
        bg: Vector3::zeros(),
        ba: Vector3::zeros(),
    }
}

fn landmarks() -> Vec<Vector3<f64>> {
    [
        (2.0, 1.0),
        (-1.5, 2.5),
        (0.5, 4.0),
        (3.0, 3.5),
        (-2.0, -0.5),
        (1.0, -1.5),
    ]
    .iter()
    .map(|&(x, y)| Vector3::new(x, y, 0.0))
    .collect()
}

/// A robot driving loops (0.3 m/s, turning at a rate that varies slowly): the true poses, the
/// odometry it reports (true rates plus white noise of the stated density, held over each
/// interval) and its readings of the landmarks within range.
struct Run {
    truth: Vec<(u64, Pose)>,
    odometry: Vec<OdometryReading>,
    frames: Vec<(u64, Vec<PointObservation>)>,
}

fn simulate(seed: u64) -> Run {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut n = move || -> f64 { StandardNormal.sample(&mut rng) };
    let dt = DT_NS as f64 * 1e-9;
    let model = OdometryNoise {
        v_density: 0.0,
        w_density: 0.0,
    };
    let mut nav = start();
    let mut out = Run {
        truth: Vec::new(),
        odometry: Vec::new(),
        frames: Vec::new(),
    };
    let lms = landmarks();
    for k in 0..STEPS {
        let t = k as u64 * DT_NS;
        let (v, w) = (0.3, 0.25 + 0.2 * (k as f64 * 0.004).sin());
        // Reported rates: the true ones plus noise whose integral over dt has variance
        // density² dt (rate noise of variance density² / dt).
        out.odometry.push(OdometryReading {
            t_ns: t,
            v: v + n() * ODOMETRY.v_density / dt.sqrt(),
            w: w + n() * ODOMETRY.w_density / dt.sqrt(),
        });
        if k > 0 && k % FRAME_EVERY == 0 {
            let mut readings = Vec::new();
            for (i, l) in lms.iter().enumerate() {
                let Some((r, b)) = RangeBearing::predict(&nav, l) else {
                    continue;
                };
                if r < MAX_RANGE_M {
                    readings.push(PointObservation {
                        key: MapKey(u32::try_from(i).unwrap()),
                        range_m: r + n() * SENSOR.range_m,
                        bearing_rad: wrap_angle(b + n() * SENSOR.bearing_rad),
                    });
                }
            }
            out.truth.push((t, nav.pose()));
            out.frames.push((t, readings));
        }
        let mut m = nekton_seif::imu::Motion::identity();
        nekton_seif::MotionModel::integrate(
            &model,
            &mut nav,
            &mut m,
            &OdometryReading { t_ns: t, v, w },
            dt,
            1.0,
        );
    }
    out
}

fn cfg() -> PipelineConfig {
    let imu = nekton_seif::imu::ImuNoise {
        gyro: 0.0,
        accel: 0.0,
        gyro_walk: 0.0,
        accel_walk: 0.0,
    };
    PipelineConfig::new(
        MeasurementNoise {
            corner_px: 1.0,
            depth_m: 1.0,
        },
        imu,
    )
}

/// Planar pose NEES (x, y, yaw) of every frame, and the final pose.
fn run(filter: &mut dyn Backend, data: &Run) -> (Vec<f64>, Pose) {
    let times: Vec<u64> = data.frames.iter().map(|f| f.0).collect();
    let mut step = Stepper::new(ODOMETRY, &data.odometry, &[], &times);
    let mut observe = |i: usize, _: &mut dyn Backend| data.frames[i].1.clone();
    step.step_until(filter, &SENSOR, &cfg(), u64::MAX, &|_| {}, &mut observe);
    let report = step.finish();
    assert_eq!(report.frames.len(), data.frames.len());
    let nees: Vec<f64> = report
        .frames
        .iter()
        .zip(&data.truth)
        .map(|(f, (t, truth))| {
            assert_eq!(f.t_ns, *t);
            let e = pose_error(truth, &f.pose);
            let i = [0, 1, 5];
            let e3 = Vector3::from_fn(|r, _| e[i[r]]);
            let c3 = nalgebra::Matrix3::from_fn(|r, c| f.covariance[(i[r], i[c])]);
            e3.dot(&c3.cholesky().unwrap().solve(&e3))
        })
        .collect();
    (nees, report.frames.last().unwrap().pose)
}

fn p0() -> DMatrix<f64> {
    planar_initial_covariance(1e-3)
}

#[test]
fn planar_slam_is_consistent_when_the_data_has_the_models_noise() {
    let seeds = 12;
    let mut all = Vec::new();
    let mut per_seed = Vec::new();
    for seed in 0..seeds {
        let data = simulate(seed);
        let mut ekf = Ekf::new(start(), &p0());
        let (nees, _) = run(&mut ekf, &data);
        assert_eq!(ekf.landmark_count(), landmarks().len());
        per_seed.push(nees.iter().sum::<f64>() / nees.len() as f64);
        all.extend(nees);
    }
    let anees = all.iter().sum::<f64>() / all.len() as f64;
    eprintln!("planar EKF ANEES {anees:.3}, per seed {per_seed:.2?}");
    // Frames within one run are correlated, so the χ² bounds of independent values are far too
    // narrow; the per-seed ANEES of a consistent 3-dof filter scatter around 3. EKF-SLAM is
    // also known to grow overconfident in heading (the linearisation at changing estimates
    // gains spurious yaw information: Huang, Mourikis & Roumeliotis 2008), so one seed of twelve
    // may run away (seed 9: 15).
    let mut sorted = per_seed.clone();
    sorted.sort_by(f64::total_cmp);
    let median = 0.5 * (sorted[5] + sorted[6]);
    assert!(
        (2.0..=4.0).contains(&median),
        "planar EKF median ANEES {median:.2} (per seed {per_seed:.2?})"
    );
    assert!(
        per_seed.iter().filter(|&&a| a > 9.0).count() <= 1,
        "planar EKF per-seed ANEES {per_seed:.2?}"
    );
    assert!(anees < 5.0, "planar EKF ANEES {anees:.2}");
    // Without landmarks it is odometry only, and still consistent: its covariance grows as the
    // error does.
    let mut dr = Vec::new();
    for seed in 0..seeds {
        let mut data = simulate(100 + seed);
        for f in &mut data.frames {
            f.1.clear();
        }
        let mut ekf = Ekf::new(start(), &p0());
        dr.extend(run(&mut ekf, &data).0);
    }
    let dr_anees = dr.iter().sum::<f64>() / dr.len() as f64;
    eprintln!("dead-reckoning ANEES {dr_anees:.3}");
    assert!(
        (2.0..=4.2).contains(&dr_anees),
        "dead-reckoning ANEES {dr_anees:.2}"
    );
}

#[test]
fn the_seif_under_its_active_bound_matches_the_ekf_on_planar_data() {
    let data = simulate(7);
    let mut ekf = Ekf::new(start(), &p0());
    let (nees_ekf, end_ekf) = run(&mut ekf, &data);
    let config = SeifConfig {
        sparsification: Sparsification::Seif,
        max_active: 50,
        recovery: Recovery::Exact,
        // The default out-of-view rule: without a camera a landmark not read lately is not
        // sparsified while the active set is under its bound, so nothing is.
        ..SeifConfig::default()
    };
    let mut seif = Seif::new(config, start(), &p0());
    let (nees_seif, end_seif) = run(&mut seif, &data);
    let d = pose_error(&end_ekf, &end_seif);
    assert!(d.norm() < 1e-6, "end poses differ by {d}");
    let (a, b) = (
        nees_ekf.iter().sum::<f64>() / nees_ekf.len() as f64,
        nees_seif.iter().sum::<f64>() / nees_seif.len() as f64,
    );
    assert!((a - b).abs() < 1e-3 * a, "ANEES EKF {a} SEIF {b}");
    // Their joint covariances of the robot and every landmark (what range-bearing JCBB tests
    // with) agree too, cross-covariances between landmarks included, and hold the same
    // robot-landmark blocks as the joint marginals.
    let keys: Vec<MapKey> = (0..6).map(MapKey).collect();
    let a = ekf.joint_covariance(&keys).unwrap();
    let b = seif.joint_covariance(&keys).unwrap();
    assert_eq!(a.shape(), (15 + 6 * keys.len(), 15 + 6 * keys.len()));
    assert!(
        (&a - &b).abs().max() < 1e-6 * a.abs().max(),
        "joint covariances differ"
    );
    let m = ekf.joint_marginals(&keys[2..3]);
    let ll = a.view((15 + 12, 15 + 12), (6, 6)).clone_owned();
    assert!(
        (ll - DMatrix::from_column_slice(6, 6, m.landmarks[0].0.as_slice()))
            .abs()
            .max()
            < 1e-12
    );
    assert!(
        (a.view((0, 15 + 12), (15, 6)) - &m.landmarks[0].1)
            .abs()
            .max()
            < 1e-12
    );
    let off = a.view((15, 15 + 6), (6, 6)).abs().max();
    assert!(off > 1e-4, "landmarks 0 and 1 are correlated ({off})");
    assert!(
        ekf.joint_covariance(&[MapKey(99)]).is_none(),
        "an unknown key"
    );
    // Both mapped every landmark, each near the truth.
    for (key, pose, _) in seif.landmarks() {
        let truth = landmarks()[key.0 as usize];
        assert!(
            (pose.translation - truth).xy().norm() < 0.5,
            "landmark {key:?} at {:?}",
            pose.translation
        );
        assert!(pose.translation.z.abs() < 0.01, "off the plane");
    }
}

/// ESEIF with an active bound at what a frame reads: it relocalises from two or more of the
/// frame's range–bearing readings (x, y and yaw restarted from them, the rest carried), rarely
/// falls back to SEIF sparsification, and stays within 2× of the EKF's consistency on data with
/// the models' noise.
#[test]
fn eseif_relocalises_from_range_bearing_readings_and_stays_consistent() {
    let config = SeifConfig {
        sparsification: Sparsification::Eseif,
        max_active: 4,
        ..SeifConfig::default()
    };
    let (mut eseif_nees, mut ekf_nees) = (Vec::new(), Vec::new());
    let (mut relocalisations, mut fallbacks) = (0, 0);
    for seed in 0..6 {
        let data = simulate(200 + seed);
        let mut eseif = Seif::new(config, start(), &p0());
        let (nees, _) = run(&mut eseif, &data);
        eseif_nees.push(nees.iter().sum::<f64>() / nees.len() as f64);
        relocalisations += eseif.relocalisations();
        fallbacks += eseif.sparsification_fallbacks();
        assert_eq!(eseif.landmark_count(), landmarks().len(), "seed {seed}");
        let mut ekf = Ekf::new(start(), &p0());
        let (nees, _) = run(&mut ekf, &data);
        ekf_nees.push(nees.iter().sum::<f64>() / nees.len() as f64);
    }
    eprintln!(
        "planar ESEIF per-seed ANEES {eseif_nees:.2?} (EKF {ekf_nees:.2?}), \
         {relocalisations} relocalisations, {fallbacks} fallbacks"
    );
    assert!(relocalisations >= 100, "{relocalisations} relocalisations");
    assert!(
        fallbacks * 4 <= relocalisations,
        "{fallbacks} fallbacks for {relocalisations} relocalisations"
    );
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        0.5 * (v[2] + v[3])
    };
    let (e, k) = (median(&mut eseif_nees), median(&mut ekf_nees));
    // Measured: 3.28 against the EKF's 2.17 (SEIF sparsification at the same bound: 3.96).
    assert!(
        (1.5..=4.5).contains(&e) && e <= 2.0 * k,
        "ESEIF median ANEES {e:.2} (EKF {k:.2})"
    );
}

#[test]
fn a_robot_reading_another_moves_the_uncertain_one_and_the_gate_refuses_an_outlier() {
    use nekton_seif::ekf::RobotReading;
    let a = start();
    let b = NavState {
        p: Vector3::new(2.0, 0.0, 0.0),
        ..start()
    };
    // Robot a known to 1 mm, robot b to 1 m in x and y.
    let mut pb = p0();
    pb[(0, 0)] = 1.0;
    pb[(1, 1)] = 1.0;
    let reading = |range_m: f64| RangeBearing {
        key: MapKey(u32::MAX),
        range_m,
        bearing_rad: 0.0,
        noise: SENSOR,
    };
    let mut joint = Ekf::joint(&[(a, p0()), (b, pb.clone())]);
    let gate = Some(nekton_geom::chi2::CHI2_2DOF_99);
    // A reading 10 m long is 8 m off a 1 m uncertainty: refused, nothing moves.
    let far = joint.robot_reading(0, 1, &reading(10.0), gate);
    assert!(
        matches!(far, RobotReading::Gated(d2) if d2 > 50.0),
        "{far:?}"
    );
    joint.select(1);
    assert_eq!(joint.nav().p, b.p);
    // A reading of 2.5 m: b moves most of the 0.5 m (σ 1 m against the reading's 0.1 m),
    // a (1 mm) barely, and b's x variance falls to about the reading's.
    let near = joint.robot_reading(0, 1, &reading(2.5), gate);
    assert!(
        matches!(near, RobotReading::Applied(d2) if d2 < 1.0),
        "{near:?}"
    );
    joint.select(1);
    let moved = joint.nav().p.x - 2.0;
    assert!((moved - 0.5 / 1.01).abs() < 0.01, "b moved {moved}");
    let var_x = joint.pose_covariance()[(0, 0)];
    assert!((var_x - 0.01 / 1.01).abs() < 1e-3, "b's x variance {var_x}");
    joint.select(0);
    assert!(joint.nav().p.norm() < 1e-5, "a moved to {}", joint.nav().p);
    // A robot does not read itself.
    assert_eq!(
        joint.robot_reading(1, 1, &reading(1.0), None),
        RobotReading::NotApplicable
    );
}
