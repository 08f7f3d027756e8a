//! Data association of a robot's frames against its filter, and the filter a run makes for a
//! robot.

use std::collections::BTreeMap;

use nekton_dataset::{AssociationRow, AssociationTarget, DetectionRow, LandmarkKey, Nanos};
use nekton_frontend::{AssociationConfig, Method, Observed, Target, associate};
use nekton_seif::backend::TagObservation;
use nekton_seif::measure::CameraRig;
use nekton_seif::pipeline::{self};
use nekton_seif::{Backend, Ekf, Seif, SeifConfig, Sparsification};

use crate::detection::*;
use crate::input::*;
use crate::options::*;
use crate::predict::predict;

/// Data association of one robot's frames against its filter, and what it decided.
pub struct Associator {
    robot: String,
    method: Method,
    cfg: AssociationConfig,
    corner_px: f64,
    tag_size: f64,
    /// Tag id of every landmark key the filter has (own and imported).
    pub tag_of_key: BTreeMap<u32, u32>,
    /// The robot that created a key, where it is not this one (a joint map shared by several
    /// robots' associators in central mode); names the key in associations.csv.
    pub owner_of_key: BTreeMap<u32, String>,
    /// Every detection seen so far (detections.csv).
    pub detections: Vec<DetectionRow>,
    /// Every decision so far (associations.csv).
    pub associations: Vec<AssociationRow>,
}

impl Associator {
    /// An associator for `robot` with the options' method; `corner_px` is the corner noise the
    /// gates assume, `tag_size` the tags' side in metres.
    pub fn new(robot: &str, opts: &RunOptions, corner_px: f64, tag_size: f64) -> Self {
        Self {
            robot: robot.to_owned(),
            method: opts.association.method(),
            cfg: AssociationConfig::default(),
            corner_px,
            tag_size,
            tag_of_key: BTreeMap::new(),
            owner_of_key: BTreeMap::new(),
            detections: Vec::new(),
            associations: Vec::new(),
        }
    }

    /// Side of the tags, metres.
    pub fn tag_size(&self) -> f64 {
        self.tag_size
    }

    /// The next free landmark key.
    pub fn next_key(&self) -> u32 {
        self.tag_of_key.len() as u32
    }

    /// Associates frame `(t, dets)` against `backend`'s prediction; returns the observations
    /// for the filter and records every decision.
    pub fn observe(
        &mut self,
        rig: &CameraRig,
        t: u64,
        dets: &[Detected],
        backend: &mut dyn Backend,
    ) -> Vec<TagObservation> {
        let accepted: Vec<usize> = (0..dets.len())
            .filter(|&k| dets[k].pose.is_some())
            .collect();
        let observed: Vec<Observed> = accepted
            .iter()
            .map(|&k| Observed {
                tag_id: dets[k].tag_id,
                corners: dets[k].corners,
            })
            .collect();
        let predictor = predict(backend, rig, &self.tag_of_key, &observed, self.tag_size);
        let decisions = associate(
            self.method,
            &observed,
            &predictor,
            self.corner_px,
            &self.cfg,
        );
        let mut target: Vec<(AssociationTarget, f64)> =
            vec![(AssociationTarget::Reject, 0.0); dets.len()];
        let mut observations = Vec::new();
        for d in decisions {
            let k = accepted[d.detection];
            let det = &dets[k];
            let key = match d.target {
                Target::Existing(key) => {
                    let robot = self.owner_of_key.get(&key).unwrap_or(&self.robot);
                    target[k] = (
                        AssociationTarget::Existing(LandmarkKey {
                            robot: robot.clone(),
                            index: key,
                        }),
                        d.score,
                    );
                    key
                }
                Target::New => {
                    let key = self.next_key();
                    self.tag_of_key.insert(key, det.tag_id);
                    self.owner_of_key.insert(key, self.robot.clone());
                    target[k] = (AssociationTarget::New(key), d.score);
                    key
                }
                Target::Reject => {
                    target[k] = (AssociationTarget::Reject, d.score);
                    continue;
                }
            };
            if let Some((pose, cov)) = det.pose {
                observations.push(TagObservation {
                    key,
                    size_m: self.tag_size,
                    corners: det.corners,
                    camera_from_tag: pose,
                    camera_from_tag_cov: cov,
                });
            }
        }
        self.detections.extend(detection_rows(t, dets));
        for (k, (landmark_key, score)) in target.into_iter().enumerate() {
            self.associations.push(AssociationRow {
                timestamp: Nanos(t),
                detection: k as u32,
                landmark_key,
                method: self.method.as_str().to_owned(),
                score,
            });
        }
        observations
    }
}

/// A filter for one robot, as the options say.
pub fn make_backend(opts: &RunOptions, data: &RobotData) -> Box<dyn Backend + Send> {
    let (nav, p0) =
        pipeline::initial_state(&data.first_imu, data.depth.first().map(|d| d.1), &data.cfg);
    let seif_cfg = |sparsification| SeifConfig {
        sparsification,
        max_active: opts.max_active,
        ..SeifConfig::default()
    };
    match opts.backend {
        BackendKind::Seif => Box::new(Seif::new(seif_cfg(Sparsification::Seif), nav, &p0)),
        BackendKind::Eseif => Box::new(Seif::new(seif_cfg(Sparsification::Eseif), nav, &p0)),
        BackendKind::Ekf => Box::new(Ekf::new(nav, &p0)),
    }
}
