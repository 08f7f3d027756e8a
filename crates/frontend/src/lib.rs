//! The Nekton front-end: turns camera frames into tag measurements. It owns AprilTag detection
//! ([`detect`], the apriltag C library), the grey image type every stage reads ([`image`]), the
//! OpenCV operations on corners ([`cv`]: optional `cornerSubPix` refinement, `undistortPoints`),
//! the tag pose with its covariance ([`pose`]: `solvePnPGeneric` with `SOLVEPNP_IPPE_SQUARE`),
//! the rejection tests and their counts ([`reject`]), the per-frame pipeline that strings
//! them together ([`frontend`]), and data association of the accepted detections with the
//! back-end's map ([`association`]: `id`, `nn` with χ² gating, `jcbb`), where a tag id is
//! evidence, not proof, of which physical tag was seen; and prediction-guided detection in
//! regions of interest around the filter's predicted corners ([`roi`]).
//!
//! Pixels follow `shared/DESIGN.md`: pixel (i, j) covers [i, i+1) x [j, j+1), so its centre is
//! (i + 0.5, j + 0.5), in every public type of this crate. The apriltag library uses the same
//! convention; OpenCV puts centres at integers, and only [`cv`] shifts by 0.5 on the way in and
//! out.

pub mod association;
pub mod cv;
pub mod detect;
pub mod error;
pub mod frontend;
pub mod image;
pub mod pose;
pub mod prediction;
pub mod reject;
pub mod roi;

#[cfg(test)]
mod testutil;

pub use association::{
    Association, AssociationConfig, CHI2_8DOF_99, Decision, Method, Observed, Target, associate,
    associate_detailed, innovation_covariance,
};
pub use cv::{SubPixConfig, refine_corners, undistort_corners, undistort_pixels};
pub use detect::{Detection, Detector, DetectorConfig, TagId};
pub use error::{FrontendError, Result};
pub use frontend::{FrameOutput, Frontend, FrontendConfig, GuidedFrame, TagMeasurement};
pub use image::GrayImage;
pub use pose::{PoseConfig, PoseSolution, TagPose, estimate_tag_pose, pose_covariance};
pub use prediction::{Candidate, MapPredictor};
pub use reject::{FrontendStats, RejectReason, RejectionConfig};
pub use roi::{
    FullFrameReason, Plan, Roi, RoiConfig, RoiPlanner, detect_in_rois, rois_from_predictions,
};
