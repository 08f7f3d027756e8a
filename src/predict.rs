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
    let nav = *backend.nav();
    let mut keys = Vec::new();
    let mut preds = Vec::new();
    for (&key, &tag_id) in tag_of_key {
        if !ids.contains(&tag_id) {
            continue;
        }
        let Some(pose) = backend.landmark_mean(key) else {
            continue;
        };
        let Some(corners) = rig.predict(&nav, &pose, tag_size) else {
            continue;
        };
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
