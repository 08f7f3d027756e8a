//! Logging a scene and its runs to a rerun recording (the entity layout is in the crate doc).

use std::collections::{BTreeMap, BTreeSet};

use anyhow::Context as _;
use nalgebra::{Matrix2, Matrix3, UnitQuaternion, Vector2, Vector3};
use nekton_dataset::{AssociationTarget, LandmarkKey, MapLandmarkRow, Nanos, PredictionRow};
use nekton_geom::Pose;
use nekton_pipeline::Observer;
use re_sdk::{EntityPath, EntityPathPart, RecordingStream};
use re_sdk_types::archetypes::{
    Arrows3D, Ellipsoids3D, EncodedImage, LineStrips2D, LineStrips3D, Pinhole, Points3D, Scalars,
    TextLog, Transform3D, ViewCoordinates,
};
use re_sdk_types::components::{Color, TextLogLevel};
use re_sdk_types::datatypes::{Quaternion, Rgba32};

use crate::ViewOptions;
use crate::geometry::{MapTag, PoseEstimate, gate_outline, pose_nees, predict_corners};
use crate::load::{RobotRun, RobotTruth, Run, Scene};

/// The one timeline: the dataset's clock (nanoseconds, as a duration from its zero).
pub const TIMELINE: &str = "time";

/// Robot colours (matplotlib's tab10, which the report's plots use too).
const PALETTE: [(u8, u8, u8); 8] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
];
const TRUTH: Color = Color(Rgba32::from_rgb(160, 160, 160));
const MATCHED: Color = Color(Rgba32::from_rgb(0, 200, 0));
const NEW: Color = Color(Rgba32::from_rgb(0, 190, 255));
const REJECTED: Color = Color(Rgba32::from_rgb(255, 40, 40));
const PREDICTED: Color = Color(Rgba32::from_rgb(255, 220, 0));
const FUSED: Color = Color(Rgba32::from_rgb(255, 0, 255));

/// What was logged, counted as it was logged.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Logged {
    pub(crate) frames: usize,
    pub(crate) images: usize,
    pub(crate) detections: usize,
    pub(crate) predictions: usize,
    pub(crate) merges: usize,
    /// Distance of each predicted corner from its detected corner, px.
    pub(crate) corner_errors_px: Vec<f64>,
    /// Runs with a robot whose predictions are re-projections of the final map (its RESULTS
    /// has no `predictions.csv`).
    pub(crate) reprojected_runs: BTreeSet<String>,
}

/// An entity path from unescaped parts (run names may hold any character).
pub(crate) fn path<S: AsRef<str>>(parts: &[S]) -> EntityPath {
    EntityPath::new(
        parts
            .iter()
            .map(|p| EntityPathPart::new(p.as_ref()))
            .collect(),
    )
}

#[allow(clippy::cast_possible_truncation)] // display coordinates: f32 is the viewer's precision
fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

#[allow(clippy::cast_possible_truncation)] // pixels: f32 is the viewer's precision
fn f32x2(v: &Vector2<f64>) -> [f32; 2] {
    [v.x as f32, v.y as f32]
}

#[allow(clippy::cast_possible_truncation)] // display rotations
fn quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32])
}

fn transform(pose: &Pose) -> Transform3D {
    Transform3D::from_translation_rotation(f32x3(&pose.translation), quaternion(&pose.rotation))
}

fn set_time(rec: &RecordingStream, t: Nanos) {
    rec.set_time(TIMELINE, std::time::Duration::from_nanos(t.0));
}

/// The frames of one run: every result frame F (a team's first-named member's map frame)
/// placed in the display frame D, the frame the first robot's results end in, through the
/// truth's map frames (exact where two robots share F, the known starts where they do not).
struct Frames<'a> {
    scene: &'a Scene,
    display_from_world: Pose,
    frame_of: BTreeMap<&'a str, &'a str>,
}

impl<'a> Frames<'a> {
    fn new(scene: &'a Scene, run: &'a Run) -> Self {
        let frame_of: BTreeMap<&str, &str> = run
            .robots
            .iter()
            .map(|r| (r.name.as_str(), r.frame_robot.as_str()))
            .collect();
        let mut frames = Self {
            scene,
            display_from_world: Pose::identity(),
            frame_of,
        };
        if let Some(first) = run.robots.first() {
            frames.display_from_world = frames.world_from_frame(&first.name).inverse();
        }
        frames
    }

    /// `T_W_F` of the frame `robot`'s results (or landmarks) are in.
    fn world_from_frame(&self, robot: &str) -> Pose {
        let frame = self.frame_of.get(robot).copied().unwrap_or(robot);
        self.scene
            .robots
            .iter()
            .find(|r| r.name == frame)
            .map_or_else(Pose::identity, |r| r.world_from_map)
    }

    fn display_from_frame(&self, robot: &str) -> Pose {
        self.display_from_world * self.world_from_frame(robot)
    }
}

fn robot_colour(index: usize) -> Color {
    let (r, g, b) = PALETTE[index % PALETTE.len()];
    Color::from_rgb(r, g, b)
}

/// Logs the scene's and every run's data; `observer` gets `view` progress per frame logged.
pub(crate) fn log_all(
    rec: &RecordingStream,
    scene: &Scene,
    runs: &[Run],
    options: &ViewOptions,
    observer: &dyn Observer,
) -> anyhow::Result<Logged> {
    let mut logged = Logged::default();
    let total: usize = runs.len() * scene.robots.iter().map(|r| r.frames.len()).sum::<usize>();
    let mut done = 0usize;
    for run in runs {
        let frames = Frames::new(scene, run);
        log_static(rec, scene, run, &frames)?;
        for (truth, result) in scene.robots.iter().zip(&run.robots) {
            log_robot(
                rec,
                scene,
                run,
                &frames,
                (truth, result),
                options,
                &mut logged,
                &mut |n| {
                    done += n;
                    #[allow(clippy::cast_precision_loss)] // a fraction for a progress bar
                    observer.progress("view", done as f64 / total.max(1) as f64);
                },
            )?;
        }
        log_comm(rec, run)?;
        logged.merges += log_merges(rec, run, &frames)?;
    }
    observer.done("view");
    Ok(logged)
}

fn map_colour(run: &Run, key: &LandmarkKey) -> Color {
    run.robots
        .iter()
        .position(|r| r.name == key.robot)
        .map_or(TRUTH, robot_colour)
}

/// What holds for the whole run: axes, true tags, the final map with its 3σ ellipsoids, the
/// true and estimated paths, the cameras.
fn log_static(
    rec: &RecordingStream,
    scene: &Scene,
    run: &Run,
    frames: &Frames<'_>,
) -> anyhow::Result<()> {
    let root = run.name.as_str();
    rec.log_static(path(&[root, "world"]), &ViewCoordinates::RIGHT_HAND_Z_UP())?;
    let tags: Vec<[f32; 3]> = scene
        .tags
        .iter()
        .map(|t| {
            f32x3(
                &frames
                    .display_from_world
                    .transform_point(&t.world_from_tag.translation.vector),
            )
        })
        .collect();
    rec.log_static(
        path(&[root, "world", "tags"]),
        &Points3D::new(tags)
            .with_colors([TRUTH])
            .with_radii([0.05_f32])
            .with_labels(scene.tags.iter().map(|t| format!("tag {}", t.tag_id.0))),
    )?;
    let map: Vec<(&MapLandmarkRow, Pose)> = run
        .map
        .iter()
        .map(|row| {
            let d_from_f = frames.display_from_frame(&row.landmark_key.robot);
            (row, d_from_f * Pose::from_isometry(&row.world_from_tag))
        })
        .collect();
    rec.log_static(
        path(&[root, "world", "map"]),
        &Points3D::new(map.iter().map(|(_, p)| f32x3(&p.translation)))
            .with_colors(map.iter().map(|(r, _)| map_colour(run, &r.landmark_key)))
            .with_radii([0.06_f32])
            .with_labels(map.iter().map(|(r, _)| r.landmark_key.to_string())),
    )?;
    #[allow(clippy::cast_possible_truncation)] // display sizes
    let half_sizes: Vec<[f32; 3]> = run
        .map
        .iter()
        .map(|r| {
            let s = r.position_variance.map(|v| 3.0 * v.max(0.0).sqrt());
            [s.x as f32, s.y as f32, s.z as f32]
        })
        .collect();
    rec.log_static(
        path(&[root, "world", "map", "ellipsoids"]),
        &Ellipsoids3D::from_centers_and_half_sizes(
            map.iter().map(|(_, p)| f32x3(&p.translation)),
            half_sizes,
        )
        .with_quaternions(map.iter().map(|(r, _)| {
            // The variances are along the axes of the landmark's frame F.
            quaternion(&frames.display_from_frame(&r.landmark_key.robot).rotation)
        }))
        .with_colors(map.iter().map(|(r, _)| map_colour(run, &r.landmark_key))),
    )?;
    for (index, (truth, result)) in scene.robots.iter().zip(&run.robots).enumerate() {
        let robot = truth.name.as_str();
        let d_from_f = frames.display_from_frame(robot);
        rec.log_static(
            path(&[root, "world", robot, "estimate"]),
            &LineStrips3D::new([result
                .trajectory
                .values()
                .map(|p| f32x3(&(d_from_f * *p).translation))
                .collect::<Vec<_>>()])
            .with_colors([robot_colour(index)])
            .with_labels([format!("{robot} estimate")]),
        )?;
        rec.log_static(
            path(&[root, "world", robot, "truth"]),
            &LineStrips3D::new([truth
                .world_from_body
                .values()
                .map(|p| f32x3(&(frames.display_from_world * *p).translation))
                .collect::<Vec<_>>()])
            .with_colors([TRUTH])
            .with_labels([format!("{robot} truth")]),
        )?;
        let camera = &truth.rig.camera;
        rec.log_static(
            path(&[root, "world", robot, "body", "camera"]),
            &transform(&truth.rig.body_from_camera),
        )?;
        #[allow(clippy::cast_possible_truncation, clippy::cast_precision_loss)] // intrinsics
        let pinhole = Pinhole::from_focal_length_and_resolution(
            [camera.fx as f32, camera.fy as f32],
            [camera.width as f32, camera.height as f32],
        )
        .with_principal_point([camera.cx as f32, camera.cy as f32]);
        rec.log_static(path(&[root, "world", robot, "body", "camera"]), &pinhole)?;
    }
    Ok(())
}

fn quad(corners: &[Vector2<f64>; 4]) -> Vec<[f32; 2]> {
    let mut strip: Vec<[f32; 2]> = corners.iter().map(f32x2).collect();
    strip.push(f32x2(&corners[0]));
    strip
}

/// What a detection of `robot` needs to predict a map landmark: the landmark in the frame of
/// `robot`'s results.
fn map_tag(frames: &Frames<'_>, robot: &str, row: &MapLandmarkRow) -> MapTag {
    let r_from_owner =
        frames.world_from_frame(robot).inverse() * frames.world_from_frame(&row.landmark_key.robot);
    let rot: Matrix3<f64> = r_from_owner.rotation_matrix();
    MapTag {
        frame_from_tag: r_from_owner * Pose::from_isometry(&row.world_from_tag),
        position_covariance: rot * Matrix3::from_diagonal(&row.position_variance) * rot.transpose(),
    }
}

/// One robot's frames: pose, truth, image, detections and predictions, NEES.
#[allow(clippy::too_many_arguments)] // the run's context, grouped where it belongs together
fn log_robot(
    rec: &RecordingStream,
    scene: &Scene,
    run: &Run,
    frames: &Frames<'_>,
    (truth, result): (&RobotTruth, &RobotRun),
    options: &ViewOptions,
    logged: &mut Logged,
    progress: &mut dyn FnMut(usize),
) -> anyhow::Result<()> {
    let root = run.name.as_str();
    let robot = truth.name.as_str();
    let d_from_f = frames.display_from_frame(robot);
    let f_from_w = frames.world_from_frame(robot).inverse();
    // The overlays live under the image, so a 2-D view of the image shows them on it.
    let camera_path = |leaf: &str| match leaf {
        "image" => path(&[root, "world", robot, "body", "camera", "image"]),
        _ => path(&[root, "world", robot, "body", "camera", "image", leaf]),
    };
    let no_detections = Vec::new();
    let map: BTreeMap<&LandmarkKey, &MapLandmarkRow> =
        run.map.iter().map(|r| (&r.landmark_key, r)).collect();
    for (i, frame) in truth.frames.iter().enumerate() {
        let t = frame.timestamp;
        let Some(estimate) = result.trajectory.get(&t) else {
            // Frames the filters never reached (a time budget) have no results.
            progress(1);
            continue;
        };
        set_time(rec, t);
        logged.frames += 1;
        rec.log(
            path(&[root, "world", robot, "body"]),
            &transform(&(d_from_f * *estimate)),
        )?;
        if let Some(world_from_body) = truth.world_from_body.get(&t) {
            let p = frames.display_from_world * *world_from_body;
            rec.log(
                path(&[root, "world", robot, "truth", "position"]),
                &Points3D::new([f32x3(&p.translation)])
                    .with_colors([TRUTH])
                    .with_radii([0.08_f32]),
            )?;
        }
        if options.image_every > 0
            && i % options.image_every == 0
            && let Some(image) = &frame.image
        {
            let encoded = EncodedImage::from_file(image)
                .with_context(|| format!("reading {}", image.display()))?;
            rec.log(camera_path("image"), &encoded)?;
            logged.images += 1;
        }
        let covariance = result.covariance.get(&t).copied();
        let detections = result.detections.get(&t).unwrap_or(&no_detections);
        // The associator's own predictions of this frame, where the run kept them.
        let live: Option<&[PredictionRow]> = result
            .predictions
            .as_ref()
            .map(|p| p.get(&t).map_or(&[][..], Vec::as_slice));
        let mut accepted: Vec<(Vec<[f32; 2]>, String, Color)> = Vec::new();
        let mut rejected: Vec<(Vec<[f32; 2]>, String)> = Vec::new();
        let mut predicted: Vec<(Vec<[f32; 2]>, String)> = Vec::new();
        let mut gates: Vec<Vec<[f32; 2]>> = Vec::new();
        for d in detections {
            let strip = quad(&d.corners);
            let target = result
                .associations
                .get(&(t, d.detection))
                .map(|a| &a.landmark_key);
            let key = match target {
                Some(AssociationTarget::Existing(key)) => {
                    accepted.push((strip, format!("id {} → {key}", d.tag_id.0), MATCHED));
                    Some(key.clone())
                }
                Some(AssociationTarget::New(k)) => {
                    let key = LandmarkKey {
                        robot: robot.to_owned(),
                        index: *k,
                    };
                    accepted.push((strip, format!("id {} → new {key}", d.tag_id.0), NEW));
                    Some(key)
                }
                Some(AssociationTarget::Reject) | None => {
                    rejected.push((strip, format!("id {} rejected", d.tag_id.0)));
                    None
                }
            };
            logged.detections += 1;
            if let Some(rows) = live {
                // A match's corners against the prediction the associator matched them to.
                if let Some(AssociationTarget::Existing(k)) = target
                    && let Some(p) = rows.iter().find(|p| &p.landmark_key == k)
                {
                    logged.corner_errors_px.extend(
                        p.corners
                            .iter()
                            .zip(&d.corners)
                            .map(|(p, c)| (p - c).norm()),
                    );
                }
                continue;
            }
            let (Some(row), Some(covariance)) =
                (key.and_then(|k| map.get(&k).copied()), covariance)
            else {
                continue;
            };
            let tag = map_tag(frames, robot, row);
            let pose = PoseEstimate {
                frame_from_body: *estimate,
                covariance,
            };
            let Some(corners) = predict_corners(
                &truth.rig.camera,
                &truth.rig.body_from_camera,
                &pose,
                &tag,
                scene.tag_size_m,
            ) else {
                continue;
            };
            logged.corner_errors_px.extend(
                corners
                    .iter()
                    .zip(&d.corners)
                    .map(|(p, c)| (p.pixel - c).norm()),
            );
            predicted.push((
                quad(&corners.map(|c| c.pixel)),
                row.landmark_key.to_string(),
            ));
            gates.extend(corners.iter().map(|c| {
                gate_outline(&c.pixel, &c.covariance)
                    .iter()
                    .map(f32x2)
                    .collect()
            }));
            logged.predictions += 1;
        }
        match live {
            Some(rows) => {
                for p in rows {
                    predicted.push((
                        quad(&p.corners),
                        format!("{} (id {})", p.landmark_key, p.tag_id.0),
                    ));
                    for (c, corner) in p.corners.iter().enumerate() {
                        let block: Matrix2<f64> = p
                            .innovation_covariance
                            .fixed_view::<2, 2>(2 * c, 2 * c)
                            .into_owned();
                        gates.push(gate_outline(corner, &block).iter().map(f32x2).collect());
                    }
                    logged.predictions += 1;
                }
            }
            None => {
                logged.reprojected_runs.insert(run.name.clone());
            }
        }
        // Every frame logs every layer, empty or not, so a frame never shows the last one's.
        rec.log(
            camera_path("detections"),
            &LineStrips2D::new(accepted.iter().map(|(s, _, _)| s.clone()))
                .with_labels(accepted.iter().map(|(_, l, _)| l.clone()))
                .with_colors(accepted.iter().map(|(_, _, c)| *c)),
        )?;
        rec.log(
            camera_path("rejects"),
            &LineStrips2D::new(rejected.iter().map(|(s, _)| s.clone()))
                .with_labels(rejected.iter().map(|(_, l)| l.clone()))
                .with_colors([REJECTED]),
        )?;
        rec.log(
            camera_path("predicted"),
            &LineStrips2D::new(predicted.iter().map(|(s, _)| s.clone()))
                .with_labels(predicted.iter().map(|(_, l)| l.clone()))
                .with_colors([PREDICTED]),
        )?;
        rec.log(
            camera_path("gates"),
            &LineStrips2D::new(gates).with_colors([PREDICTED]),
        )?;
        if let (Some(covariance), Some(world_from_body)) =
            (covariance, truth.world_from_body.get(&t))
        {
            let pose = PoseEstimate {
                frame_from_body: *estimate,
                covariance,
            };
            if let Some(nees) = pose_nees(&(f_from_w * *world_from_body), &pose) {
                rec.log(path(&[root, robot, "pose_nees"]), &Scalars::single(nees))?;
            }
        }
        progress(1);
    }
    Ok(())
}

/// Cumulative bytes each robot sent, and received (delivered), at each message.
fn log_comm(rec: &RecordingStream, run: &Run) -> anyhow::Result<()> {
    let root = run.name.as_str();
    let mut sent: BTreeMap<&str, u64> = BTreeMap::new();
    let mut received: BTreeMap<&str, u64> = BTreeMap::new();
    for m in &run.comm {
        set_time(rec, m.timestamp);
        let s = sent.entry(&m.from).or_default();
        *s += m.bytes;
        #[allow(clippy::cast_precision_loss)] // byte counts far below 2^53
        rec.log(
            path(&[root, m.from.as_str(), "bytes_sent"]),
            &Scalars::single(*s as f64),
        )?;
        if m.delivered {
            let r = received.entry(&m.to).or_default();
            *r += m.bytes;
            #[allow(clippy::cast_precision_loss)] // byte counts far below 2^53
            rec.log(
                path(&[root, m.to.as_str(), "bytes_received"]),
                &Scalars::single(*r as f64),
            )?;
        }
    }
    Ok(())
}

/// The estimated position of `robot` (display frame) at or just before `t`.
fn position_at(run: &Run, frames: &Frames<'_>, robot: &str, t: Nanos) -> Option<Vector3<f64>> {
    let result = run.robots.iter().find(|r| r.name == robot)?;
    let (_, pose) = result.trajectory.range(..=t).next_back()?;
    Some((frames.display_from_frame(robot) * *pose).translation)
}

/// Each merge: a text line, an arrow from a to b, and the fused landmarks so far highlighted.
fn log_merges(rec: &RecordingStream, run: &Run, frames: &Frames<'_>) -> anyhow::Result<usize> {
    let root = run.name.as_str();
    let map: BTreeMap<&LandmarkKey, &MapLandmarkRow> =
        run.map.iter().map(|r| (&r.landmark_key, r)).collect();
    let mut fused: BTreeSet<&LandmarkKey> = BTreeSet::new();
    for m in &run.merges {
        set_time(rec, m.timestamp);
        let [a, b] = &m.robots;
        rec.log(
            path(&[root, "merges"]),
            &TextLog::new(format!(
                "{a} ← {b}: {} matched landmark pairs, {} bytes",
                m.matched.len(),
                m.bytes
            ))
            .with_level(TextLogLevel::INFO),
        )?;
        if let (Some(pa), Some(pb)) = (
            position_at(run, frames, a, m.timestamp),
            position_at(run, frames, b, m.timestamp),
        ) {
            rec.log(
                path(&[root, "world", "merge"]),
                &Arrows3D::from_vectors([f32x3(&(pb - pa))])
                    .with_origins([f32x3(&pa)])
                    .with_colors([FUSED])
                    .with_labels([format!("{a} ← {b}")]),
            )?;
        }
        fused.extend(m.matched.iter().flatten().filter(|k| map.contains_key(k)));
        let points: Vec<[f32; 3]> = fused
            .iter()
            .map(|k| {
                let row = map[k];
                let p =
                    frames.display_from_frame(&k.robot) * Pose::from_isometry(&row.world_from_tag);
                f32x3(&p.translation)
            })
            .collect();
        rec.log(
            path(&[root, "world", "map", "fused"]),
            &Points3D::new(points)
                .with_colors([FUSED])
                .with_radii([0.1_f32]),
        )?;
    }
    Ok(run.merges.len())
}
