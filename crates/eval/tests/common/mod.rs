//! Test fixtures for the metric code: a hand-made DATASET/, a DATASET/ from `nekton generate`,
//! and a FAKE RESULTS/ made from a dataset's ground truth plus seeded noise (not an estimator's
//! output: its errors are drawn from the covariance it reports, so it is consistent by
//! construction, with a few association errors injected on purpose).

#![allow(clippy::unwrap_used, dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector2, Vector3, Vector6};
use nekton_dataset::{
    AssociationRow, AssociationTarget, CameraSensor, CommRecord, CovarianceRow, DatasetDir,
    DatasetManifest, DatasetWriter, DetectionRow, GroundTruthRow, LandmarkId, LandmarkKey,
    LandmarkRow, MapLandmarkRow, MergeRecord, Nanos, ResultsDir, ResultsManifest, ResultsWriter,
    TagId, Timing, TumRow, VisibleRow,
};
use nekton_eval::frames::{team_frames, world_from_map};
use nekton_geom::{Pose, so3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, StandardNormal};

/// The workspace root (two levels above this crate).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

/// The `nekton` binary: `$NEKTON_BIN`, else `<target>/debug/nekton` beside this test's
/// executable, built with `cargo build -p nekton` if it is not there yet.
pub fn nekton_bin() -> PathBuf {
    if let Ok(bin) = std::env::var("NEKTON_BIN") {
        return PathBuf::from(bin);
    }
    // <target>/debug/deps/<test> → <target>/debug/nekton
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().unwrap().parent().unwrap().join("nekton");
    if !bin.is_file() {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .args(["build", "-p", "nekton"])
            .current_dir(workspace_root())
            .status()
            .unwrap();
        assert!(status.success(), "cargo build -p nekton failed");
    }
    assert!(bin.is_file(), "no nekton binary at {}", bin.display());
    bin
}

/// `nekton generate <scenario> --no-images --out <dest>`.
pub fn generate(scenario: &str, dest: &Path) -> DatasetDir {
    let out = Command::new(nekton_bin())
        .args(["generate", scenario, "--no-images", "--out"])
        .arg(dest)
        .current_dir(workspace_root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "nekton generate failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    DatasetDir::open(dest).unwrap()
}

/// Four tags around a circle; four square "corner" patterns per label.
fn square(center: Vector2<f64>) -> [Vector2<f64>; 4] {
    let h = 12.0;
    [
        center + Vector2::new(-h, h),
        center + Vector2::new(h, h),
        center + Vector2::new(h, -h),
        center + Vector2::new(-h, -h),
    ]
}

/// A small hand-made dataset: one robot `auv0` on a 5 m circle at 5 m depth for 10 s, 12 tags
/// on the seabed, labels for the tags within 3 m horizontally (fake but consistent pixels).
pub fn handmade_dataset(dest: &Path, scenario: &str) -> DatasetDir {
    let mut w = DatasetWriter::create(dest, false).unwrap();
    w.write_scenario_toml(&format!("name = \"{scenario}\"\n"))
        .unwrap();
    let tags: Vec<LandmarkRow> = (0..12)
        .map(|i| {
            let a = f64::from(i) * std::f64::consts::TAU / 12.0;
            LandmarkRow {
                landmark: LandmarkId(i),
                tag_id: TagId(i % 10),
                size_m: 0.25,
                world_from_tag: Isometry3::from_parts(
                    Translation3::new(5.5 * a.cos(), 5.5 * a.sin(), -7.5),
                    UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, a),
                ),
            }
        })
        .collect();
    w.write_landmarks(&tags).unwrap();
    w.write_links(&[]).unwrap();
    let mut gt = Vec::new();
    let mut tum = Vec::new();
    let mut labels = Vec::new();
    for k in 0..=100u64 {
        let t = k as f64 * 0.1;
        let a = t * 0.4;
        let pose = Isometry3::from_parts(
            Translation3::new(5.0 * a.cos(), 5.0 * a.sin(), -5.0 + 0.1 * a.sin()),
            UnitQuaternion::from_euler_angles(0.0, 0.0, a + std::f64::consts::FRAC_PI_2),
        );
        let ts = Nanos(k * 100_000_000);
        gt.push(GroundTruthRow {
            timestamp: ts,
            world_from_body: pose,
            velocity: Vector3::new(-2.0 * a.sin(), 2.0 * a.cos(), 0.0),
            gyro_bias: Vector3::zeros(),
            accel_bias: Vector3::zeros(),
        });
        tum.push(TumRow {
            timestamp: ts,
            world_from_body: pose,
        });
        for tag in &tags {
            let d = tag.world_from_tag.translation.vector - pose.translation.vector;
            if d.xy().norm() < 3.0 {
                let c = Vector2::new(320.0 + 80.0 * d.x, 240.0 + 80.0 * d.y);
                labels.push(VisibleRow {
                    timestamp: ts,
                    landmark: tag.landmark,
                    tag_id: tag.tag_id,
                    corners: square(c),
                    distance_m: d.norm(),
                    visible_fraction: 1.0,
                    in_image_fraction: 1.0,
                });
            }
        }
    }
    w.write_groundtruth("auv0", &gt).unwrap();
    w.write_groundtruth_tum("auv0", &tum).unwrap();
    // The image the fake pixels are in (eval reads its size for the recall rule).
    w.write_camera_sensor(
        "auv0",
        &CameraSensor {
            comment: String::new(),
            body_from_sensor: nalgebra::Matrix4::identity(),
            rate_hz: 10.0,
            resolution: [640, 480],
            intrinsics: [400.0, 400.0, 320.0, 240.0],
            distortion_coefficients: [0.0; 4],
        },
    )
    .unwrap();
    w.write_visible_labels("auv0", &labels).unwrap();
    w.finish(&DatasetManifest {
        scenario: scenario.into(),
        robots: vec!["auv0".into()],
        generator: "nekton-eval test fixture".into(),
    })
    .unwrap()
}

/// How the fake run is made.
#[derive(Clone, Debug)]
pub struct FakeRun {
    /// Seed of every random draw.
    pub seed: u64,
    /// Position error std at t = 0, metres, growing by `sigma_p_per_s` each second.
    pub sigma_p0: f64,
    /// Growth of the position error std, metres per second.
    pub sigma_p_per_s: f64,
    /// Attitude error std, radians.
    pub sigma_theta: f64,
    /// The covariance written is the true one times this (1 = consistent, < 1 overconfident).
    pub covariance_scale: f64,
    /// Probability that a true detection is associated with another existing key.
    pub p_wrong: f64,
    /// Probability that a true detection is rejected.
    pub p_reject: f64,
    /// Probability that a re-observation gets a new key anyway.
    pub p_false_new: f64,
    /// Probability per frame of a false detection.
    pub p_false_detection: f64,
    /// Method name written in associations.csv.
    pub method: String,
    /// Whether the other robots merge into the first (else each stays in its own frame).
    pub merge: bool,
}

impl Default for FakeRun {
    fn default() -> Self {
        Self {
            seed: 1,
            sigma_p0: 0.02,
            sigma_p_per_s: 0.004,
            sigma_theta: 0.004,
            covariance_scale: 1.0,
            p_wrong: 0.02,
            p_reject: 0.02,
            p_false_new: 0.005,
            p_false_detection: 0.02,
            method: "id".into(),
            merge: true,
        }
    }
}

/// Writes a FAKE RESULTS/ for `dataset` at `dest` (see the module doc). With two or more
/// robots, every robot merges into the first at its first delivered link to it.
pub fn fake_results(dataset: &DatasetDir, dest: &Path, run: &FakeRun) -> ResultsDir {
    fake_results_injected(dataset, dest, run).0
}

/// What [`fake_results_injected`] put into one robot's results, to compare the evaluation with.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Injected {
    /// Re-observations associated with another existing key.
    pub wrong: usize,
    /// Re-observations rejected.
    pub rejected: usize,
    /// Re-observations given a new key.
    pub false_new: usize,
    /// False detections (rejected or given a new key).
    pub false_detections: usize,
    /// Of those, rejected.
    pub false_rejected: usize,
    /// True detections written (whatever their association).
    pub true_detections: usize,
    /// Per pose: the NEES of the injected error under the covariance written.
    pub nees: Vec<f64>,
    /// Per pose: the length of the injected position error, metres.
    pub position_errors: Vec<f64>,
    /// Per landmark written: the length of its injected position error, metres.
    pub landmark_errors: Vec<f64>,
}

/// [`fake_results`], and per robot what it injected.
pub fn fake_results_injected(
    dataset: &DatasetDir,
    dest: &Path,
    run: &FakeRun,
) -> (ResultsDir, BTreeMap<String, Injected>) {
    let mut injected: BTreeMap<String, Injected> = BTreeMap::new();
    let mut rng = ChaCha8Rng::seed_from_u64(run.seed);
    let robots = dataset.robots().to_vec();
    let links = dataset.read_links().unwrap();
    let truth_tags: BTreeMap<LandmarkId, LandmarkRow> = dataset
        .read_landmarks()
        .unwrap()
        .into_iter()
        .map(|l| (l.landmark, l))
        .collect();

    // Merges: each other robot into the first, at its first delivered link in the second half
    // of the run (when both have mapped something).
    let half = links.last().map_or(0, |l| l.timestamp.0 / 2);
    let mut merge_times: Vec<(Nanos, String)> = Vec::new();
    for r in robots.iter().skip(1).filter(|_| run.merge) {
        let first = links.iter().find(|l| {
            l.delivered
                && l.timestamp.0 >= half
                && ((l.from == robots[0] && &l.to == r) || (&l.from == r && l.to == robots[0]))
        });
        if let Some(l) = first {
            merge_times.push((l.timestamp, r.clone()));
        }
    }
    merge_times.sort();
    let stub_merges: Vec<MergeRecord> = merge_times
        .iter()
        .map(|(t, r)| MergeRecord {
            timestamp: *t,
            robots: [robots[0].clone(), r.clone()],
            matched: vec![],
            a_from_b: Isometry3::identity(),
            bytes: 0,
            received: vec![],
            revoked: false,
        })
        .collect();
    let frame_of = team_frames(&robots, &stub_merges);
    let start_of = |r: &str| {
        let gt = dataset.read_groundtruth(r).unwrap();
        Pose::from_isometry(&gt[0].world_from_body)
    };

    let mut w = ResultsWriter::create(dest, false).unwrap();
    let mut map_rows = Vec::new();
    // Per robot: (time a key was first used, physical tag) for the merge pairs.
    let mut keys_of: BTreeMap<String, Vec<(Nanos, LandmarkId, LandmarkKey)>> = BTreeMap::new();
    for robot in &robots {
        let inj = injected.entry(robot.clone()).or_default();
        let map_from_world = world_from_map(&start_of(&frame_of[robot])).inverse();
        let gt = dataset.read_groundtruth_tum(robot).unwrap();
        let t0 = gt[0].timestamp.as_secs_f64();
        // Smooth errors with exactly the reported marginal covariance: an AR(1) process in
        // whitened coordinates, e_t = L_t (ρ w_{t−1} + √(1−ρ²) n_t).
        let rho: f64 = 0.95;
        let mut white = Vector6::<f64>::from_fn(|_, _| StandardNormal.sample(&mut rng));
        let mut trajectory = Vec::new();
        let mut covariance = Vec::new();
        for row in &gt {
            let t = row.timestamp.as_secs_f64() - t0;
            let sp = run.sigma_p0 + run.sigma_p_per_s * t;
            let p = Matrix6::from_diagonal(&Vector6::new(
                sp * sp,
                sp * sp,
                (0.5 * sp).powi(2),
                run.sigma_theta.powi(2),
                run.sigma_theta.powi(2),
                (2.0 * run.sigma_theta).powi(2),
            ));
            let n = Vector6::<f64>::from_fn(|_, _| StandardNormal.sample(&mut rng));
            white = rho * white + (1.0 - rho * rho).sqrt() * n;
            let e = p.map(f64::sqrt) * white;
            inj.nees.push(white.norm_squared() / run.covariance_scale);
            let truth = map_from_world * Pose::from_isometry(&row.world_from_body);
            let dp = e.fixed_rows::<3>(0).into_owned();
            let dtheta = e.fixed_rows::<3>(3).into_owned();
            inj.position_errors.push(dp.norm());
            let est = Pose::new(
                truth.rotation * so3::exp(&(-dtheta)),
                truth.translation - dp,
            );
            trajectory.push(TumRow {
                timestamp: row.timestamp,
                world_from_body: est.to_isometry(),
            });
            covariance.push(CovarianceRow {
                timestamp: row.timestamp,
                covariance: p * run.covariance_scale,
            });
        }
        w.write_trajectory(robot, &trajectory).unwrap();
        w.write_covariance(robot, &covariance).unwrap();

        // Detections and associations from the labels.
        let labels = dataset.read_visible_labels(robot).unwrap();
        let mut by_frame: BTreeMap<Nanos, Vec<&VisibleRow>> = BTreeMap::new();
        for l in &labels {
            by_frame.entry(l.timestamp).or_default().push(l);
        }
        let corner_noise = Normal::new(0.0, 0.3).unwrap();
        let mut key_of: BTreeMap<LandmarkId, u32> = BTreeMap::new();
        let mut next_key = 0u32;
        let mut detections = Vec::new();
        let mut associations = Vec::new();
        let used = keys_of.entry(robot.clone()).or_default();
        for row in &gt {
            let t = row.timestamp;
            let mut k = 0u32;
            let mut push = |tag: u32,
                            corners: [Vector2<f64>; 4],
                            target: AssociationTarget,
                            detections: &mut Vec<DetectionRow>,
                            associations: &mut Vec<AssociationRow>| {
                detections.push(DetectionRow {
                    timestamp: t,
                    detection: k,
                    tag_id: TagId(tag),
                    corners,
                    decision_margin: 60.0,
                    hamming: 0,
                });
                associations.push(AssociationRow {
                    timestamp: t,
                    detection: k,
                    landmark_key: target,
                    method: run.method.clone(),
                    score: 1.0,
                });
                k += 1;
            };
            for l in by_frame.get(&t).map(Vec::as_slice).unwrap_or_default() {
                if l.visible_fraction < 0.3 {
                    continue;
                }
                let corners = l.corners.map(|c| {
                    c + Vector2::new(corner_noise.sample(&mut rng), corner_noise.sample(&mut rng))
                });
                let own = |k: u32| {
                    AssociationTarget::Existing(LandmarkKey {
                        robot: robot.clone(),
                        index: k,
                    })
                };
                let target = match key_of.get(&l.landmark).copied() {
                    None => {
                        key_of.insert(l.landmark, next_key);
                        used.push((
                            t,
                            l.landmark,
                            LandmarkKey {
                                robot: robot.clone(),
                                index: next_key,
                            },
                        ));
                        next_key += 1;
                        AssociationTarget::New(next_key - 1)
                    }
                    Some(key) => {
                        let u: f64 = rng.random();
                        if u < run.p_reject {
                            inj.rejected += 1;
                            AssociationTarget::Reject
                        } else if u < run.p_reject + run.p_wrong && key_of.len() > 1 {
                            inj.wrong += 1;
                            let other = key_of.values().copied().find(|&o| o != key).unwrap();
                            own(other)
                        } else if u < run.p_reject + run.p_wrong + run.p_false_new {
                            inj.false_new += 1;
                            next_key += 1;
                            AssociationTarget::New(next_key - 1)
                        } else {
                            own(key)
                        }
                    }
                };
                inj.true_detections += 1;
                push(
                    l.tag_id.0,
                    corners,
                    target,
                    &mut detections,
                    &mut associations,
                );
            }
            if rng.random::<f64>() < run.p_false_detection {
                inj.false_detections += 1;
                let c = Vector2::new(rng.random_range(50.0..590.0), rng.random_range(50.0..430.0));
                let target = if rng.random::<bool>() {
                    inj.false_rejected += 1;
                    AssociationTarget::Reject
                } else {
                    next_key += 1;
                    AssociationTarget::New(next_key - 1)
                };
                push(
                    rng.random_range(0..30),
                    square(c),
                    target,
                    &mut detections,
                    &mut associations,
                );
            }
        }
        w.write_detections(robot, &detections).unwrap();
        w.write_associations(robot, &associations).unwrap();

        // This robot's landmarks in its team frame, with noise drawn from the variance written.
        let sigma = 0.03;
        let noise = Normal::new(0.0, sigma).unwrap();
        for (id, key) in &key_of {
            let tag = &truth_tags[id];
            let error = Vector3::from_fn(|_, _| noise.sample(&mut rng));
            inj.landmark_errors.push(error.norm());
            let p = map_from_world.transform_point(&tag.world_from_tag.translation.vector) + error;
            map_rows.push(MapLandmarkRow {
                landmark_key: LandmarkKey {
                    robot: robot.clone(),
                    index: *key,
                },
                tag_id: tag.tag_id,
                world_from_tag: Isometry3::from_parts(
                    Translation3::from(p),
                    map_from_world.rotation * tag.world_from_tag.rotation,
                ),
                position_variance: Vector3::repeat(sigma * sigma),
            });
        }
    }
    map_rows.sort_by(|a, b| a.landmark_key.cmp(&b.landmark_key));
    w.write_map_landmarks(&map_rows).unwrap();

    // Merges with the pairs of tags both robots had keys for; the first two pairs swapped.
    let merges: Vec<MergeRecord> = merge_times
        .iter()
        .map(|(t, r)| {
            let a: Vec<_> = keys_of[&robots[0]].iter().filter(|k| k.0 <= *t).collect();
            let b: Vec<_> = keys_of[r].iter().filter(|k| k.0 <= *t).collect();
            let mut matched: Vec<[LandmarkKey; 2]> = a
                .iter()
                .filter_map(|ka| {
                    b.iter()
                        .find(|kb| kb.1 == ka.1)
                        .map(|kb| [ka.2.clone(), kb.2.clone()])
                })
                .collect();
            if matched.len() >= 2 {
                let first_b = matched[0][1].clone();
                matched[0][1] = matched[1][1].clone();
                matched[1][1] = first_b;
            }
            MergeRecord {
                timestamp: *t,
                robots: [robots[0].clone(), r.clone()],
                bytes: 24 * matched.len() as u64,
                matched,
                a_from_b: Isometry3::identity(),
                received: vec![],
                revoked: false,
            }
        })
        .collect();
    w.write_merges(&merges).unwrap();

    // One summary per robot pair per comm slot, growing with the map; delivered as the link.
    let comm: Vec<CommRecord> = links
        .iter()
        .map(|l| CommRecord {
            timestamp: l.timestamp,
            from: l.from.clone(),
            to: l.to.clone(),
            bytes: (40 + l.timestamp.0 / 1_000_000_000 * 4).min(192)
                + 8 * robots.iter().position(|r| r == &l.from).unwrap_or(0) as u64,
            kind: if (l.timestamp.0 / 1_000_000_000) % 5 == 0 {
                "landmarks".into()
            } else {
                "summary".into()
            },
            delivered: l.delivered,
        })
        .collect();
    w.write_comm(&comm).unwrap();
    w.write_timing(&Timing::default()).unwrap();
    let mut config = serde_json::Map::new();
    config.insert("fixture".into(), "fake results from truth + noise".into());
    config.insert("method".into(), run.method.clone().into());
    let results = w
        .finish(&ResultsManifest {
            dataset: dataset.manifest().scenario.clone(),
            config,
        })
        .unwrap();
    (results, injected)
}
