//! The filters on simulated data: SEIF = EKF without sparsification, consistency, accuracy,

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]
//! faults.

mod common;

use common::*;
use nekton_seif::{Backend, Recovery, SeifConfig, Sparsification};

#[test]
fn seif_without_sparsification_equals_the_ekf() {
    let s = scenario("tiny", 1);
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    let i = inputs(&s, &sim, &sim.robots[0]);
    let mut ekf = ekf(&i);
    let mut seif = seif(
        &i,
        SeifConfig {
            sparsification: Sparsification::Off,
            recovery: Recovery::Exact,
            ..SeifConfig::default()
        },
    );
    let re = run(&mut ekf, &i);
    let rs = run(&mut seif, &i);
    assert!(
        ekf.landmark_count() >= 5,
        "{} landmarks",
        ekf.landmark_count()
    );
    // Relative agreement 1e-6 (issue); both are the same algebra in two forms.
    const REL: f64 = 1e-6;
    for (a, b) in re.frames.iter().zip(&rs.frames) {
        let d = (a.pose.translation - b.pose.translation).norm();
        assert!(
            d <= REL * a.pose.translation.norm(),
            "t={} mean differs by {d}",
            a.t_ns
        );
        let dc = (a.covariance - b.covariance).norm();
        assert!(
            dc <= REL * a.covariance.norm(),
            "t={} covariance differs by {dc}",
            a.t_ns
        );
    }
    let le = ekf.landmarks();
    let ls = seif.landmarks();
    for ((ka, pa, ca), (kb, pb, cb)) in le.iter().zip(&ls) {
        assert_eq!(ka, kb);
        assert!((pa.translation - pb.translation).norm() <= REL * pa.translation.norm());
        assert!(
            (ca - cb).norm() <= REL * ca.norm(),
            "landmark {ka} marginal covariance"
        );
    }
}

/// 95% two-sided χ² bounds of the average of `n` NEES values with `dof` degrees of freedom,
/// Wilson–Hilferty approximation (accurate to < 1% for n·dof ≥ 60).
fn anees_bounds(dof: f64, n: f64) -> (f64, f64) {
    let k = dof * n;
    let q = |z: f64| k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3) / n;
    (q(-1.959_964), q(1.959_964))
}

/// ANEES of each back-end over `seeds` runs of tiny: per run the time-averaged NEES, then the
/// mean over runs, checked against the bounds of a mean of `seeds` values (6 dof each).
fn anees(seeds: u64, make: &dyn Fn(&Inputs) -> Box<dyn Backend>) -> (f64, f64) {
    let mut total = 0.0;
    let mut rmse = 0.0;
    for seed in 0..seeds {
        let s = scenario("tiny", 100 + seed);
        let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
        let i = inputs(&s, &sim, &sim.robots[0]);
        let mut b = make(&i);
        let rep = run(b.as_mut(), &i);
        let (nees, e) = score(&i, &sim.robots[0], &rep);
        total += nees;
        rmse += e;
    }
    (total / seeds as f64, rmse / seeds as f64)
}

#[test]
fn consistency_over_20_seeds() {
    let seeds = 20;
    let (lo, hi) = anees_bounds(6.0, seeds as f64);
    let (ekf_anees, ekf_rmse) = anees(seeds, &|i| Box::new(ekf(i)));
    let (seif_anees, seif_rmse) = anees(seeds, &|i| Box::new(seif(i, SeifConfig::default())));
    let (eseif_anees, eseif_rmse) = anees(seeds, &|i| {
        Box::new(seif(
            i,
            SeifConfig {
                sparsification: Sparsification::Eseif,
                ..SeifConfig::default()
            },
        ))
    });
    println!(
        "ANEES bounds [{lo:.2}, {hi:.2}]: EKF {ekf_anees:.2} (rmse {ekf_rmse:.4} m), SEIF {seif_anees:.2} ({seif_rmse:.4}), ESEIF {eseif_anees:.2} ({eseif_rmse:.4})"
    );
    assert!(
        ekf_anees > lo && ekf_anees < hi,
        "EKF ANEES {ekf_anees} outside [{lo}, {hi}]"
    );
    // ESEIF keeps Ω sparse without SEIF's false independence: consistent here too.
    assert!(
        eseif_anees > lo && eseif_anees < hi,
        "ESEIF ANEES {eseif_anees} outside [{lo}, {hi}]"
    );
    // SEIF sparsification is overconfident: measured 8.80 against the upper bound 7.61 at the
    // default out_of_view_frames = 10 (17.4 was the value at 0, before that default).
    assert!(
        seif_anees > ekf_anees,
        "SEIF {seif_anees} vs EKF {ekf_anees}"
    );
    // All three estimate the trajectory equally well on tiny.
    assert!(seif_rmse < 1.3 * ekf_rmse && eseif_rmse < 1.3 * ekf_rmse);
}

#[test]
fn seif_is_as_accurate_as_the_ekf_on_two_auvs() {
    // Mean ATE over three seeds per robot: one seed is too noisy a yardstick for a ratio.
    let seeds = [7, 8, 9];
    let mut ate = [[0.0; 3]; 2];
    for seed in seeds {
        let s = scenario("two-auvs", seed);
        let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
        for (k, r) in sim.robots.iter().enumerate() {
            let i = inputs(&s, &sim, r);
            let mut e = ekf(&i);
            let mut sf = seif(&i, SeifConfig::default());
            let mut es = seif(
                &i,
                SeifConfig {
                    sparsification: Sparsification::Eseif,
                    ..SeifConfig::default()
                },
            );
            let runs: [&mut dyn Backend; 3] = [&mut e, &mut sf, &mut es];
            for (j, b) in runs.into_iter().enumerate() {
                let rep = run(b, &i);
                ate[k][j] += score(&i, r, &rep).1 / seeds.len() as f64;
            }
        }
    }
    for (k, [ekf_ate, seif_ate, eseif_ate]) in ate.iter().enumerate() {
        println!(
            "auv{k}: mean ATE EKF {ekf_ate:.4} m, SEIF {seif_ate:.4} m ({:.2}x), ESEIF {eseif_ate:.4} m ({:.2}x)",
            seif_ate / ekf_ate,
            eseif_ate / ekf_ate
        );
        assert!(
            *seif_ate <= 1.3 * ekf_ate,
            "auv{k}: SEIF {seif_ate} vs EKF {ekf_ate}"
        );
        assert!(
            *eseif_ate <= 1.3 * ekf_ate,
            "auv{k}: ESEIF {eseif_ate} vs EKF {ekf_ate}"
        );
    }
}

#[test]
fn an_imu_gap_is_bridged_and_no_detections_still_dead_reckons() {
    let s = scenario("tiny", 3);
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    let r = &sim.robots[0];
    let mut i = inputs(&s, &sim, r);
    // Drop 1 s of IMU (t = 4..5 s).
    i.imu
        .retain(|m| m.t_ns < 4_000_000_000 || m.t_ns >= 5_000_000_000);
    let mut e = ekf(&i);
    let rep = run(&mut e, &i);
    assert_eq!(rep.imu_gaps.len(), 1, "{:?}", rep.imu_gaps);
    assert_eq!(rep.imu_gaps[0].0, 3_995_000_000);
    assert_eq!(rep.frames.len(), r.frames.len());
    let (nees, rmse) = score(&i, r, &rep);
    assert!(
        rmse < 0.5 && nees.is_finite(),
        "gap bridged: rmse {rmse}, NEES {nees}"
    );

    let mut blind = inputs(&s, &sim, r);
    for f in &mut blind.frames {
        f.observations.clear();
    }
    let mut e = ekf(&blind);
    let rep = run(&mut e, &blind);
    assert_eq!(
        rep.frames.len(),
        r.frames.len(),
        "a pose per frame without any tag"
    );
    assert_eq!(e.landmark_count(), 0);
    let (nees, rmse) = score(&blind, r, &rep);
    // Dead reckoning from an unknown initial velocity (σ = 1 m/s): metres of drift, but the
    // covariance says so.
    assert!(
        rmse > 0.05 && nees < 30.0,
        "dead reckoning: rmse {rmse}, NEES {nees}"
    );
}

/// The dense EKF's costs without a clock: one pass over its covariance per frame (the depth
/// reading before a frame and the frame's tags are subtracted together), and its storage
/// reallocated O(log n) times as the map grows, not once per landmark.
#[test]
fn the_ekf_passes_over_its_covariance_once_a_frame_and_rarely_grows_it() {
    let s = scenario("two-auvs", 1);
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    let i = inputs(&s, &sim, &sim.robots[0]);
    let mut e = ekf(&i);
    let rep = run(&mut e, &i);
    let frames = rep.frames.len() as u64;
    let tagged = i
        .frames
        .iter()
        .filter(|f| !f.observations.is_empty())
        .count() as u64;
    assert!(tagged > 100, "{tagged} frames with tags");
    assert!(
        e.passes() >= tagged && e.passes() <= frames,
        "{} passes over {frames} frames ({tagged} with tags)",
        e.passes()
    );
    // A thousand landmarks more, one at a time (as imports arrive), with the covariance kept.
    let before = e.covariance();
    let (grown, n0) = (e.growths(), before.nrows());
    let far = nekton_geom::Pose::new(
        nalgebra::UnitQuaternion::identity(),
        nalgebra::Vector3::new(5.0, 5.0, -9.0),
    );
    for k in 0..1000 {
        e.add_landmark_prior(nekton_geom::MapKey(100_000 + k), far, 0.25);
    }
    let after = e.covariance();
    let n = after.nrows();
    assert_eq!(n, n0 + 6 * 1000);
    assert_eq!(after.view((0, 0), (n0, n0)), before);
    assert!(after.view((n0, 0), (n - n0, n0)).iter().all(|&v| v == 0.0));
    let bound = 1.0 + (n as f64 / n0 as f64).ln() / 1.25f64.ln();
    let growths = e.growths() - grown;
    assert!(
        (growths as f64) <= bound,
        "{growths} reallocations for 1 000 landmarks (bound {bound:.1})"
    );
}

/// ESEIF's relocalisation starts the new robot with no information on its pose (only the
/// frame's reserved observations give it one), so the map it builds is as uncertain as the
/// EKF's. It used to carry the old pose's local marginal over as a prior: information the
/// marginalisation had just put into the map, counted twice at every relocalisation. On 300 s
/// of long-survey the landmarks' variances then came out about a thousand times smaller than
/// the EKF's (landmark ANEES 2.7·10⁴, pose 6.9·10³). Here (150 s, seed 6, oracle association):
/// the median ratio of ESEIF's landmark position variance to the EKF's was 0.002 before, 0.47
/// after; pose ANEES 12.9 before, 0.70 after (EKF 3.37).
#[test]
fn eseif_maps_are_as_uncertain_as_the_ekfs_on_a_long_survey() {
    let mut s = scenario("long-survey", 6);
    s.duration_s = 150.0;
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    let i = inputs(&s, &sim, &sim.robots[0]);
    let mut e = ekf(&i);
    let mut es = seif(
        &i,
        SeifConfig {
            sparsification: Sparsification::Eseif,
            ..SeifConfig::default()
        },
    );
    let re = run(&mut e, &i);
    let rs = run(&mut es, &i);
    let (ekf_nees, ekf_rmse) = score(&i, &sim.robots[0], &re);
    let (eseif_nees, eseif_rmse) = score(&i, &sim.robots[0], &rs);
    let le = e.landmarks();
    let ls = es.landmarks();
    let mut ratios: Vec<f64> = le
        .iter()
        .filter_map(|(k, _, ce)| {
            let (_, _, cs) = ls.iter().find(|(ks, _, _)| ks == k)?;
            let tr = |c: &nalgebra::Matrix6<f64>| c[(0, 0)] + c[(1, 1)] + c[(2, 2)];
            Some(tr(cs) / tr(ce))
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    println!(
        "{} landmarks, ESEIF/EKF position variance median {median:.3} (min {:.3}); pose ANEES EKF {ekf_nees:.2} ESEIF {eseif_nees:.2}; rmse {ekf_rmse:.4} / {eseif_rmse:.4} m; {:?}",
        ratios.len(),
        ratios[0],
        es.stats
    );
    assert!(es.stats.relocalisations >= 10, "{:?}", es.stats);
    assert!(ratios.len() >= 50, "{} landmarks", ratios.len());
    assert!((0.3..=3.0).contains(&median), "variance ratio {median}");
    assert!(
        eseif_nees < 2.0 * ekf_nees.max(6.0),
        "ESEIF pose ANEES {eseif_nees}"
    );
}
