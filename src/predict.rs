//! The filter's prediction of where mapped landmarks appear in the next image: predicted
//! corners with their covariance H Σ Hᵀ, for data association (and region-of-interest
//! detection).

use std::collections::BTreeMap;

use nekton_frontend::{Candidate, MapPredictor, Observed};
use nekton_seif::Backend;
use nekton_seif::measure::CameraRig;

/// The filter's prediction of the landmarks that may explain this frame's detections.
pub(crate) struct Prediction(pub Vec<Candidate>);

impl MapPredictor for Prediction {
    fn candidates(&self) -> Vec<Candidate> {
        self.0.clone()
    }
}

/// Predicted corners and their covariance H Σ Hᵀ (robot–landmark joint marginal) of every
/// mapped landmark that carries an id seen in this frame and is in front of the camera.
pub(crate) fn predict(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    tag_of_key: &BTreeMap<u32, u32>,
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
/// whose predicted corners fall in (or near, [`IN_VIEW_SLACK`]) the image, whatever was
/// detected: what region-of-interest detection searches around.
pub(crate) fn predict_in_view(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    tag_of_key: &BTreeMap<u32, u32>,
    tag_size: f64,
) -> Prediction {
    predict_where(backend, rig, tag_of_key, tag_size, |_, corners| {
        near_image(rig, corners)
    })
}

/// The prediction of every mapped landmark in front of the camera for which `keep(tag_id,
/// predicted corners)` holds.
/// Whether every corner lies inside the image grown by [`IN_VIEW_SLACK`] on each side.
fn near_image(rig: &CameraRig, corners: &[nalgebra::Vector2<f64>; 4]) -> bool {
    let (w, h) = (f64::from(rig.camera.width), f64::from(rig.camera.height));
    let (sx, sy) = (IN_VIEW_SLACK * w, IN_VIEW_SLACK * h);
    corners
        .iter()
        .all(|c| c.x > -sx && c.x < w + sx && c.y > -sy && c.y < h + sy)
}

fn predict_where(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    tag_of_key: &BTreeMap<u32, u32>,
    tag_size: f64,
    keep: impl Fn(u32, &[nalgebra::Vector2<f64>; 4]) -> bool,
) -> Prediction {
    let nav = *backend.nav();
    let mut keys = Vec::new();
    let mut preds = Vec::new();
    for (&key, &tag_id) in tag_of_key {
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
        return Prediction(Vec::new());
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
    Prediction(cands)
}
