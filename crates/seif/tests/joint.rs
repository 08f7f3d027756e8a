//! The EKF over several robots (the central reference): robots that share no landmark behave as
//! separate filters whatever order they are processed in, and the formation factor is the
//! closed-form Gaussian update of the robots' relative position.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use nalgebra::{DMatrix, Matrix2, Vector2};
use nekton_seif::stepper::{RunReport, Stepper};
use nekton_seif::{Backend, Ekf};

/// Robot `k`'s inputs with its landmark keys moved to `1000 k + key` (no shared landmarks).
fn robot_inputs(k: usize) -> Inputs {
    let s = scenario("two-auvs", 3);
    let mut s = s;
    s.duration_s = 20.0;
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    let mut i = inputs(&s, &sim, &sim.robots[k]);
    for f in &mut i.frames {
        for o in &mut f.observations {
            o.key.0 += 1000 * u32::try_from(k).unwrap();
        }
    }
    i
}

/// Steps both robots of `joint` through their inputs, switching at each time of `grid`.
fn run_joint(joint: &mut Ekf, inputs: &[Inputs], grid: &[u64]) -> Vec<RunReport> {
    let times: Vec<Vec<u64>> = inputs
        .iter()
        .map(|i| i.frames.iter().map(|f| f.t_ns).collect())
        .collect();
    let mut steppers: Vec<Stepper<'_>> = inputs
        .iter()
        .zip(&times)
        .map(|(i, t)| Stepper::new(i.cfg.imu, &i.imu, &i.depth, t))
        .collect();
    for &until in grid.iter().chain([u64::MAX].iter()) {
        for (k, (st, i)) in steppers.iter_mut().zip(inputs).enumerate() {
            joint.select(k);
            let mut observe = |f: usize, _: &mut dyn Backend| i.frames[f].observations.clone();
            st.step_until(joint, &i.rig, &i.cfg, until, &|_| {}, &mut observe);
        }
    }
    steppers.into_iter().map(Stepper::finish).collect()
}

#[test]
fn robots_without_shared_landmarks_are_separate_filters_in_any_order() {
    let inputs = [robot_inputs(0), robot_inputs(1)];
    let alone: Vec<RunReport> = inputs
        .iter()
        .map(|i| {
            let mut e = ekf(i);
            run(&mut e, i)
        })
        .collect();
    let robots: Vec<_> = inputs.iter().map(initial).collect();
    let end = inputs[0].frames.last().unwrap().t_ns;
    let grid: Vec<u64> = (1..20).map(|k| k * end / 20).collect();
    for grid in [Vec::new(), grid] {
        let mut joint = Ekf::joint(&robots);
        let reports = run_joint(&mut joint, &inputs, &grid);
        for (k, (j, a)) in reports.iter().zip(&alone).enumerate() {
            assert_eq!(j.frames.len(), a.frames.len());
            for (fj, fa) in j.frames.iter().zip(&a.frames) {
                let dp = (fj.pose.translation - fa.pose.translation).norm();
                let dc = (fj.covariance - fa.covariance).abs().max();
                assert!(dp < 1e-6, "robot {k}: pose differs by {dp} m");
                assert!(dc < 1e-9, "robot {k}: covariance differs by {dc}");
            }
        }
        // The two maps sit side by side, each as its robot alone built it.
        let mut e = ekf(&inputs[1]);
        run(&mut e, &inputs[1]);
        let own: Vec<_> = e.landmarks();
        let all = joint.landmarks();
        assert_eq!(all.len(), own.len() + ekf_landmarks(&inputs[0]));
        for (key, pose, cov) in own {
            let (_, p, c) = all.iter().find(|l| l.0 == key).unwrap();
            assert!((p.translation - pose.translation).norm() < 1e-6);
            assert!((c - cov).abs().max() < 1e-9);
        }
    }
}

fn ekf_landmarks(i: &Inputs) -> usize {
    let mut e = ekf(i);
    run(&mut e, i);
    e.landmark_count()
}

#[test]
fn the_formation_factor_is_the_gaussian_update_of_the_relative_position() {
    let i = robot_inputs(0);
    let (mut a, mut pa) = initial(&i);
    let (mut b, mut pb) = initial(&i);
    a.p.x = 1.0;
    b.p.x = 4.5;
    b.p.y = 0.5;
    // Different, correlated horizontal covariances.
    pa[(0, 0)] = 0.5;
    pa[(1, 1)] = 0.2;
    pa[(0, 1)] = 0.1;
    pa[(1, 0)] = 0.1;
    pb[(0, 0)] = 1.0;
    pb[(1, 1)] = 2.0;
    let mut joint = Ekf::joint(&[(a, pa.clone()), (b, pb.clone())]);
    let offset = Vector2::new(3.0, 0.0);
    let info = Matrix2::new(4.0, 1.0, 1.0, 2.0);
    joint.relative_position(0, 1, offset, &info);

    // Closed form on x = [p_a; p_b] (horizontal), h(x) = p_b − p_a.
    let mut p = DMatrix::zeros(4, 4);
    p.view_mut((0, 0), (2, 2))
        .copy_from(&pa.view((0, 0), (2, 2)));
    p.view_mut((2, 2), (2, 2))
        .copy_from(&pb.view((0, 0), (2, 2)));
    let h = DMatrix::from_row_slice(2, 4, &[-1.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 1.0]);
    let r = DMatrix::from_column_slice(2, 2, info.try_inverse().unwrap().as_slice());
    let s = &h * &p * h.transpose() + r;
    let k = &p * h.transpose() * s.try_inverse().unwrap();
    let z = DMatrix::from_column_slice(2, 1, offset.as_slice());
    let mu = DMatrix::from_column_slice(4, 1, &[1.0, 0.0, 4.5, 0.5]);
    let mu_post = &mu + &k * (&z - &h * &mu);
    let p_post = &p - &k * &h * &p;

    let got = [joint.nav_of(0).unwrap().p, joint.nav_of(1).unwrap().p];
    for (r, g) in got.iter().enumerate() {
        for c in 0..2 {
            let d = g[c] - mu_post[(2 * r + c, 0)];
            assert!(d.abs() < 1e-12, "robot {r} axis {c}: {d}");
        }
    }
    joint.select(1);
    let cov_b = joint.pose_covariance();
    for r in 0..2 {
        for c in 0..2 {
            let d = cov_b[(r, c)] - p_post[(2 + r, 2 + c)];
            assert!(d.abs() < 1e-12, "Σ_b[{r},{c}] off by {d}");
        }
    }
    // The vertical position and robot a's attitude are untouched.
    assert_eq!(joint.nav_of(0).unwrap().p.z, a.p.z);
    assert_eq!(joint.nav_of(0).unwrap().q, a.q);
    // A motion of one robot carries its cross-covariance with the other: P_ab ← Φ P_ab, and for
    // the first robot in the state as well as for a later one.
    for (moving, other) in [(0usize, 1usize), (1, 0)] {
        let mut motion = nekton_seif::imu::Motion::identity();
        motion.phi[(0, 3)] = 0.5;
        motion.phi[(1, 0)] = 0.25;
        let before = joint.covariance();
        joint.select(moving);
        let nav = *joint.nav();
        joint.predict(nav, &motion);
        let phi = DMatrix::from_column_slice(15, 15, motion.phi.as_slice());
        let cross = before
            .view((15 * moving, 15 * other), (15, 15))
            .clone_owned();
        let want = &phi * cross;
        let after = joint.covariance();
        let got = after.view((15 * moving, 15 * other), (15, 15));
        assert!((got - &want).abs().max() < 1e-12, "robot {moving} moved");
        assert!(want.abs().max() > 1e-3, "the factor correlated the robots");
        let sym = after.view((15 * other, 15 * moving), (15, 15));
        assert!((sym - want.transpose()).abs().max() < 1e-12);
    }
    // An unknown robot or a robot with itself changes nothing.
    let before = joint.covariance();
    joint.relative_position(0, 0, offset, &info);
    joint.relative_position(0, 7, offset, &info);
    assert_eq!(joint.covariance(), before);
}
