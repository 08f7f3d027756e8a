//! The filter's prediction of where mapped landmarks appear in the next image: predicted
//! corners with their covariance H Σ Hᵀ, for data association (and region-of-interest
//! detection).

use std::collections::BTreeMap;

use nekton_frontend::{Candidate, MapPredictor, Observed};
use nekton_geom::MapKey;
use nekton_seif::Backend;
use nekton_seif::measure::CameraRig;

/// The filter's prediction of the landmarks that may explain this frame's detections.
pub struct Prediction {
    /// The predicted landmarks: key, tag id, corners and their covariance.
    pub candidates: Vec<Candidate>,
    /// Landmarks whose corners were projected to decide (the cost the spatial index bounds:
    /// those under the camera's footprint, not the map).
    pub projected: usize,
}

impl MapPredictor for Prediction {
    fn candidates(&self) -> Vec<Candidate> {
        self.candidates.clone()
    }
}

/// Predicted corners and their covariance H Σ Hᵀ (robot–landmark joint marginal) of every
/// mapped landmark that carries an id seen in this frame and is in front of the camera.
pub fn predict(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    tag_of_key: &BTreeMap<MapKey, u32>,
    observed: &[Observed],
    tag_size: f64,
) -> Prediction {
    let ids: std::collections::BTreeSet<u32> = observed.iter().map(|o| o.tag_id).collect();
    // A landmark predicted well outside the image cannot be what the camera sees, however
    // uncertain its prediction (a landmark known from another robot's map has almost no
    // orientation information, so its corner covariance is huge).
    predict_where(backend, rig, tag_of_key, tag_size, |tag_id, corners| {
        ids.contains(&tag_id) && near_image(rig, corners)
    })
}

/// How far outside the image, as a fraction of its size on each side, a predicted corner may
/// lie and its tag still be predicted for ROI planning: far enough to catch a tag that the
/// pose uncertainty may bring into view, near enough that the lens model is still monotonic.
const IN_VIEW_SLACK: f64 = 0.25;

/// Predicted corners and their covariance of every mapped landmark in front of the camera
/// whose predicted corners fall in (or near, `IN_VIEW_SLACK`) the image, whatever was
/// detected: what region-of-interest detection searches around.
pub fn predict_in_view(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    tag_of_key: &BTreeMap<MapKey, u32>,
    tag_size: f64,
) -> Prediction {
    predict_where(backend, rig, tag_of_key, tag_size, |_, corners| {
        near_image(rig, corners)
    })
}

/// Whether every corner lies inside the image grown by [`IN_VIEW_SLACK`] on each side.
fn near_image(rig: &CameraRig, corners: &[nalgebra::Vector2<f64>; 4]) -> bool {
    let (w, h) = (f64::from(rig.camera.width), f64::from(rig.camera.height));
    let (sx, sy) = (IN_VIEW_SLACK * w, IN_VIEW_SLACK * h);
    corners
        .iter()
        .all(|c| c.x > -sx && c.x < w + sx && c.y > -sy && c.y < h + sy)
}

/// Margin added to the footprint's radius, metres: the tag's own extent is added apart.
const FOOTPRINT_MARGIN_M: f64 = 0.5;
/// Beyond this tilt of the footprint cone's edge from the vertical (degrees) the footprint is
/// unbounded for practical purposes, and the prediction scans the whole map.
const MAX_EDGE_TILT_DEG: f64 = 80.0;

/// The map-frame x–y box that holds every landmark mean whose tag can project near the image
/// ([`IN_VIEW_SLACK`]): the cone from the camera through the grown image's corners, cut by the
/// z band of the landmark means, bounded by a disc of radius h tan(α + θ) about the camera (h
/// the farthest vertical distance to the band, α the optical axis' tilt, θ the cone's
/// half-angle), plus the tag's size and [`FOOTPRINT_MARGIN_M`]. None where no such bound holds
/// (the camera inside the band, a tilt near the horizon, a corner ray the lens model cannot
/// undistort): the caller then scans the whole map.
fn footprint(
    backend: &dyn Backend,
    rig: &CameraRig,
    tag_size: f64,
) -> Option<(nalgebra::Vector2<f64>, nalgebra::Vector2<f64>)> {
    let (zlo, zhi) = backend.landmark_z_range()?;
    let (w, h) = (f64::from(rig.camera.width), f64::from(rig.camera.height));
    let (sx, sy) = (IN_VIEW_SLACK * w, IN_VIEW_SLACK * h);
    let mut tan_theta: f64 = 0.0;
    for (x, y) in [(-sx, -sy), (w + sx, -sy), (w + sx, h + sy), (-sx, h + sy)] {
        let ray = rig.camera.unproject(&nalgebra::Vector2::new(x, y))?;
        tan_theta = tan_theta.max(ray.xy().norm());
    }
    let world_from_camera = backend.nav().pose() * rig.body_from_camera;
    let c = world_from_camera.translation;
    let axis = world_from_camera.rotation * nalgebra::Vector3::z();
    let reach = tag_size + FOOTPRINT_MARGIN_M;
    let (toward, h_max) = if zhi + reach < c.z {
        (-1.0, c.z - zlo + reach)
    } else if zlo - reach > c.z {
        (1.0, zhi - c.z + reach)
    } else {
        return None;
    };
    let alpha = (axis.z * toward).clamp(-1.0, 1.0).acos();
    let edge = alpha + tan_theta.atan();
    if edge >= MAX_EDGE_TILT_DEG.to_radians() {
        return None;
    }
    let r = h_max * edge.tan() + reach;
    let d = nalgebra::Vector2::new(r, r);
    Some((c.xy() - d, c.xy() + d))
}

/// The prediction of every mapped landmark in front of the camera for which `keep(tag_id,
/// predicted corners)` holds; only landmarks under the camera's footprint ([`footprint`]) are
/// projected.
fn predict_where(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    tag_of_key: &BTreeMap<MapKey, u32>,
    tag_size: f64,
    keep: impl Fn(u32, &[nalgebra::Vector2<f64>; 4]) -> bool,
) -> Prediction {
    let near: Vec<(MapKey, u32)> = match footprint(backend, rig, tag_size) {
        Some((lo, hi)) => backend
            .keys_in_box(lo, hi)
            .into_iter()
            .filter_map(|k| tag_of_key.get(&k).map(|&t| (k, t)))
            .collect(),
        None => tag_of_key.iter().map(|(&k, &t)| (k, t)).collect(),
    };
    predict_keys(backend, rig, near, tag_size, keep)
}

/// [`predict_where`] over the given (key, tag id) pairs.
fn predict_keys(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    near: Vec<(MapKey, u32)>,
    tag_size: f64,
    keep: impl Fn(u32, &[nalgebra::Vector2<f64>; 4]) -> bool,
) -> Prediction {
    let nav = *backend.nav();
    let mut keys = Vec::new();
    let mut preds = Vec::new();
    let projected = near.len();
    for (key, tag_id) in near {
        let Some(pose) = backend.landmark_mean(key) else {
            continue;
        };
        let Some(corners) = rig.predict(&nav, &pose, tag_size) else {
            continue;
        };
        if !keep(tag_id, &corners) {
            continue;
        }
        let Some(lin) = rig.linearise_tag(&nav, &pose, tag_size, &corners) else {
            continue;
        };
        keys.push(key);
        preds.push((key, tag_id, corners, lin));
    }
    if keys.is_empty() {
        return Prediction {
            candidates: Vec::new(),
            projected,
        };
    }
    let m = backend.joint_marginals(&keys);
    let sxx = nalgebra::SMatrix::<f64, 15, 15>::from_fn(|i, j| m.robot[(i, j)]);
    let cands = preds
        .into_iter()
        .zip(m.landmarks)
        .map(|((key, tag_id, predicted, lin), (sll, sxl))| {
            let sxl = nalgebra::SMatrix::<f64, 15, 6>::from_fn(|i, j| sxl[(i, j)]);
            let hx = lin.h_robot;
            let hl = lin.h_landmark;
            let cross = hx * sxl * hl.transpose();
            let covariance =
                hx * sxx * hx.transpose() + cross + cross.transpose() + hl * sll * hl.transpose();
            Candidate {
                key,
                tag_id,
                predicted,
                covariance,
            }
        })
        .collect();
    Prediction {
        candidates: cands,
        projected,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, UnitQuaternion, Vector3};
    use nekton_geom::camera::PinholeRadtan;
    use nekton_geom::{Pose, body_from_camera_down};
    use nekton_seif::{NavState, Seif, SeifConfig};

    /// A SEIF holding an `n` × `n` grid of tags 2 m apart on a flat seabed at z = −12 m
    /// (means only), the robot at 9.5 m depth over (3, 1), slightly rolled.
    fn mapped(n: u32) -> (Seif, BTreeMap<MapKey, u32>) {
        let nav = NavState {
            p: Vector3::new(3.0, 1.0, -9.5),
            v: Vector3::zeros(),
            q: UnitQuaternion::from_euler_angles(0.05, -0.03, 0.4),
            bg: Vector3::zeros(),
            ba: Vector3::zeros(),
        };
        let mut seif = Seif::new(SeifConfig::default(), nav, &DMatrix::identity(15, 15));
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let half = f64::from(n);
        let tags: Vec<(MapKey, Pose, f64)> = (0..n * n)
            .map(|k| {
                let p = Vector3::new(
                    f64::from(k % n) * 2.0 - half,
                    f64::from(k / n) * 2.0 - half,
                    -12.0,
                );
                (MapKey(k), Pose::new(down, p), 0.25)
            })
            .collect();
        seif.insert_prior_landmarks(&tags);
        (seif, (0..n * n).map(|k| (MapKey(k), k % 40)).collect())
    }

    fn rig() -> CameraRig {
        CameraRig {
            camera: PinholeRadtan::from_hfov(640, 480, 80.0, [-0.1, 0.03, 0.0, 0.0]),
            body_from_camera: body_from_camera_down(Vector3::new(0.1, 0.0, -0.05)),
        }
    }

    /// The footprint query predicts exactly the landmarks a scan of the whole map predicts, and
    /// projects a number of landmarks set by the footprint, not the map: the same for a
    /// 40 × 40 and a 100 × 100 map of the same density (1 600 and 10 000 landmarks).
    #[test]
    fn the_footprint_finds_what_a_full_scan_finds_and_projects_a_bounded_number() {
        let rig = rig();
        let mut counts = Vec::new();
        for n in [40u32, 100] {
            let (mut seif, tag_of_key) = mapped(n);
            let got = predict_in_view(&mut seif, &rig, &tag_of_key, 0.25);
            let all: Vec<(MapKey, u32)> = tag_of_key.iter().map(|(&k, &t)| (k, t)).collect();
            let want = predict_keys(&mut seif, &rig, all, 0.25, |_, c| near_image(&rig, c));
            let keys = |p: &Prediction| p.candidates.iter().map(|c| c.key).collect::<Vec<_>>();
            assert!(!want.candidates.is_empty());
            assert_eq!(keys(&got), keys(&want), "{n} × {n}");
            assert_eq!(want.projected, (n * n) as usize);
            assert!(
                got.projected < 200,
                "{n} × {n}: {} projected",
                got.projected
            );
            counts.push(got.projected);
        }
        assert_eq!(
            counts[0], counts[1],
            "projected per frame grew with the map"
        );
    }
}
