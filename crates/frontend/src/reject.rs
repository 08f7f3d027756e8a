//! Rejection of doubtful detections, each reason counted in [`FrontendStats`].

use serde::{Deserialize, Serialize};

use crate::detect::Detection;

/// Thresholds of the rejection tests, applied in the order of [`RejectReason`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RejectionConfig {
    /// Most corrected bits accepted (default 1). tag36h11 codes are ≥ 11 bits apart, so a
    /// 2-bit correction is still unambiguous, but with ids reused on purpose a misdecode costs a
    /// wrong association; the decoder corrects up to `DetectorConfig::max_hamming`.
    pub max_hamming: u32,
    /// Smallest decision margin accepted, grey levels (default 15: clean tags score > 100,
    /// low-contrast ones 20–60; to be tuned by the front-end benchmark).
    pub min_decision_margin: f64,
    /// Shortest tag side accepted, pixels (default 10: about one pixel per cell, below which
    /// the corners are too coarse for a useful pose).
    pub min_side_px: f64,
    /// Largest RMS reprojection error of the best pose, pixels (default 2.0, i.e. 4 σ at the
    /// default corner σ of 0.5 px: a quad that is not a planar square, or a bad camera model).
    pub max_reprojection_rms_px: f64,
    /// Least distance of every corner from the image border, in tag cells (the shortest side
    /// over 8, the black square's width in cells); default 1: the white ring must be inside the
    /// image. A tag whose ring the border cuts is still decoded (its black square is whole), but
    /// the border replaces the white-to-black edge the corners are fitted to: on the demo every
    /// such detection that opened a landmark left a one-observation duplicate in the map (8 of
    /// 60 landmarks).
    pub min_edge_cells: f64,
}

impl Default for RejectionConfig {
    fn default() -> Self {
        Self {
            max_hamming: 1,
            min_decision_margin: 15.0,
            min_side_px: 10.0,
            max_reprojection_rms_px: 2.0,
            min_edge_cells: 1.0,
        }
    }
}

/// Why a detection was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum RejectReason {
    /// More corrected bits than [`RejectionConfig::max_hamming`].
    Hamming,
    /// Decision margin below [`RejectionConfig::min_decision_margin`].
    DecisionMargin,
    /// Shortest side below [`RejectionConfig::min_side_px`].
    TooSmall,
    /// No pose: PnP found no solution, or the corners could not be undistorted.
    NoPose,
    /// Best pose's reprojection error above [`RejectionConfig::max_reprojection_rms_px`].
    Reprojection,
    /// A corner closer to the image border than [`RejectionConfig::min_edge_cells`].
    ImageEdge,
}

impl RejectionConfig {
    /// The first test that `detection` fails, before any pose is computed; `None` if it passes.
    pub fn check_detection(&self, detection: &Detection) -> Option<RejectReason> {
        // Written as "passes" so that NaN fails.
        let margin_ok = detection.decision_margin >= self.min_decision_margin;
        let size_ok = detection.min_side_px() >= self.min_side_px;
        if detection.hamming > self.max_hamming {
            Some(RejectReason::Hamming)
        } else if !margin_ok {
            Some(RejectReason::DecisionMargin)
        } else if !size_ok {
            Some(RejectReason::TooSmall)
        } else {
            None
        }
    }

    /// The image-edge test in a `width` × `height` image (the whole image, also when the
    /// detection came from a region of interest).
    pub fn check_edge(
        &self,
        detection: &Detection,
        width: u32,
        height: u32,
    ) -> Option<RejectReason> {
        let margin = self.min_edge_cells * detection.min_side_px() / 8.0;
        let (w, h) = (f64::from(width), f64::from(height));
        let inside = detection
            .corners
            .iter()
            .all(|c| c.x >= margin && c.y >= margin && c.x <= w - margin && c.y <= h - margin);
        (!inside).then_some(RejectReason::ImageEdge)
    }

    /// The reprojection test on the best pose's RMS error (pixels).
    pub fn check_reprojection(&self, reprojection_rms_px: f64) -> Option<RejectReason> {
        let ok = reprojection_rms_px <= self.max_reprojection_rms_px;
        (!ok).then_some(RejectReason::Reprojection)
    }
}

/// Counts over a run of the front-end.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrontendStats {
    /// Frames handed to the front-end, processed or not.
    pub frames: u64,
    /// Frames skipped (unreadable, empty, wrong size), each with a warning from the caller.
    pub frames_skipped: u64,
    /// Detections the library returned.
    pub detections: u64,
    /// Detections that passed every test.
    pub accepted: u64,
    /// Rejected for [`RejectReason::Hamming`].
    pub rejected_hamming: u64,
    /// Rejected for [`RejectReason::DecisionMargin`].
    pub rejected_decision_margin: u64,
    /// Rejected for [`RejectReason::TooSmall`].
    pub rejected_too_small: u64,
    /// Rejected for [`RejectReason::NoPose`].
    pub rejected_no_pose: u64,
    /// Rejected for [`RejectReason::Reprojection`].
    pub rejected_reprojection: u64,
    /// Rejected for [`RejectReason::ImageEdge`].
    #[serde(default)]
    pub rejected_image_edge: u64,
}

impl FrontendStats {
    /// Counts one rejection.
    pub fn record_rejection(&mut self, reason: RejectReason) {
        *self.counter(reason) += 1;
    }

    /// The count of one reason.
    pub fn rejected(&self, reason: RejectReason) -> u64 {
        match reason {
            RejectReason::Hamming => self.rejected_hamming,
            RejectReason::DecisionMargin => self.rejected_decision_margin,
            RejectReason::TooSmall => self.rejected_too_small,
            RejectReason::NoPose => self.rejected_no_pose,
            RejectReason::Reprojection => self.rejected_reprojection,
            RejectReason::ImageEdge => self.rejected_image_edge,
        }
    }

    /// Rejections over all reasons.
    pub fn rejected_total(&self) -> u64 {
        self.rejected_hamming
            + self.rejected_decision_margin
            + self.rejected_too_small
            + self.rejected_no_pose
            + self.rejected_reprojection
            + self.rejected_image_edge
    }

    fn counter(&mut self, reason: RejectReason) -> &mut u64 {
        match reason {
            RejectReason::Hamming => &mut self.rejected_hamming,
            RejectReason::DecisionMargin => &mut self.rejected_decision_margin,
            RejectReason::TooSmall => &mut self.rejected_too_small,
            RejectReason::NoPose => &mut self.rejected_no_pose,
            RejectReason::Reprojection => &mut self.rejected_reprojection,
            RejectReason::ImageEdge => &mut self.rejected_image_edge,
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector2;

    use super::*;
    use crate::detect::TagId;

    fn square(side: f64, hamming: u32, decision_margin: f64) -> Detection {
        Detection {
            id: TagId(3),
            corners: [(0.0, side), (side, side), (side, 0.0), (0.0, 0.0)]
                .map(|(x, y)| Vector2::new(x, y)),
            centre: Vector2::new(side / 2.0, side / 2.0),
            decision_margin,
            hamming,
        }
    }

    #[test]
    fn each_test_names_its_reason_in_order() {
        let config = RejectionConfig::default();
        assert_eq!(config.check_detection(&square(40.0, 0, 80.0)), None);
        assert_eq!(
            config.check_detection(&square(40.0, 2, 80.0)),
            Some(RejectReason::Hamming)
        );
        assert_eq!(
            config.check_detection(&square(40.0, 0, 5.0)),
            Some(RejectReason::DecisionMargin)
        );
        assert_eq!(
            config.check_detection(&square(40.0, 0, f64::NAN)),
            Some(RejectReason::DecisionMargin)
        );
        assert_eq!(
            config.check_detection(&square(6.0, 0, 80.0)),
            Some(RejectReason::TooSmall)
        );
        // Hamming is tested first.
        assert_eq!(
            config.check_detection(&square(6.0, 3, 5.0)),
            Some(RejectReason::Hamming)
        );
        assert_eq!(config.check_reprojection(0.3), None);
        assert_eq!(
            config.check_reprojection(2.5),
            Some(RejectReason::Reprojection)
        );
        assert_eq!(
            config.check_reprojection(f64::NAN),
            Some(RejectReason::Reprojection)
        );
    }

    /// One cell of a 40 px tag is 5 px: a corner 5 px from any border passes, 4.9 px does not.
    #[test]
    fn the_white_ring_must_be_inside_the_image() {
        let config = RejectionConfig::default();
        let at = |dx: f64, dy: f64| {
            let mut d = square(40.0, 0, 80.0);
            for c in &mut d.corners {
                *c += Vector2::new(dx, dy);
            }
            config.check_edge(&d, 640, 480)
        };
        assert_eq!(at(5.0, 5.0), None);
        assert_eq!(at(4.9, 100.0), Some(RejectReason::ImageEdge));
        assert_eq!(at(100.0, 4.9), Some(RejectReason::ImageEdge));
        assert_eq!(at(595.0, 435.0), None, "right and bottom: 640 - 5, 480 - 5");
        assert_eq!(at(595.1, 100.0), Some(RejectReason::ImageEdge));
        assert_eq!(at(100.0, 435.1), Some(RejectReason::ImageEdge));
        let off = RejectionConfig {
            min_edge_cells: 0.0,
            ..RejectionConfig::default()
        };
        let mut d = square(40.0, 0, 80.0);
        d.corners[0].x = 0.0;
        assert_eq!(off.check_edge(&d, 640, 480), None);
    }

    #[test]
    fn stats_count_per_reason() {
        let mut stats = FrontendStats::default();
        for reason in [
            RejectReason::Hamming,
            RejectReason::TooSmall,
            RejectReason::TooSmall,
            RejectReason::Reprojection,
        ] {
            stats.record_rejection(reason);
        }
        assert_eq!(stats.rejected(RejectReason::TooSmall), 2);
        assert_eq!(stats.rejected(RejectReason::Hamming), 1);
        assert_eq!(stats.rejected(RejectReason::NoPose), 0);
        assert_eq!(stats.rejected_total(), 4);
    }
}
