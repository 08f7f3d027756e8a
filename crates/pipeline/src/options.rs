//! The settings of a run: which front-end, association, filter and team mode.

use nekton_frontend::Method;

use crate::error::{Error, Result};

/// Which front-end produces the tag measurements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrontendKind {
    /// AprilTag detection on the images.
    Apriltag,
    /// The exact corner labels plus Gaussian pixel noise (no images needed).
    Labels,
}

impl FrontendKind {
    /// The name RESULTS/manifest.json gives it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Apriltag => "apriltag",
            Self::Labels => "labels",
        }
    }
}

/// Which estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendKind {
    /// Sparse extended information filter.
    Seif,
    /// Exactly sparse extended information filter.
    Eseif,
    /// Dense EKF baseline.
    Ekf,
}

impl BackendKind {
    /// The name RESULTS/manifest.json gives it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Seif => "seif",
            Self::Eseif => "eseif",
            Self::Ekf => "ekf",
        }
    }
}

/// How detections are associated with landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AssociationKind {
    /// Trust tag ids (wrong when ids repeat): the naive baseline, not the default.
    Id,
    /// Id plus χ² 99% gating of the predicted corners, nearest compatible.
    Nn,
    /// Joint compatibility branch and bound over each frame's detections (the default: ids are
    /// evidence, not proof, and one frame's detections are matched jointly).
    Jcbb,
}

impl AssociationKind {
    pub(crate) fn method(self) -> Method {
        match self {
            Self::Id => Method::Id,
            Self::Nn => Method::Nn,
            Self::Jcbb => Method::Jcbb,
        }
    }

    /// The name RESULTS/manifest.json gives it.
    pub fn name(self) -> &'static str {
        self.method().as_str()
    }
}

/// Settings of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// Where the tag measurements come from.
    pub frontend: FrontendKind,
    /// The estimator of each robot (central mode always runs one joint EKF).
    pub backend: BackendKind,
    /// How detections are matched with landmarks.
    pub association: AssociationKind,
    /// Corner noise added by the labels front-end, pixels.
    pub label_noise_px: f64,
    /// Seed of the labels front-end's noise.
    pub seed: u64,
    /// SEIF/ESEIF active-set bound.
    pub max_active: usize,
    /// Tag size override, metres (default: the dataset's scenario.toml `tags.size_m`).
    pub tag_size_m: Option<f64>,
    /// How the robots work together.
    pub mode: ModeKind,
    /// How a receiver matches another robot's landmarks.
    pub merge: MergeKind,
    /// Map frames from the scenario's start poses instead of estimated alignments.
    pub known_initial_poses: bool,
    /// Fault injection: fraction of delivered packets with a corrupted byte.
    pub corrupt_rate: f64,
    /// Accept alignments that the ambiguity ratio and the chance test would refuse (pairwise
    /// consistency, the conflict test and the revocation of contradicted links stay): for
    /// studying false merges, never for a survey (docs/merge.md).
    pub permissive_alignment: bool,
    /// Prediction-guided AprilTag detection (regions of interest around the filter's predicted
    /// corners; full frame periodically and when the prediction is poor).
    pub roi: bool,
    /// AprilTag front-end: also detect on the image's grey opening of this radius, pixels
    /// (marine snow removed; `nekton_frontend::FrontendConfig::despeckle_radius_px`), in
    /// 0..=4; 0 = off.
    pub despeckle_px: u32,
    /// AprilTag front-end: also detect on the image divided by its local white level over a
    /// square of this radius, pixels (caustics divided out;
    /// `nekton_frontend::FrontendConfig::flatten_radius_px`), in 0..=16; 0 = off.
    pub flatten_px: u32,
    /// Central mode: apply the formation coupling (where the scenario flies a formation).
    pub coupling: bool,
    /// Central mode: spread of the formation error, metres.
    pub coupling_sigma_m: f64,
    /// Benchmarking: wall-time budget of the run from its start, seconds; once spent, the
    /// filters process no more frames and the results cover the frames processed.
    pub time_budget_s: Option<f64>,
    /// Write each robot's `predictions.csv`: every landmark the associator predicted for a
    /// frame, with the innovation covariance its gate used (what a viewer draws as the
    /// predicted corners and their gates). Off by default: it is for looking at a run.
    pub predictions: bool,
    /// Central mode on a recorded dataset: fuse each robot's range–bearing readings of the
    /// other robots as joint factors (off: they are counted and not used).
    pub robot_readings: bool,
}

/// The spread of the formation error central mode assumes by default, metres.
pub const DEFAULT_COUPLING_SIGMA_M: f64 = 0.3;

/// The `nekton run` defaults.
impl Default for RunOptions {
    fn default() -> Self {
        Self {
            frontend: FrontendKind::Apriltag,
            backend: BackendKind::Eseif,
            association: AssociationKind::Jcbb,
            label_noise_px: 0.5,
            seed: 0,
            max_active: 10,
            tag_size_m: None,
            mode: ModeKind::Decentral,
            merge: MergeKind::Geometric,
            known_initial_poses: false,
            corrupt_rate: 0.0,
            permissive_alignment: false,
            roi: false,
            despeckle_px: 0,
            flatten_px: 0,
            coupling: true,
            coupling_sigma_m: DEFAULT_COUPLING_SIGMA_M,
            time_budget_s: None,
            predictions: false,
            robot_readings: false,
        }
    }
}

/// How the robots work together.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeKind {
    /// Each robot its own filter; map summaries exchanged over the acoustic links and merged.
    Decentral,
    /// Each robot alone: no messages, no merges.
    Alone,
    /// Each robot on its motion model alone (no measurement updates): the baseline a
    /// recorded dataset's table starts from.
    DeadReckoning,
    /// The reference: one joint EKF over all robots and one map, every measurement at once
    /// (known initial poses), with the formation coupling where the scenario flies one.
    Central,
}

/// How a receiver matches another robot's landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MergeKind {
    /// Id matches verified geometrically (RANSAC + Mahalanobis).
    Geometric,
    /// Trust tag ids (the naive baseline).
    Id,
}

impl ModeKind {
    /// The name RESULTS/manifest.json gives it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Decentral => "decentral",
            Self::Alone => "alone",
            Self::DeadReckoning => "dead-reckoning",
            Self::Central => "central",
        }
    }
}

impl MergeKind {
    /// The name RESULTS/manifest.json gives it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Geometric => "geometric",
            Self::Id => "id",
        }
    }
}

/// The largest time budget accepted, seconds: a week, longer than any run (and far from where
/// adding it to an `Instant` could overflow).
pub const MAX_BUDGET_S: f64 = 604_800.0;

/// A wall-time budget in seconds must be a finite number in [0, [`MAX_BUDGET_S`]] (0: stop
/// before the first frame); `name` names the setting in the error.
pub fn check_budget(name: &str, seconds: f64) -> Result<()> {
    if (0.0..=MAX_BUDGET_S).contains(&seconds) {
        Ok(())
    } else {
        Err(Error::BadInput(format!(
            "{name} = {seconds}: must be a number of seconds in [0, {MAX_BUDGET_S}]"
        )))
    }
}

/// A setting of [`RunOptions`] that can be out of range, for naming it in an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Setting {
    /// [`RunOptions::coupling_sigma_m`].
    CouplingSigma,
    /// [`RunOptions::corrupt_rate`].
    CorruptRate,
    /// [`RunOptions::label_noise_px`].
    LabelNoise,
    /// [`RunOptions::max_active`].
    MaxActive,
    /// [`RunOptions::tag_size_m`].
    TagSize,
    /// [`RunOptions::time_budget_s`].
    TimeBudget,
    /// [`RunOptions::roi`].
    Roi,
    /// [`RunOptions::mode`].
    Mode,
    /// [`RunOptions::despeckle_px`].
    Despeckle,
    /// [`RunOptions::flatten_px`].
    Flatten,
}

impl Setting {
    /// The field's name.
    pub fn field(self) -> &'static str {
        match self {
            Self::CouplingSigma => "coupling_sigma_m",
            Self::CorruptRate => "corrupt_rate",
            Self::LabelNoise => "label_noise_px",
            Self::MaxActive => "max_active",
            Self::TagSize => "tag_size_m",
            Self::TimeBudget => "time_budget_s",
            Self::Roi => "roi",
            Self::Mode => "mode",
            Self::Despeckle => "despeckle_px",
            Self::Flatten => "flatten_px",
        }
    }
}

/// The largest `--despeckle-px` (a 9 × 9 opening).
pub(crate) const MAX_DESPECKLE_PX: u32 = 4;
/// The largest `--flatten-px`.
pub(crate) const MAX_FLATTEN_PX: u32 = 16;

/// The front-end's cleaning radii in range: `despeckle_px` in 0..=[`MAX_DESPECKLE_PX`],
/// `flatten_px` in 0..=[`MAX_FLATTEN_PX`]; `name` names them in the error (`nekton run`'s flags,
/// the envelope grid's keys).
pub(crate) fn check_cleaning(
    name: impl Fn(Setting) -> &'static str,
    despeckle_px: u32,
    flatten_px: u32,
) -> Result<()> {
    for (setting, value, max) in [
        (Setting::Despeckle, despeckle_px, MAX_DESPECKLE_PX),
        (Setting::Flatten, flatten_px, MAX_FLATTEN_PX),
    ] {
        if value > max {
            return Err(Error::BadInput(format!(
                "{} = {value}: must be in 0..={max}",
                name(setting)
            )));
        }
    }
    Ok(())
}

/// A tag size, where given, must be a positive number of metres; `name` names it in the error.
pub fn check_tag_size(name: &str, tag_size_m: Option<f64>) -> Result<()> {
    if tag_size_m.is_some_and(|t| !(t.is_finite() && t > 0.0)) {
        return Err(Error::BadInput(format!(
            "{name}: must be a positive number of metres"
        )));
    }
    Ok(())
}

impl RunOptions {
    /// Checks every setting's range; the error names the field.
    pub fn validate(&self) -> Result<()> {
        self.validate_named(Setting::field)
    }

    /// [`RunOptions::validate`] with each setting called by `name` in the error (the command
    /// line names its flags).
    pub fn validate_named(&self, name: impl Fn(Setting) -> &'static str) -> Result<()> {
        let bad = |m: String| Err(Error::BadInput(m));
        if !(self.coupling_sigma_m.is_finite() && self.coupling_sigma_m > 0.0) {
            return bad(format!(
                "{} = {}: must be a positive number of metres",
                name(Setting::CouplingSigma),
                self.coupling_sigma_m
            ));
        }
        if !(0.0..=1.0).contains(&self.corrupt_rate) {
            return bad(format!(
                "{} = {}: must be in [0, 1]",
                name(Setting::CorruptRate),
                self.corrupt_rate
            ));
        }
        if !(self.label_noise_px.is_finite() && self.label_noise_px >= 0.0) {
            return bad(format!(
                "{} = {}: must be >= 0",
                name(Setting::LabelNoise),
                self.label_noise_px
            ));
        }
        if self.max_active == 0 {
            return bad(format!(
                "{} = 0: must be at least 1",
                name(Setting::MaxActive)
            ));
        }
        check_tag_size(name(Setting::TagSize), self.tag_size_m)?;
        check_cleaning(&name, self.despeckle_px, self.flatten_px)?;
        if let Some(b) = self.time_budget_s {
            check_budget(name(Setting::TimeBudget), b)?;
        }
        if self.roi && self.mode == ModeKind::Central {
            return bad(format!(
                "{} is not available with {} central (use decentral or alone)",
                name(Setting::Roi),
                name(Setting::Mode)
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_each_range_is_checked() {
        let ok = RunOptions::default();
        assert_eq!(ok.validate(), Ok(()));
        let cases: [(RunOptions, &str); 7] = [
            (
                RunOptions {
                    coupling_sigma_m: 0.0,
                    ..ok.clone()
                },
                "coupling_sigma_m",
            ),
            (
                RunOptions {
                    corrupt_rate: 1.5,
                    ..ok.clone()
                },
                "corrupt_rate",
            ),
            (
                RunOptions {
                    label_noise_px: f64::NAN,
                    ..ok.clone()
                },
                "label_noise_px",
            ),
            (
                RunOptions {
                    max_active: 0,
                    ..ok.clone()
                },
                "max_active",
            ),
            (
                RunOptions {
                    tag_size_m: Some(-1.0),
                    ..ok.clone()
                },
                "tag_size_m",
            ),
            (
                RunOptions {
                    time_budget_s: Some(f64::INFINITY),
                    ..ok.clone()
                },
                "time_budget_s",
            ),
            (
                RunOptions {
                    roi: true,
                    mode: ModeKind::Central,
                    ..ok
                },
                "roi",
            ),
        ];
        for (opts, field) in cases {
            let e = opts.validate().expect_err(field);
            assert!(e.is_bad_input(), "{field}");
            assert!(e.message().starts_with(field), "{field}: {e}");
        }
        let flag = |s: Setting| match s {
            Setting::MaxActive => "--max-active",
            Setting::Roi => "--roi",
            Setting::Mode => "--mode",
            Setting::Despeckle => "--despeckle-px",
            Setting::Flatten => "--flatten-px",
            _ => "--other",
        };
        let zero = RunOptions {
            max_active: 0,
            ..RunOptions::default()
        };
        assert_eq!(
            zero.validate_named(flag),
            Err(Error::BadInput(
                "--max-active = 0: must be at least 1".into()
            ))
        );
        let roi = RunOptions {
            roi: true,
            mode: ModeKind::Central,
            ..RunOptions::default()
        };
        assert_eq!(
            roi.validate_named(flag).unwrap_err().message(),
            "--roi is not available with --mode central (use decentral or alone)"
        );
        assert_eq!(check_tag_size("t", None), Ok(()));
        assert!(check_tag_size("t", Some(0.0)).is_err());
        assert_eq!(check_budget("b", 0.0), Ok(()));
        assert!(check_budget("b", -1.0).is_err());
    }
}
