//! [`evaluate`]: every metric of one RESULTS/ against its DATASET/.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Matrix3, Vector3};
use nekton_dataset::{DatasetDir, LandmarkId, LandmarkKey, Nanos, ResultsDir};
use nekton_geom::Pose;

use crate::align::{Alignment, umeyama};
use crate::assignment::ospa;
use crate::consistency::{NeesSummary, nees, pose_error};
use crate::data_association::{
    DaMetrics, LabelledDetection, label_detections, map_keys, score_merges, score_robot,
};
use crate::frames::{
    Transform, pose_at, resample, team_frames, trajectory_from_rows, world_from_map,
};
use crate::metrics::*;
use crate::{
    AssociateOptions, Delta, ErrorStats, EvalError, RpeOptions, Trajectory, associate, ate, rpe,
};

/// OSPA cut-off, metres (DESIGN.md).
pub const OSPA_C_M: f64 = 1.0;
/// OSPA order (DESIGN.md).
pub const OSPA_P: f64 = 2.0;
/// Largest time difference at which a covariance row is paired with a true pose.
const COVARIANCE_TIME_TOL: Nanos = Nanos(10_000_000);

/// Longest gap in a recorded ground truth across which a pose is interpolated.
const RECORDED_TRUTH_GAP: Nanos = Nanos(100_000_000);

/// The pose error's planar components, `[δx, δy, δψ]` of `[δp, δθ]`.
const PLANAR_POSE: [usize; 3] = [0, 1, 5];

/// Every landmark's true position: a tag's centre, or a recorded dataset's point.
pub(crate) fn true_landmark_positions(
    dataset: &DatasetDir,
) -> Result<Vec<(LandmarkId, Vector3<f64>)>, EvalError> {
    Ok(if dataset.is_recorded() {
        dataset
            .read_point_landmarks()?
            .into_iter()
            .map(|l| (l.landmark, l.position))
            .collect()
    } else {
        dataset
            .read_landmarks()?
            .into_iter()
            .map(|l| (l.landmark, l.world_from_tag.translation.vector))
            .collect()
    })
}

/// A recorded robot's true pose where its estimate starts, at its first odometry sample (the
/// estimator's map frame is its pose then).
fn recorded_start(dataset: &DatasetDir, robot: &str) -> Result<Pose, EvalError> {
    let odometry = dataset.read_odometry(robot)?;
    let t0 = odometry
        .first()
        .map(|o| o.timestamp)
        .ok_or_else(|| EvalError::Robot {
            robot: robot.to_owned(),
            message: "odom0/data.csv has no rows".into(),
        })?;
    let rows = dataset.read_groundtruth_tum(robot)?;
    // Interpolated, else the nearest pose within the gap (a start just before the truth's).
    let nearest: BTreeMap<Nanos, Pose> = rows
        .iter()
        .map(|r| (r.timestamp, Pose::from_isometry(&r.world_from_body)))
        .collect();
    resample(&rows, &[t0], RECORDED_TRUTH_GAP)
        .first()
        .map(|r| Pose::from_isometry(&r.world_from_body))
        .or_else(|| pose_at(&nearest, t0, RECORDED_TRUTH_GAP))
        .ok_or_else(|| EvalError::Robot {
            robot: robot.to_owned(),
            message: format!(
                "groundtruth/trajectory.tum has no poses within 0.1 s on either side of the first \
                 odometry sample ({} s)",
                t0.as_secs_f64()
            ),
        })
}

/// A recorded robot's landmark readings labelled by their subject (the truth), with their
/// associations; and the landmarks it read.
fn label_readings(
    dataset: &DatasetDir,
    results: &ResultsDir,
    robot: &str,
    warnings: &mut Vec<String>,
) -> Result<(Vec<LabelledDetection>, BTreeSet<LandmarkId>), EvalError> {
    use nekton_dataset::{AssociationTarget, Subject};
    let associations: BTreeMap<(Nanos, u32), _> = results
        .read_associations(robot)?
        .into_iter()
        .map(|a| ((a.timestamp, a.detection), a))
        .collect();
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    let mut index: (Nanos, u32) = (Nanos(u64::MAX), 0);
    let mut unassociated = 0;
    for row in dataset.read_range_bearing(robot)? {
        index = if index.0 == row.timestamp {
            (row.timestamp, index.1 + 1)
        } else {
            (row.timestamp, 0)
        };
        let Subject::Landmark(id) = row.subject else {
            continue;
        };
        let a = associations.get(&index);
        if a.is_none() {
            unassociated += 1;
        }
        seen.insert(id);
        let (key, is_new) = match a.map(|a| &a.landmark_key) {
            Some(AssociationTarget::Existing(k)) => (Some(k.clone()), false),
            Some(AssociationTarget::New(k)) => (
                Some(LandmarkKey {
                    robot: robot.to_owned(),
                    index: *k,
                }),
                true,
            ),
            _ => (None, false),
        };
        out.push(LabelledDetection {
            robot: robot.to_owned(),
            timestamp: row.timestamp,
            detection: index.1,
            label: Some(id),
            whole: true,
            key,
            is_new,
            has_association: a.is_some(),
            method: a.map(|a| a.method.clone()).unwrap_or_default(),
        });
    }
    if unassociated > 0 {
        warnings.push(format!(
            "{robot}: {unassociated} landmark readings of rb0/data.csv have no row in associations.csv (outside the odometry: not used), counted as rejects"
        ));
    }
    Ok((out, seen))
}

/// Per robot, what the later (joint) steps need.
struct RobotWork {
    truth_world: Trajectory,
    estimate: Trajectory,
    truth_map: Trajectory,
}

/// Computes every metric of `results` against `dataset` (see the crate doc for definitions).
///
/// Robots the manifest's `config.incomplete` names (a node that did not finish) are left out,
/// with a warning. Errors: results of another dataset (manifest), another dataset robot without
/// results, any file
/// that does not read (the reader's `<file>:<line>:<column>: …` passes through), an estimate
/// with no timestamp in common with its ground truth.
pub fn evaluate(dataset: &DatasetDir, results: &ResultsDir) -> Result<Metrics, EvalError> {
    results.check_matches(dataset)?;
    let mut warnings = Vec::new();
    let robots = evaluated_robots(dataset, results, &mut warnings)?;
    let merges = results.read_merges()?;
    let frame_of = team_frames(&robots, &merges);
    let world_from_start = starts(dataset, &robots)?;
    let world_from_map_of = |robot: &str| -> Pose {
        let frame = frame_of.get(robot).map_or(robot, String::as_str);
        world_from_start
            .get(frame)
            .map_or_else(Pose::identity, world_from_map)
    };

    // Data association first: the key mapping is shared by every robot and by the map.
    let (all_detections, labels_seen) =
        labelled_detections(dataset, results, &robots, &mut warnings)?;
    let key_map = map_keys(&all_detections);

    let comm = results.read_comm()?;
    let mut robot_metrics = BTreeMap::new();
    let mut series = BTreeMap::new();
    let mut work = BTreeMap::new();
    let mut t_min = f64::INFINITY;
    let mut t_max = f64::NEG_INFINITY;
    for robot in &robots {
        let frame = frame_of
            .get(robot)
            .cloned()
            .unwrap_or_else(|| robot.clone());
        let r = evaluate_robot(
            (dataset, results),
            robot,
            (&world_from_map_of(robot), frame),
            (&all_detections, &key_map),
            &comm,
            &mut warnings,
        )?;
        if let Some((a, b)) = r.span {
            t_min = t_min.min(a);
            t_max = t_max.max(b);
        }
        robot_metrics.insert(robot.clone(), r.metrics);
        series.insert(robot.clone(), r.series);
        work.insert(robot.clone(), r.work);
    }

    let joint = joint_metrics(&robots, &work, &all_detections, &key_map, &mut warnings)?;
    let map = map_metrics(
        dataset,
        results,
        &key_map,
        &labels_seen,
        &world_from_map_of,
        &mut warnings,
    )?;
    let duration_s = if t_max > t_min { t_max - t_min } else { 0.0 };
    Ok(Metrics {
        format: METRICS_FORMAT.into(),
        version: METRICS_VERSION,
        dataset: dataset.manifest().scenario.clone(),
        results: results.root().display().to_string(),
        config: results.manifest().config.clone(),
        robots: robot_metrics,
        joint,
        map,
        merges: score_merges(&merges, &all_detections, &key_map),
        comm: comm_metrics(&comm, duration_s),
        series,
        warnings,
    })
}

/// The dataset's robots that these results evaluate: each must have results, and those the
/// manifest's `config.incomplete` names (a node that did not finish: `nekton run --transport
/// zenoh`) are left out with a warning, as are results of robots the dataset lacks.
fn evaluated_robots(
    dataset: &DatasetDir,
    results: &ResultsDir,
    warnings: &mut Vec<String>,
) -> Result<Vec<String>, EvalError> {
    let incomplete: BTreeMap<String, String> = results
        .manifest()
        .config
        .get("incomplete")
        .and_then(|v| v.as_object())
        .map(|m| {
            m.iter()
                .map(|(r, why)| (r.clone(), why.as_str().unwrap_or_default().to_owned()))
                .collect()
        })
        .unwrap_or_default();
    for (robot, why) in &incomplete {
        warnings.push(format!(
            "{robot}: incomplete in these results ({why}): not evaluated"
        ));
    }
    let robots: Vec<String> = dataset
        .robots()
        .iter()
        .filter(|r| !incomplete.contains_key(*r))
        .cloned()
        .collect();
    for robot in &robots {
        if !results.robots().contains(robot) {
            return Err(EvalError::MissingRobot {
                results: results.root().to_path_buf(),
                robot: robot.clone(),
                have: results.robots().to_vec(),
            });
        }
    }
    for extra in results.robots().iter().filter(|r| !robots.contains(r)) {
        warnings.push(format!(
            "results have robot {extra:?}, which the dataset does not: ignored"
        ));
    }
    Ok(robots)
}

/// Each robot's first true pose `T_W_B0` (a recording's from its first truth at or after its
/// first odometry sample).
fn starts(dataset: &DatasetDir, robots: &[String]) -> Result<BTreeMap<String, Pose>, EvalError> {
    let mut world_from_start: BTreeMap<String, Pose> = BTreeMap::new();
    let recorded = dataset.is_recorded();
    for robot in robots {
        let start = if recorded {
            recorded_start(dataset, robot)?
        } else {
            let gt = dataset.read_groundtruth(robot)?;
            let first = gt.first().ok_or_else(|| EvalError::Robot {
                robot: robot.clone(),
                message: "groundtruth/data.csv has no rows".into(),
            })?;
            Pose::from_isometry(&first.world_from_body)
        };
        world_from_start.insert(robot.clone(), start);
    }
    Ok(world_from_start)
}

/// Every robot's detections labelled with the tag they saw and the association decided for
/// them, and the tags the team could have mapped (seen whole in some frame, or read by a
/// recording's sensor).
fn labelled_detections(
    dataset: &DatasetDir,
    results: &ResultsDir,
    robots: &[String],
    warnings: &mut Vec<String>,
) -> Result<(Vec<LabelledDetection>, BTreeSet<LandmarkId>), EvalError> {
    let recorded = dataset.is_recorded();
    let mut all_detections: Vec<LabelledDetection> = Vec::new();
    let mut labels_seen: BTreeSet<LandmarkId> = BTreeSet::new();
    for robot in robots.iter().filter(|_| recorded) {
        let (labelled, seen) = label_readings(dataset, results, robot, warnings)?;
        labels_seen.extend(seen);
        all_detections.extend(labelled);
    }
    for robot in robots.iter().filter(|_| !recorded) {
        let labels = dataset.read_visible_labels(robot)?;
        // The tags the team could have mapped: seen whole at least once (a tag only ever cut by
        // the image edge gives no corners to map it from).
        labels_seen.extend(
            labels
                .iter()
                .filter(|l| l.is_whole_in_image())
                .map(|l| l.landmark),
        );
        let detections = results.read_detections(robot)?;
        let associations = results.read_associations(robot)?;
        let image = dataset.read_camera_sensor(robot)?.resolution;
        let (labelled, orphans) = label_detections(
            robot,
            (image[0], image[1]),
            &labels,
            &detections,
            &associations,
        );
        if orphans > 0 {
            warnings.push(format!(
                "{robot}: {orphans} rows of associations.csv name no detection of detections.csv: ignored"
            ));
        }
        let unassociated = labelled.iter().filter(|d| !d.has_association).count();
        if unassociated > 0 {
            warnings.push(format!(
                "{robot}: {unassociated} detections have no row in associations.csv: counted as rejects"
            ));
        }
        all_detections.extend(labelled);
    }
    Ok((all_detections, labels_seen))
}

/// One robot's metrics, series and trajectories for the joint metrics, and its truth's time
/// span.
struct RobotEvaluation {
    metrics: RobotMetrics,
    series: RobotSeries,
    work: RobotWork,
    span: Option<(f64, f64)>,
}

/// Evaluates `robot`: its trajectory against the truth in its team's frame `frame_of`
/// (`w_m` = `T_W_M` of that frame), its pose NEES, its data association against `key_map`,
/// and its bytes sent.
fn evaluate_robot(
    (dataset, results): (&DatasetDir, &ResultsDir),
    robot: &String,
    (w_m, frame_of): (&Pose, String),
    (all_detections, key_map): (
        &[LabelledDetection],
        &BTreeMap<LandmarkKey, Option<LandmarkId>>,
    ),
    comm: &[nekton_dataset::CommRecord],
    warnings: &mut Vec<String>,
) -> Result<RobotEvaluation, EvalError> {
    let recorded = dataset.is_recorded();
    let w_m = *w_m;
    let m_w = w_m.inverse();
    let est_rows = results.read_trajectory(robot)?;
    let gt_rows = if recorded {
        let times: Vec<Nanos> = est_rows.iter().map(|r| r.timestamp).collect();
        resample(
            &dataset.read_groundtruth_tum(robot)?,
            &times,
            RECORDED_TRUTH_GAP,
        )
    } else {
        dataset.read_groundtruth_tum(robot)?
    };
    let truth_world = trajectory_from_rows(&gt_rows)?;
    let span = truth_world
        .stamps()
        .first()
        .zip(truth_world.stamps().last())
        .map(|(a, b)| (*a, *b));
    let estimate = trajectory_from_rows(&est_rows)?;
    let pairs = associate(&truth_world, &estimate, &AssociateOptions::default()).map_err(|e| {
        EvalError::Robot {
            robot: robot.clone(),
            message: format!("trajectory.tum against groundtruth/trajectory.tum: {e}"),
        }
    })?;
    let truth_map = pairs.reference.map_poses(|p| m_w * *p);
    let known = ate(&truth_map, &pairs.estimate, Alignment::None)?;
    if nearly_straight(&pairs.reference.positions()) {
        warnings.push(format!(
                "{robot}: the path is nearly a straight line, so the SE(3) fit's rotation about it is \
                 poorly determined (the aligned ATE is still the smallest error over all rigid fits)"
            ));
    }
    let aligned = match ate(&pairs.reference, &pairs.estimate, Alignment::Se3) {
        Ok(a) => Some(a),
        Err(e) => {
            warnings.push(format!("{robot}: no SE(3)-aligned ATE: {e}"));
            None
        }
    };
    // Sim(3) too (evo's `-as`): a scale error of the estimate shows as the gap to SE(3).
    let aligned_sim3 = ate(&pairs.reference, &pairs.estimate, Alignment::Sim3).ok();
    let rpe_over = |metres: f64| {
        let options = RpeOptions {
            delta: Delta::Metres(metres),
            ..RpeOptions::default()
        };
        rpe(&pairs.reference, &pairs.estimate, &options)
            .ok()
            .map(|r| r.stats)
    };

    let (nees_t, nees_v, skipped) = pose_nees(
        results,
        robot,
        (&est_rows, &gt_rows),
        &m_w,
        recorded,
        warnings,
    )?;

    let mine: Vec<LabelledDetection> = all_detections
        .iter()
        .filter(|d| &d.robot == robot)
        .cloned()
        .collect();
    let (da, da_errors) = score_robot(&mine, key_map);

    let mut cumulative = 0;
    let (comm_t_s, comm_cumulative_bytes) = comm
        .iter()
        .filter(|c| &c.from == robot)
        .map(|c| {
            cumulative += c.bytes;
            (c.timestamp.as_secs_f64(), cumulative)
        })
        .unzip();

    let series = RobotSeries {
        t_s: pairs.estimate.stamps().to_vec(),
        ate_known_start_m: known.errors.clone(),
        ate_se3_m: aligned
            .as_ref()
            .map(|a| a.errors.clone())
            .unwrap_or_default(),
        nees_t_s: nees_t,
        nees: nees_v.clone(),
        da_errors,
        comm_t_s,
        comm_cumulative_bytes,
    };
    let metrics = RobotMetrics {
        frame_of,
        world_from_map: Transform::from_pose(&w_m),
        estimated_poses: estimate.len(),
        matched_poses: pairs.len(),
        path_length_m: pairs.reference.path_length(),
        ate_se3: aligned.map(|a| aligned_ate(a.stats, &a.alignment)),
        ate_sim3: aligned_sim3.map(|a| AlignedSim3Ate {
            alignment: "sim3".into(),
            scale: a.alignment.scale,
            stats: a.stats,
        }),
        ate_known_start: known.stats,
        rpe_1m: rpe_over(1.0),
        rpe_5m: rpe_over(5.0),
        pose_nees: NeesSummary::from_values(&nees_v, if recorded { 3 } else { 6 }),
        nees_skipped_frames: skipped,
        data_association: da,
    };
    let work = RobotWork {
        truth_world: pairs.reference,
        estimate: pairs.estimate,
        truth_map,
    };
    Ok(RobotEvaluation {
        metrics,
        series,
        work,
        span,
    })
}

/// Pose NEES of `robot` at every covariance.csv row, in the known-start frame (`m_w` =
/// `T_M_W`): times, values, and rows skipped (no pose at that time, or a covariance not
/// positive definite; a warning). Planar (x, y, yaw) for a recording.
fn pose_nees(
    results: &ResultsDir,
    robot: &str,
    (est_rows, gt_rows): (&[nekton_dataset::TumRow], &[nekton_dataset::TumRow]),
    m_w: &Pose,
    recorded: bool,
    warnings: &mut Vec<String>,
) -> Result<(Vec<f64>, Vec<f64>, usize), EvalError> {
    let est_by_t: BTreeMap<Nanos, Pose> = est_rows
        .iter()
        .map(|r| (r.timestamp, Pose::from_isometry(&r.world_from_body)))
        .collect();
    let truth_by_t: BTreeMap<Nanos, Pose> = gt_rows
        .iter()
        .map(|r| (r.timestamp, *m_w * Pose::from_isometry(&r.world_from_body)))
        .collect();
    let mut nees_t = Vec::new();
    let mut nees_v = Vec::new();
    let mut skipped = 0;
    for row in results.read_covariance(robot)? {
        let value = est_by_t.get(&row.timestamp).and_then(|est| {
            let truth = pose_at(&truth_by_t, row.timestamp, COVARIANCE_TIME_TOL)?;
            let e = pose_error(&truth, est);
            if recorded {
                // Planar: x, y and yaw.
                let i = PLANAR_POSE;
                let e3 = Vector3::from_fn(|r, _| e[i[r]]);
                let c3 = Matrix3::from_fn(|r, c| row.covariance[(i[r], i[c])]);
                nees(&e3, &c3)
            } else {
                nees(&e, &row.covariance)
            }
        });
        match value {
            Some(v) => {
                nees_t.push(row.timestamp.as_secs_f64());
                nees_v.push(v);
            }
            None => skipped += 1,
        }
    }
    if skipped > 0 {
        warnings.push(format!(
                "{robot}: {skipped} covariance rows skipped (no pose at that time, or not positive definite)"
            ));
    }

    Ok((nees_t, nees_v, skipped))
}

/// Whether the positions' spread across their main direction is under 1 % of the spread along
/// it (standard deviations).
fn nearly_straight(points: &[Vector3<f64>]) -> bool {
    if points.len() < 3 {
        return true;
    }
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let cov = points
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<Matrix3<f64>>()
        / n;
    let mut ev: Vec<f64> = cov.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    ev[1].max(0.0).sqrt() < 0.01 * ev[0].max(0.0).sqrt()
}

fn aligned_ate(stats: ErrorStats, alignment: &crate::Sim3) -> AlignedAte {
    let pose = Pose::new(
        nalgebra::UnitQuaternion::from_rotation_matrix(&alignment.rotation),
        alignment.translation,
    );
    AlignedAte {
        alignment: "se3".into(),
        stats,
        world_from_estimate: Transform::from_pose(&pose),
    }
}

fn joint_metrics(
    robots: &[String],
    work: &BTreeMap<String, RobotWork>,
    detections: &[LabelledDetection],
    key_map: &BTreeMap<LandmarkKey, Option<LandmarkId>>,
    warnings: &mut Vec<String>,
) -> Result<JointMetrics, EvalError> {
    let mut truth = Vec::new();
    let mut est = Vec::new();
    let mut known = Vec::new();
    for w in work.values() {
        truth.extend(w.truth_world.positions());
        est.extend(w.estimate.positions());
        known.extend(
            w.truth_map
                .positions()
                .iter()
                .zip(w.estimate.positions())
                .map(|(t, e)| (t - e).norm()),
        );
    }
    let ate_se3 = match umeyama(&est, &truth, false) {
        Ok(fit) => {
            let errors: Vec<f64> = est
                .iter()
                .zip(&truth)
                .map(|(e, t)| (fit.transform_point(e) - t).norm())
                .collect();
            Some(aligned_ate(ErrorStats::from_errors(&errors)?, &fit))
        }
        Err(e) => {
            warnings.push(format!("joint: no SE(3)-aligned ATE: {e}"));
            None
        }
    };
    // Every robot scored against what it knew, then the counts summed.
    let mut da = DaMetrics::default();
    for robot in robots {
        let mine: Vec<LabelledDetection> = detections
            .iter()
            .filter(|d| &d.robot == robot)
            .cloned()
            .collect();
        for m in score_robot(&mine, key_map).0.values() {
            da.add_counts(m);
        }
    }
    da.finish();
    Ok(JointMetrics {
        robots: robots.to_vec(),
        ate_se3,
        ate_known_start: ErrorStats::from_errors(&known)?,
        data_association: da,
    })
}

fn map_metrics(
    dataset: &DatasetDir,
    results: &ResultsDir,
    key_map: &BTreeMap<LandmarkKey, Option<LandmarkId>>,
    observed: &BTreeSet<LandmarkId>,
    world_from_map_of: &dyn Fn(&str) -> Pose,
    warnings: &mut Vec<String>,
) -> Result<MapMetrics, EvalError> {
    let recorded = dataset.is_recorded();
    let truth: BTreeMap<LandmarkId, Vector3<f64>> =
        true_landmark_positions(dataset)?.into_iter().collect();
    let map = results.read_map_landmarks()?;
    let mut est_matched = Vec::new();
    let mut truth_matched = Vec::new();
    let mut known_errors = Vec::new();
    let mut nees_values = Vec::new();
    let mut nees_skipped = 0;
    let mut per_tag: BTreeMap<LandmarkId, usize> = BTreeMap::new();
    let mut all_known_start_world = Vec::new();
    for row in &map {
        let w_m = world_from_map_of(&row.landmark_key.robot);
        let p_est = row.world_from_tag.translation.vector;
        let p_world = w_m.transform_point(&p_est);
        all_known_start_world.push(p_world);
        let Some(id) = key_map.get(&row.landmark_key).copied().flatten() else {
            continue;
        };
        let Some(p_true_w) = truth.get(&id) else {
            continue;
        };
        *per_tag.entry(id).or_default() += 1;
        let p_true_m = w_m.inverse().transform_point(p_true_w);
        let e = p_true_m - p_est;
        known_errors.push(e.norm());
        // The fit starts from the known-start world position, so that rows in different
        // robots' frames (robots alone, or teams that never merged) form one map; for rows in
        // one frame this is a rigid motion of all of them, which the fit absorbs.
        est_matched.push(p_world);
        truth_matched.push(*p_true_w);
        let value = if recorded {
            // Points in the robots' plane: x and y.
            let v = &row.position_variance;
            nees(
                &nalgebra::Vector2::new(e.x, e.y),
                &nalgebra::Matrix2::new(v.x, 0.0, 0.0, v.y),
            )
        } else {
            nees(&e, &Matrix3::from_diagonal(&row.position_variance))
        };
        match value {
            Some(v) => nees_values.push(v),
            None => nees_skipped += 1,
        }
    }
    if nees_skipped > 0 {
        warnings.push(format!(
            "map: {nees_skipped} landmarks without a positive variance left out of the landmark NEES"
        ));
    }
    let fit = if est_matched.len() >= 3 {
        match umeyama(&est_matched, &truth_matched, false) {
            Ok(f) => Some(f),
            Err(e) => {
                warnings.push(format!("map: no SE(3) fit of the landmarks: {e}"));
                None
            }
        }
    } else {
        warnings.push(format!(
            "map: {} matched landmarks, too few for an SE(3) fit (3 needed)",
            est_matched.len()
        ));
        None
    };
    let rmse = |errors: &[f64]| {
        (!errors.is_empty())
            .then(|| (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt())
    };
    let rmse_se3_m = fit.as_ref().and_then(|f| {
        let errors: Vec<f64> = est_matched
            .iter()
            .zip(&truth_matched)
            .map(|(e, t)| (f.transform_point(e) - t).norm())
            .collect();
        rmse(&errors)
    });
    let true_positions: Vec<Vector3<f64>> = observed
        .iter()
        .filter_map(|id| truth.get(id).copied())
        .collect();
    let (frame, estimated_positions): (&str, Vec<Vector3<f64>>) = match &fit {
        Some(f) => (
            "se3",
            all_known_start_world
                .iter()
                .map(|p| f.transform_point(p))
                .collect(),
        ),
        None => ("known_start", all_known_start_world),
    };
    let o = ospa(&estimated_positions, &true_positions, OSPA_C_M, OSPA_P);
    Ok(MapMetrics {
        landmarks: map.len(),
        matched: est_matched.len(),
        duplicated_tags: per_tag.values().filter(|&&n| n > 1).count(),
        observed_tags: observed.len(),
        rmse_se3_m,
        world_from_map_se3: fit.map(|f| {
            Transform::from_pose(&Pose::new(
                nalgebra::UnitQuaternion::from_rotation_matrix(&f.rotation),
                f.translation,
            ))
        }),
        rmse_known_start_m: rmse(&known_errors),
        ospa: OspaMetrics {
            c_m: OSPA_C_M,
            p: OSPA_P,
            frame: frame.into(),
            estimated: estimated_positions.len(),
            truth: true_positions.len(),
            distance_m: o.distance,
            localisation_m: o.localisation,
            cardinality_m: o.cardinality,
        },
        landmark_nees: NeesSummary::from_values(&nees_values, if recorded { 2 } else { 3 }),
    })
}

fn comm_metrics(comm: &[nekton_dataset::CommRecord], duration_s: f64) -> CommMetrics {
    let per_s = |bytes: u64| {
        if duration_s > 0.0 {
            bytes as f64 / duration_s
        } else {
            0.0
        }
    };
    let mut m = CommMetrics {
        duration_s,
        ..CommMetrics::default()
    };
    for c in comm {
        m.messages += 1;
        m.bytes_sent += c.bytes;
        *m.bytes_per_kind.entry(c.kind.clone()).or_default() += c.bytes;
        let r = m.per_robot.entry(c.from.clone()).or_default();
        r.messages += 1;
        r.bytes_sent += c.bytes;
        *r.bytes_per_kind.entry(c.kind.clone()).or_default() += c.bytes;
        if c.delivered {
            m.delivered += 1;
            m.bytes_delivered += c.bytes;
            r.bytes_delivered += c.bytes;
        }
    }
    m.bytes_per_second = per_s(m.bytes_sent);
    for r in m.per_robot.values_mut() {
        r.bytes_per_second = per_s(r.bytes_sent);
    }
    m
}
