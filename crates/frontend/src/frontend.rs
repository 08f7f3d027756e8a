//! The per-frame pipeline: detect → (optional) `cornerSubPix` → rejection tests → undistort →
//! tag pose → reprojection test, with every outcome counted in [`FrontendStats`].

use nalgebra::Vector2;
use nekton_geom::PinholeRadtan;
use serde::{Deserialize, Serialize};

use crate::cv::{SubPixConfig, refine_corners, undistort_corners};
use crate::detect::{Detection, Detector, DetectorConfig};
use crate::error::{FrontendError, Result};
use crate::image::GrayImage;
use crate::pose::{PoseConfig, TagPose, estimate_tag_pose};
use crate::prediction::Candidate;
use crate::reject::{FrontendStats, RejectReason, RejectionConfig};
use crate::roi::{FullFrameReason, Plan, Roi, RoiPlanner, detect_in_rois};

/// Everything the front-end is configured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrontendConfig {
    /// The apriltag detector.
    pub detector: DetectorConfig,
    /// Optional corner refinement (off by default).
    pub subpix: SubPixConfig,
    /// Tag pose and its covariance.
    pub pose: PoseConfig,
    /// Rejection thresholds.
    pub rejection: RejectionConfig,
    /// Side of the tags' black square, metres (default 0.25, the scenario's default
    /// `tags.size_m`).
    pub tag_size_m: f64,
    /// Radius of the bright-speck filter, pixels; 0 = off (the default). When set, the
    /// detector also runs on the image's opening ([`GrayImage::opened`]: marine snow and its
    /// streaks removed) and the tags found only there are added. The opening alone would
    /// erase the white cells of tags whose cells are narrower than `2 r + 1` pixels; run on
    /// both, small tags are found in the raw image. It doubles the detector's time.
    pub despeckle_radius_px: u32,
    /// Radius of the illumination flattening, pixels; 0 = off (the default). When set, the
    /// detector also runs on the image divided by its local white level
    /// ([`GrayImage::normalised`]: sunlight caustics and lamp fall-off divided out) and the tags
    /// found only there are added. The square should hold at least one white cell of the tags
    /// (a radius near their cell's width in pixels). Another run of the detector.
    pub flatten_radius_px: u32,
}

impl Default for FrontendConfig {
    fn default() -> Self {
        Self {
            detector: DetectorConfig::default(),
            subpix: SubPixConfig::default(),
            pose: PoseConfig::default(),
            rejection: RejectionConfig::default(),
            tag_size_m: 0.25,
            despeckle_radius_px: 0,
            flatten_radius_px: 0,
        }
    }
}

/// An accepted tag: the raw detection, its corners as measured and undistorted, and its pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagMeasurement {
    /// The detector's output (raw corners, id, margin, hamming).
    pub detection: Detection,
    /// The corners after the optional refinement, distorted (as seen), Nekton pixels.
    pub corners: [Vector2<f64>; 4],
    /// The same corners in the ideal pinhole of the camera (same `fx, fy, cx, cy`).
    pub undistorted_corners: [Vector2<f64>; 4],
    /// `camera_from_tag` with covariance, and the ambiguous alternative if any.
    pub pose: TagPose,
}

/// What one frame gave.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameOutput {
    /// Accepted tags, in the detector's order (by id, then centre).
    pub accepted: Vec<TagMeasurement>,
    /// Rejected detections with the reason.
    pub rejected: Vec<(Detection, RejectReason)>,
}

/// What a prediction-guided frame gave ([`Frontend::process_guided`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GuidedFrame {
    /// The measurements, as [`Frontend::process`] gives them.
    pub output: FrameOutput,
    /// Why the full frame was searched (first or after the ROIs); `None` when only ROIs were.
    pub full_frame: Option<FullFrameReason>,
    /// Pixels of the ROIs searched (0 when the plan was the full frame).
    pub roi_area_px: u64,
}

/// The front-end of one camera: owns the detector (not `Send`: one per thread) and the stats.
#[derive(Debug)]
pub struct Frontend {
    camera: PinholeRadtan,
    config: FrontendConfig,
    detector: Detector,
    /// The detector of coarse ROIs (edge strips), built when first needed.
    coarse: Option<Detector>,
    stats: FrontendStats,
}

impl Frontend {
    /// A front-end for `camera` (its intrinsics, distortion and image size).
    ///
    /// # Errors
    /// [`FrontendError::InvalidConfig`] for a bad value, [`FrontendError::Apriltag`] when the
    /// detector cannot be built.
    pub fn new(camera: PinholeRadtan, config: FrontendConfig) -> Result<Self> {
        if !(config.tag_size_m.is_finite() && config.tag_size_m > 0.0) {
            return Err(FrontendError::InvalidConfig(format!(
                "tag_size_m = {} (> 0)",
                config.tag_size_m
            )));
        }
        if !(config.pose.corner_sigma_px.is_finite() && config.pose.corner_sigma_px > 0.0) {
            return Err(FrontendError::InvalidConfig(format!(
                "pose.corner_sigma_px = {} (> 0)",
                config.pose.corner_sigma_px
            )));
        }
        let detector = Detector::new(config.detector.clone())?;
        Ok(Self {
            camera,
            config,
            detector,
            coarse: None,
            stats: FrontendStats::default(),
        })
    }

    /// The counts so far.
    pub fn stats(&self) -> &FrontendStats {
        &self.stats
    }

    /// The configuration.
    pub fn config(&self) -> &FrontendConfig {
        &self.config
    }

    /// The camera.
    pub fn camera(&self) -> &PinholeRadtan {
        &self.camera
    }

    /// Counts a frame that the caller could not even decode (unreadable or truncated file,
    /// empty image); the caller warns and goes on.
    pub fn skip_frame(&mut self) {
        self.stats.frames += 1;
        self.stats.frames_skipped += 1;
    }

    /// Processes one frame: detection over the whole image.
    ///
    /// # Errors
    /// [`FrontendError::WrongImageSize`] when the image does not match the camera (the frame is
    /// counted as skipped; the caller warns and goes on), [`FrontendError::OpenCv`] or
    /// [`FrontendError::Apriltag`] when a library call fails.
    pub fn process(&mut self, image: &GrayImage) -> Result<FrameOutput> {
        self.begin_frame(image)?;
        let detections = self.detect_full(image)?;
        self.measure_all(image, detections)
    }

    /// Processes one frame searching only `rois` (see [`crate::roi`]); the output is of the
    /// same kind as [`Frontend::process`]'s, with corners in full-image pixels.
    ///
    /// # Errors
    /// As [`Frontend::process`].
    pub fn process_rois(&mut self, image: &GrayImage, rois: &[Roi]) -> Result<FrameOutput> {
        self.begin_frame(image)?;
        let detections = self.detect_rois_cleaned(image, rois)?;
        self.measure_all(image, detections)
    }

    /// Processes one frame guided by the filter's `predictions` of every mapped tag in view:
    /// `planner` chooses ROIs or the full frame, and when a tag expected in its ROI is not
    /// found (and [`crate::RoiConfig::retry_missing`]), the frame is searched again in full.
    /// The frame counts once in the stats.
    ///
    /// # Errors
    /// As [`Frontend::process`].
    pub fn process_guided(
        &mut self,
        image: &GrayImage,
        planner: &mut RoiPlanner,
        predictions: &[Candidate],
    ) -> Result<GuidedFrame> {
        self.begin_frame(image)?;
        let (width, height) = (image.width(), image.height());
        let plan = planner.plan(predictions, width, height);
        let (detections, full_frame) = match &plan {
            Plan::FullFrame(reason) => {
                let detections = self.detect_full(image)?;
                planner.record(&plan, predictions, &detections, width, height);
                (detections, Some(*reason))
            }
            Plan::Rois(rois) => {
                let detections = self.detect_rois_cleaned(image, rois)?;
                let missed = planner.record(&plan, predictions, &detections, width, height);
                if missed && planner.config().retry_missing {
                    let retry = Plan::FullFrame(FullFrameReason::MissedTag);
                    let detections = self.detect_full(image)?;
                    planner.record(&retry, predictions, &detections, width, height);
                    (detections, Some(FullFrameReason::MissedTag))
                } else {
                    (detections, None)
                }
            }
        };
        let roi_area_px = match &plan {
            Plan::Rois(rois) => rois.iter().map(Roi::area).sum(),
            Plan::FullFrame(_) => 0,
        };
        Ok(GuidedFrame {
            output: self.measure_all(image, detections)?,
            full_frame,
            roi_area_px,
        })
    }

    /// The detector over the whole image, and over each cleaned image ([`Frontend::cleaned`]),
    /// keeping the tags only a cleaned image gave ([`with_cleaned`]).
    fn detect_full(&mut self, image: &GrayImage) -> Result<Vec<Detection>> {
        let mut found = self.detector.detect(image)?;
        for other in self.cleaned(image) {
            let more = self.detector.detect(&other)?;
            found = with_cleaned(found, more);
        }
        Ok(found)
    }

    /// The cleaned versions of `image` the detector also runs on: its opening
    /// (`despeckle_radius_px`) and its division by the local white level
    /// (`flatten_radius_px`), each when set.
    fn cleaned(&self, image: &GrayImage) -> Vec<GrayImage> {
        let mut out = Vec::new();
        if self.config.despeckle_radius_px > 0 {
            out.push(image.opened(self.config.despeckle_radius_px));
        }
        if self.config.flatten_radius_px > 0 {
            out.push(image.normalised(self.config.flatten_radius_px));
        }
        out
    }

    /// [`Frontend::detect_rois`], and also over each cleaned image ([`Frontend::cleaned`]).
    fn detect_rois_cleaned(&mut self, image: &GrayImage, rois: &[Roi]) -> Result<Vec<Detection>> {
        let mut found = self.detect_rois(image, rois)?;
        for other in self.cleaned(image) {
            let more = self.detect_rois(&other, rois)?;
            found = with_cleaned(found, more);
        }
        Ok(found)
    }

    /// [`detect_in_rois`] with this front-end's detector, and a coarse one of the regions'
    /// decimation (the detector's settings otherwise).
    fn detect_rois(&mut self, image: &GrayImage, rois: &[Roi]) -> Result<Vec<Detection>> {
        if let Some(decimate) = rois.iter().map(|r| r.decimate).find(|&d| d > 1) {
            let factor = decimate as f32;
            if self
                .coarse
                .as_ref()
                .is_none_or(|c| c.config().quad_decimate != factor)
            {
                self.coarse = Some(Detector::new(DetectorConfig {
                    quad_decimate: factor,
                    ..self.config.detector.clone()
                })?);
            }
        }
        detect_in_rois(&mut self.detector, self.coarse.as_mut(), image, rois)
    }

    /// Checks the size and counts the frame.
    fn begin_frame(&mut self, image: &GrayImage) -> Result<()> {
        if (image.width(), image.height()) != (self.camera.width, self.camera.height) {
            self.skip_frame();
            return Err(FrontendError::WrongImageSize {
                width: image.width(),
                height: image.height(),
                expected_width: self.camera.width,
                expected_height: self.camera.height,
            });
        }
        self.stats.frames += 1;
        Ok(())
    }

    /// Every detection of a frame through the tests, counted.
    fn measure_all(
        &mut self,
        image: &GrayImage,
        detections: Vec<Detection>,
    ) -> Result<FrameOutput> {
        self.stats.detections += detections.len() as u64;
        let mut output = FrameOutput::default();
        for detection in detections {
            match self.measure(image, &detection)? {
                Ok(measurement) => {
                    self.stats.accepted += 1;
                    output.accepted.push(measurement);
                }
                Err(reason) => {
                    self.stats.record_rejection(reason);
                    output.rejected.push((detection, reason));
                }
            }
        }
        Ok(output)
    }

    /// One detection through the tests: the measurement, or why it was rejected.
    fn measure(
        &self,
        image: &GrayImage,
        detection: &Detection,
    ) -> Result<std::result::Result<TagMeasurement, RejectReason>> {
        let rejection = &self.config.rejection;
        let edge = || rejection.check_edge(detection, self.camera.width, self.camera.height);
        if let Some(reason) = rejection.check_detection(detection).or_else(edge) {
            return Ok(Err(reason));
        }
        let corners = refine_corners(image, &detection.corners, &self.config.subpix)?;
        let undistorted_corners = undistort_corners(&self.camera, &corners)?;
        let pose = estimate_tag_pose(
            &self.camera,
            &corners,
            self.config.tag_size_m,
            &self.config.pose,
        )?;
        let Some(pose) = pose else {
            return Ok(Err(RejectReason::NoPose));
        };
        if let Some(reason) = rejection.check_reprojection(pose.best.reprojection_rms_px) {
            return Ok(Err(reason));
        }
        Ok(Ok(TagMeasurement {
            detection: *detection,
            corners,
            undistorted_corners,
            pose,
        }))
    }
}

/// `raw`'s detections, and those of `cleaned` (a cleaned image's) that no raw detection of the same id lies on
/// (centres closer than half the tag's shortest side), in the detector's order (id, then
/// centre).
fn with_cleaned(raw: Vec<Detection>, cleaned: Vec<Detection>) -> Vec<Detection> {
    let mut out = raw;
    let extra: Vec<Detection> = cleaned
        .into_iter()
        .filter(|o| {
            !out.iter().any(|d| {
                d.id == o.id
                    && (d.centre - o.centre).norm() < 0.5 * d.min_side_px().min(o.min_side_px())
            })
        })
        .collect();
    out.extend(extra);
    out.sort_by(|a, b| {
        a.id.0
            .cmp(&b.id.0)
            .then(a.centre.x.total_cmp(&b.centre.x))
            .then(a.centre.y.total_cmp(&b.centre.y))
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The library's synthetic tag (160 px black square centred in 400x400).
    fn synthetic() -> GrayImage {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/data/external/apriltag-c-test/synth_tag0_x20_400x400.pgm"
        );
        GrayImage::open(std::path::Path::new(path)).expect("regression data present")
    }

    /// A distortion-free 400x400 camera with f = 400 px: the 160 px tag of side 0.25 m is then
    /// 0.625 m straight ahead.
    fn camera() -> PinholeRadtan {
        PinholeRadtan {
            width: 400,
            height: 400,
            fx: 400.0,
            fy: 400.0,
            cx: 200.0,
            cy: 200.0,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
        }
    }

    #[test]
    fn synthetic_tag_is_accepted_with_its_pose() {
        let mut frontend = Frontend::new(camera(), FrontendConfig::default()).expect("valid");
        let out = frontend.process(&synthetic()).expect("processes");
        let [tag] = out.accepted.as_slice() else {
            panic!("one accepted tag: {out:?}")
        };
        let t = tag.pose.best.camera_from_tag.translation;
        // 0.25 m * 400 px / 160 px = 0.625 m; the corners are within 0.02 px of exact, i.e.
        // 1e-4 relative, so depth within 1 mm.
        assert!((t.z - 0.625).abs() < 1e-3, "{t}");
        assert!(t.x.abs() < 1e-3 && t.y.abs() < 1e-3, "{t}");
        // Upright tag facing the camera: camera_from_tag is (near) the identity rotation.
        assert!(tag.pose.best.camera_from_tag.rotation.angle() < 0.01);
        let stats = frontend.stats();
        assert_eq!((stats.frames, stats.detections, stats.accepted), (1, 1, 1));
    }

    #[test]
    fn rejections_and_skipped_frames_are_counted() {
        let config = FrontendConfig {
            rejection: RejectionConfig {
                min_side_px: 200.0,
                ..RejectionConfig::default()
            },
            ..FrontendConfig::default()
        };
        let mut frontend = Frontend::new(camera(), config).expect("valid");
        let out = frontend.process(&synthetic()).expect("processes");
        assert!(out.accepted.is_empty());
        assert_eq!(out.rejected.len(), 1);
        assert_eq!(out.rejected[0].1, RejectReason::TooSmall);

        let wrong = GrayImage::from_fn(640, 480, |_, _| 0).expect("non-empty");
        assert!(matches!(
            frontend.process(&wrong),
            Err(FrontendError::WrongImageSize { .. })
        ));
        frontend.skip_frame();
        let stats = frontend.stats();
        assert_eq!(stats.frames, 3);
        assert_eq!(stats.frames_skipped, 2);
        assert_eq!(stats.rejected(RejectReason::TooSmall), 1);
        assert_eq!(stats.rejected_total(), 1);
    }

    #[test]
    fn bad_config_is_refused() {
        let config = FrontendConfig {
            tag_size_m: 0.0,
            ..FrontendConfig::default()
        };
        assert!(matches!(
            Frontend::new(camera(), config),
            Err(FrontendError::InvalidConfig(_))
        ));
    }
}
