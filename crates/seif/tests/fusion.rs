//! Map merging's entry points into the filters: stepping, fusing landmark positions (and taking
//! a fusion back), prior landmarks. SEIF without sparsification and the EKF must agree.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use nalgebra::{Matrix3, Vector3};
use nekton_geom::{MapKey, Pose};
use nekton_seif::stepper::{RunReport, Stepper};
use nekton_seif::{Backend, PositionFusion, Recovery, SeifConfig, Sparsification};

fn exact_seif(i: &Inputs) -> nekton_seif::Seif {
    seif(
        i,
        SeifConfig {
            sparsification: Sparsification::Off,
            recovery: Recovery::Exact,
            ..SeifConfig::default()
        },
    )
}

/// Runs to `half`, calls `act`, runs to the end.
fn run_in_two(
    backend: &mut dyn Backend,
    i: &Inputs,
    half: u64,
    act: &dyn Fn(&mut dyn Backend),
) -> RunReport {
    let times: Vec<u64> = i.frames.iter().map(|f| f.t_ns).collect();
    let mut stepper = Stepper::new(i.cfg.imu, &i.imu, &i.depth, &times);
    let mut observe = |k: usize, _: &mut dyn Backend| i.frames[k].observations.clone();
    stepper.step_until(backend, &i.rig, &i.cfg, half, &|_| {}, &mut observe);
    assert!(!stepper.done());
    act(backend);
    stepper.step_until(backend, &i.rig, &i.cfg, u64::MAX, &|_| {}, &mut observe);
    assert!(stepper.done());
    stepper.finish()
}

fn positions(b: &mut dyn Backend) -> Vec<(MapKey, Vector3<f64>, Matrix3<f64>)> {
    b.landmarks()
        .into_iter()
        .map(|(k, p, c)| (k, p.translation, c.fixed_view::<3, 3>(0, 0).into_owned()))
        .collect()
}

#[test]
fn stepping_equals_one_run() {
    let s = scenario("tiny", 2);
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    let i = inputs(&s, &sim, &sim.robots[0]);
    let mut a = exact_seif(&i);
    let mut b = exact_seif(&i);
    let ra = run(&mut a, &i);
    let half = i.frames[i.frames.len() / 2].t_ns;
    let rb = run_in_two(&mut b, &i, half, &|_| {});
    assert_eq!(ra.frames.len(), rb.frames.len());
    for (x, y) in ra.frames.iter().zip(&rb.frames) {
        assert_eq!(x.pose, y.pose, "t = {}", x.t_ns);
        assert_eq!(x.covariance, y.covariance);
    }
}

#[test]
fn fusion_agrees_between_seif_and_ekf_and_can_be_taken_back() {
    let s = scenario("tiny", 3);
    let sim = nekton_sim::simulate(&s, &|_| {}).unwrap();
    let i = inputs(&s, &sim, &sim.robots[0]);
    let half = i.frames[i.frames.len() / 2].t_ns;
    // Another robot's view of two mapped landmarks and of one this robot has not mapped.
    let act = |b: &mut dyn Backend| {
        let lm = positions(b);
        assert!(lm.len() >= 2, "{} landmarks by half time", lm.len());
        let info = Matrix3::new(400.0, 50.0, 0.0, 50.0, 300.0, 10.0, 0.0, 10.0, 900.0);
        let mut f: Vec<PositionFusion> = lm[..2]
            .iter()
            .map(|(k, p, _)| PositionFusion {
                key: *k,
                position: p + Vector3::new(0.03, -0.02, 0.01),
                information: info,
            })
            .collect();
        let far = Pose::new(
            nalgebra::UnitQuaternion::identity(),
            Vector3::new(5.0, 5.0, -9.0),
        );
        b.add_landmark_prior(MapKey(1000), far, 0.25);
        b.add_landmark_prior(MapKey(1000), far, 0.25); // a second time is a no-op
        f.push(PositionFusion {
            key: MapKey(1000),
            position: Vector3::new(5.1, 4.9, -9.0),
            information: info,
        });
        f.push(PositionFusion {
            key: MapKey(4242), // unknown: ignored
            position: Vector3::zeros(),
            information: info,
        });
        b.fuse_positions(&f);
    };
    let mut ekf = ekf(&i);
    let mut seif = exact_seif(&i);
    let re = run_in_two(&mut ekf, &i, half, &act);
    let rs = run_in_two(&mut seif, &i, half, &act);
    const REL: f64 = 1e-6;
    for (a, b) in re.frames.iter().zip(&rs.frames) {
        let d = (a.pose.translation - b.pose.translation).norm();
        assert!(d <= REL * a.pose.translation.norm(), "t={}: {d}", a.t_ns);
        assert!((a.covariance - b.covariance).norm() <= REL * a.covariance.norm());
    }
    let (le, ls) = (positions(&mut ekf), positions(&mut seif));
    assert_eq!(le.len(), ls.len());
    let far = le.iter().find(|l| l.0 == MapKey(1000)).unwrap();
    // The imported landmark sits where the other robot put it, with its information.
    assert!((far.1 - Vector3::new(5.1, 4.9, -9.0)).norm() < 1e-6);
    for ((ka, pa, ca), (kb, pb, cb)) in le.iter().zip(&ls) {
        assert_eq!(ka, kb);
        assert!((pa - pb).norm() <= REL * pa.norm(), "landmark {ka}");
        assert!(
            (ca - cb).norm() <= REL * ca.norm(),
            "landmark {ka} covariance"
        );
    }

    // Taking a fusion back (negative information at the same position) restores the filter.
    for backend in [&mut ekf as &mut dyn Backend, &mut seif] {
        let before = positions(backend);
        let (k, p, _) = before[0];
        let info = Matrix3::from_diagonal(&Vector3::new(1e6, 1e6, 4e5));
        let z = p + Vector3::new(0.2, 0.1, -0.05);
        backend.fuse_positions(&[PositionFusion {
            key: k,
            position: z,
            information: info,
        }]);
        let moved = positions(backend);
        assert!((moved[0].1 - p).norm() > 0.05, "the fusion moved it");
        assert!(moved[0].2.trace() < before[0].2.trace());
        backend.fuse_positions(&[PositionFusion {
            key: k,
            position: z,
            information: -info,
        }]);
        let after = positions(backend);
        for ((_, pa, ca), (_, pb, cb)) in before.iter().zip(&after) {
            assert!((pa - pb).norm() < 1e-6, "{} vs {}", pa, pb);
            assert!((ca - cb).norm() <= 1e-6 * ca.norm());
        }
    }
}
