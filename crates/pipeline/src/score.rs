//! How well the front-end sees the tags, against the dataset's exact labels: recall of the
//! tags whole and unoccluded in the image, false detections, corner error, pixels on the tag,
//! and the tag-pose uncertainty the measured corner error implies. `nekton detect` prints it and
//! `nekton envelope` maps it over a survey's parameters.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::Vector2;
use nekton_dataset::VisibleRow;
use nekton_eval::data_association::{nearest_pairs, wholly_visible};
use serde::{Deserialize, Serialize};

use crate::detection::Detected;

/// The corner noise σ (pixels, per coordinate) the front-end's pose covariance assumes
/// (`nekton_frontend::PoseConfig::default`).
const ASSUMED_CORNER_SIGMA_PX: f64 = 0.5;

/// Counts and the values the medians come from; [`DetectionScore::finish`] makes the summary.
#[derive(Debug, Clone, Default)]
pub struct DetectionTally {
    frames: usize,
    whole_tags: usize,
    found: usize,
    false_detections: usize,
    corner_sq: f64,
    tag_pixels: Vec<f64>,
    position_sigma_m: Vec<f64>,
    rotation_sigma_rad: Vec<f64>,
}

/// The front-end against the labels (module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionScore {
    /// Frames scored.
    pub frames: usize,
    /// Labelled tags whole in the image and unoccluded (`nekton_eval`'s `wholly_visible`).
    pub whole_tags: usize,
    /// Of those, the ones an accepted detection of the same id found (corners within 4 px
    /// RMS).
    pub found: usize,
    /// `found / whole_tags`; `null` without whole tags.
    pub recall: Option<f64>,
    /// Accepted detections that match no label (no tag of that id within 4 px): 0 is the goal.
    pub false_detections: usize,
    /// RMS over the found tags' corners of the corner error, pixels.
    pub corner_rms_px: Option<f64>,
    /// Median projected area of the whole tags' black squares, pixels.
    pub tag_pixels: Option<f64>,
    /// Median over the found tags of the tag position's standard deviation
    /// (`√trace` of the PnP covariance's translation block, metres) at the measured corner
    /// error (the front-end assumes 0.5 px; this is rescaled to `corner_rms_px / √2` per axis).
    pub position_sigma_m: Option<f64>,
    /// The same for the tag's orientation, degrees.
    pub rotation_sigma_deg: Option<f64>,
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

fn polygon_area(c: &[Vector2<f64>; 4]) -> f64 {
    let twice: f64 = (0..4)
        .map(|i| {
            let (p, q) = (c[i], c[(i + 1) % 4]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    twice.abs() / 2.0
}

impl DetectionTally {
    /// Adds one frame: its labels and the front-end's detections (rejected ones, without a
    /// pose, are left out), in an image of `image` = width × height pixels.
    pub fn add_frame(
        &mut self,
        labels: &[&VisibleRow],
        detections: &[Detected],
        image: (u32, u32),
    ) {
        self.frames += 1;
        let accepted: Vec<&Detected> = detections.iter().filter(|d| d.pose.is_some()).collect();
        // Per tag id, nearest pairs first (`nekton_eval`'s matching): label index → (mean
        // squared corner error, detection index).
        let ids: BTreeSet<u32> = accepted.iter().map(|d| d.tag_id).collect();
        let mut used_l: BTreeMap<usize, (f64, usize)> = BTreeMap::new();
        for id in ids {
            let dets: Vec<usize> = (0..accepted.len())
                .filter(|&i| accepted[i].tag_id == id)
                .collect();
            let labs: Vec<usize> = (0..labels.len())
                .filter(|&j| labels[j].tag_id.0 == id)
                .collect();
            let det_corners: Vec<_> = dets.iter().map(|&i| accepted[i].corners).collect();
            let label_corners: Vec<_> = labs.iter().map(|&j| labels[j].corners).collect();
            for (rms, a, b) in nearest_pairs(&det_corners, &label_corners) {
                used_l.insert(labs[b], (rms * rms, dets[a]));
            }
        }
        self.false_detections += accepted.len() - used_l.len();
        for (j, l) in labels.iter().enumerate() {
            if !wholly_visible(l, image) {
                continue;
            }
            self.whole_tags += 1;
            self.tag_pixels.push(polygon_area(&l.corners));
            if let Some(&(ms, i)) = used_l.get(&j) {
                self.found += 1;
                self.corner_sq += ms;
                if let Some((_, cov)) = accepted[i].pose {
                    let position = cov.fixed_view::<3, 3>(0, 0).trace();
                    let rotation = cov.fixed_view::<3, 3>(3, 3).trace();
                    self.position_sigma_m.push(position.max(0.0).sqrt());
                    self.rotation_sigma_rad.push(rotation.max(0.0).sqrt());
                }
            }
        }
    }

    /// Adds every frame of one robot: `per_frame` (time, detections) against `labels`.
    pub fn add_robot(
        &mut self,
        labels: &[VisibleRow],
        per_frame: &[(u64, Vec<Detected>)],
        image: (u32, u32),
    ) {
        let mut by_frame: BTreeMap<u64, Vec<&VisibleRow>> = BTreeMap::new();
        for l in labels {
            by_frame.entry(l.timestamp.0).or_default().push(l);
        }
        for (t, detections) in per_frame {
            let frame_labels = by_frame.get(t).map_or(&[][..], Vec::as_slice);
            self.add_frame(frame_labels, detections, image);
        }
    }

    /// The summary.
    pub fn finish(mut self) -> DetectionScore {
        let corner_rms_px = (self.found > 0).then(|| (self.corner_sq / self.found as f64).sqrt());
        // The covariance scales with the corner variance.
        let scale =
            corner_rms_px.map(|rms| rms / std::f64::consts::SQRT_2 / ASSUMED_CORNER_SIGMA_PX);
        DetectionScore {
            frames: self.frames,
            whole_tags: self.whole_tags,
            found: self.found,
            recall: (self.whole_tags > 0).then(|| self.found as f64 / self.whole_tags as f64),
            false_detections: self.false_detections,
            corner_rms_px,
            tag_pixels: median(&mut self.tag_pixels),
            position_sigma_m: median(&mut self.position_sigma_m)
                .zip(scale)
                .map(|(s, k)| s * k),
            rotation_sigma_deg: median(&mut self.rotation_sigma_rad)
                .zip(scale)
                .map(|(s, k)| (s * k).to_degrees()),
        }
    }
}

impl DetectionScore {
    /// One line: `recall 0.98 of 470 whole tags, 0 false detections, corner RMS 0.21 px`.
    pub fn line(&self) -> String {
        let f = |v: Option<f64>, digits: usize| {
            v.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"))
        };
        format!(
            "recall {} of {} whole tags, {} false detections, corner RMS {} px",
            f(self.recall, 3),
            self.whole_tags,
            self.false_detections,
            f(self.corner_rms_px, 2)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6;
    use nekton_dataset::{LandmarkId, Nanos, TagId};
    use nekton_geom::Pose;

    fn label(tag: u32, x: f64) -> VisibleRow {
        VisibleRow {
            timestamp: Nanos(0),
            landmark: LandmarkId(tag),
            tag_id: TagId(tag),
            corners: [
                Vector2::new(x, 100.0),
                Vector2::new(x + 40.0, 100.0),
                Vector2::new(x + 40.0, 140.0),
                Vector2::new(x, 140.0),
            ],
            distance_m: 2.0,
            visible_fraction: 1.0,
            in_image_fraction: 1.0,
        }
    }

    fn detection(l: &VisibleRow, shift: f64, accepted: bool) -> Detected {
        Detected {
            tag_id: l.tag_id.0,
            corners: l.corners.map(|c| c + Vector2::new(shift, 0.0)),
            decision_margin: 50.0,
            hamming: 0,
            pose: accepted.then(|| (Pose::identity(), Matrix6::identity() * 1e-4)),
        }
    }

    #[test]
    fn counts_recall_false_detections_and_corner_error_exactly() {
        let (a, b, c) = (label(1, 50.0), label(2, 200.0), label(3, 400.0));
        let labels = [&a, &b, &c];
        let detections = [
            detection(&a, 0.3, true),
            // Tag 2 seen but rejected by the front-end: not found.
            detection(&b, 0.0, false),
            // An accepted detection of id 3 far from tag 3: false, and tag 3 not found.
            detection(&c, 30.0, true),
            // Id 9 is on no label: false.
            Detected {
                tag_id: 9,
                ..detection(&a, 0.0, true)
            },
        ];
        let mut t = DetectionTally::default();
        t.add_frame(&labels, &detections, (640, 480));
        let s = t.finish();
        assert_eq!(
            (s.frames, s.whole_tags, s.found, s.false_detections),
            (1, 3, 1, 2)
        );
        assert!((s.recall.unwrap() - 1.0 / 3.0).abs() < 1e-12);
        assert!((s.corner_rms_px.unwrap() - 0.3).abs() < 1e-12);
        assert!((s.tag_pixels.unwrap() - 1600.0).abs() < 1e-9);
        // √(3e-4) at 0.5 px, rescaled to 0.3/√2 px.
        let expected = 3e-4f64.sqrt() * 0.3 / std::f64::consts::SQRT_2 / 0.5;
        assert!((s.position_sigma_m.unwrap() - expected).abs() < 1e-12);
    }
}
