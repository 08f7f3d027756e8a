//! Data association of a robot's frames against its filter, and the filter a run makes for a
//! robot.

use std::collections::BTreeMap;

use nekton_dataset::{
    AssociationRow, AssociationTarget, DetectionRow, LandmarkKey, Nanos, PredictionRow, TagId,
};
use nekton_frontend::{
    AssociationConfig, Candidate, Method, Observed, Target, associate, innovation_covariance,
};
use nekton_geom::MapKey;
use nekton_seif::backend::TagObservation;
use nekton_seif::measure::CameraRig;
use nekton_seif::stepper::{self};
use nekton_seif::{Backend, Ekf, Recovery, Seif, SeifConfig, Sparsification};

use crate::detection::*;
use crate::input::*;
use crate::options::*;
use crate::predict::predict;

/// The landmark keys of one filter's map: each key's tag id and, for the keys an associator
/// created, the robot whose associator did. A robot's own filter has one; central mode's joint
/// map has one that every robot's associator borrows in turn.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct KeyBook {
    tag_of_key: BTreeMap<MapKey, u32>,
    owner_of_key: BTreeMap<MapKey, String>,
    /// The keys' tag ids without the retired keys ([`KeyBook::retire`]): what association sees.
    live: BTreeMap<MapKey, u32>,
}

impl KeyBook {
    /// The next free key (keys are handed out densely from 0).
    pub fn next_key(&self) -> MapKey {
        MapKey(index_u32(self.tag_of_key.len()))
    }

    /// Adds the next free key for a landmark carrying `tag_id`, created by `owner` (`None` for
    /// a landmark imported from another robot's map); returns the key.
    pub fn add(&mut self, tag_id: u32, owner: Option<&str>) -> MapKey {
        let key = self.next_key();
        self.tag_of_key.insert(key, tag_id);
        self.live.insert(key, tag_id);
        if let Some(owner) = owner {
            self.owner_of_key.insert(key, owner.to_owned());
        }
        key
    }

    /// The tag id of `key`.
    pub fn tag_of(&self, key: MapKey) -> Option<u32> {
        self.tag_of_key.get(&key).copied()
    }

    /// The robot whose associator created `key`.
    pub fn owner_of(&self, key: MapKey) -> Option<&str> {
        self.owner_of_key.get(&key).map(String::as_str)
    }

    /// Every key's tag id but the retired ones': the landmarks association may predict.
    pub fn tags(&self) -> &BTreeMap<MapKey, u32> {
        &self.live
    }

    /// Retires `key`: its landmark stays in the filter (coupled to nothing) but is no longer
    /// predicted, matched, sent or written (a team member's import whose alignment was
    /// revoked). Its key is not handed out again.
    pub fn retire(&mut self, key: MapKey) {
        self.live.remove(&key);
    }

    /// Whether `key` was retired ([`KeyBook::retire`]).
    pub fn retired(&self, key: MapKey) -> bool {
        self.tag_of_key.contains_key(&key) && !self.live.contains_key(&key)
    }
}

/// Data association of one robot's frames against a filter, and what it decided. The filter's
/// keys are in a [`KeyBook`] lent to [`Associator::observe`].
pub struct Associator {
    robot: String,
    method: Method,
    cfg: AssociationConfig,
    corner_px: f64,
    tag_size: f64,
    /// Every detection seen so far (detections.csv).
    pub detections: Vec<DetectionRow>,
    /// Every decision so far (associations.csv).
    pub associations: Vec<AssociationRow>,
    /// Every prediction so far (predictions.csv), when the options ask for them.
    pub predictions: Option<Vec<PredictionRow>>,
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
            detections: Vec::new(),
            associations: Vec::new(),
            predictions: opts.predictions.then(Vec::new),
        }
    }

    /// Side of the tags, metres.
    pub fn tag_size(&self) -> f64 {
        self.tag_size
    }

    /// Associates frame `(t, dets)` against `backend`'s prediction of the landmarks in `book`
    /// (which gains a key per new landmark); returns the observations for the filter and
    /// records every decision. An existing key is named in associations.csv by the robot that
    /// created it (this one when the book does not say: an import).
    pub fn observe(
        &mut self,
        book: &mut KeyBook,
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
        let predictor = predict(backend, rig, book.tags(), &observed, self.tag_size);
        if let Some(rows) = &mut self.predictions {
            rows.extend(prediction_rows(
                t,
                &predictor.candidates,
                self.corner_px,
                |key| LandmarkKey {
                    robot: book.owner_of(key).unwrap_or(&self.robot).to_owned(),
                    index: key.0,
                },
            ));
        }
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
                    let robot = book.owner_of(key).unwrap_or(&self.robot);
                    target[k] = (
                        AssociationTarget::Existing(LandmarkKey {
                            robot: robot.to_owned(),
                            index: key.0,
                        }),
                        d.score,
                    );
                    key
                }
                Target::New => {
                    let key = book.add(det.tag_id, Some(&self.robot));
                    target[k] = (AssociationTarget::New(key.0), d.score);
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
                detection: index_u32(k),
                landmark_key,
                method: self.method.as_str().to_owned(),
                score,
            });
        }
        observations
    }
}

/// `predictions.csv` rows of one frame: each candidate's predicted corners and the innovation
/// covariance the gate uses ([`innovation_covariance`], as association forms it). A candidate with a non-finite prediction is left out: association cannot gate on it
/// either.
fn prediction_rows(
    t: u64,
    candidates: &[Candidate],
    corner_px: f64,
    key_of: impl Fn(MapKey) -> LandmarkKey,
) -> Vec<PredictionRow> {
    candidates
        .iter()
        .filter_map(|c| {
            let s = innovation_covariance(c, corner_px);
            let finite = s.iter().all(|v| v.is_finite())
                && c.predicted
                    .iter()
                    .all(|p| p.x.is_finite() && p.y.is_finite());
            finite.then(|| PredictionRow {
                timestamp: Nanos(t),
                landmark_key: key_of(c.key),
                tag_id: TagId(c.tag_id),
                corners: c.predicted,
                innovation_covariance: s,
            })
        })
        .collect()
}

/// A robot's navigation filter, as the options say ([`make_filter`]).
pub fn make_backend(opts: &RunOptions, data: &RobotData) -> Box<dyn Backend + Send> {
    make_filter(opts, data, FilterRole::Navigation)
}

/// What a robot's filter is for: it picks the SEIF's mean recovery ([`seif_config`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FilterRole {
    /// The filter the robot navigates and associates with (its trajectory and map are the
    /// run's results).
    Navigation,
    /// A team member's own-map filter, read only by the summaries it sends.
    OwnMap,
}

/// Sweeps per frame of a SEIF own-map filter's relaxation (the navigation filter's default is
/// 2). An own-map filter is read only by its summaries, each an exact solve of its whole state
/// (mean and every marginal, every `summary_period`: 5 s, 50 frames, for a map of up to 500
/// landmarks, up to 20 s for a larger one: `TeamConfig::summary_period_for`), so its per-frame means
/// serve only its own linearisation and sparsification; the propagating sweeps, which carry a
/// frame's update into the rest of the map, are left to that solve. A SEIF frame relaxes before
/// and after sparsification; with one sweep the second is skipped (its right-hand side is
/// zero). Measured on team-8 (1 800 s, labels, docs/seif.md "Merge slots"): 8% less wall time,
/// joint ATE, DA F1 and map RMSE within the spread of the label-noise seeds. ESEIF keeps its
/// two: its frame relaxes once, so one sweep saved only 3% of its CPU, and made 2 wrong merge
/// pairs of 9 153 on team-8 where it had made none.
pub const OWN_MAP_SWEEPS: usize = 1;

/// The SEIF settings of a run's filter in `role` (`sparsification` as the back-end asks).
pub fn seif_config(
    opts: &RunOptions,
    sparsification: Sparsification,
    role: FilterRole,
) -> SeifConfig {
    let default = SeifConfig::default();
    let recovery = match (role, sparsification, default.recovery) {
        (
            FilterRole::OwnMap,
            Sparsification::Seif,
            Recovery::Relaxation {
                landmarks_per_sweep,
                ..
            },
        ) => Recovery::Relaxation {
            sweeps: OWN_MAP_SWEEPS,
            landmarks_per_sweep,
        },
        (_, _, recovery) => recovery,
    };
    let refresh_frames = match sparsification {
        Sparsification::Eseif => nekton_seif::seif::ESEIF_REFRESH_FRAMES,
        _ => default.refresh_frames,
    };
    SeifConfig {
        sparsification,
        max_active: opts.max_active,
        recovery,
        refresh_frames,
        ..default
    }
}

/// The filter for one robot of a run in `role`.
pub fn make_filter(
    opts: &RunOptions,
    data: &RobotData,
    role: FilterRole,
) -> Box<dyn Backend + Send> {
    let (nav, p0) =
        stepper::initial_state(&data.first_imu, data.depth.first().map(|d| d.1), &data.cfg);
    filter_at(opts, role, nav, &p0)
}

/// The filter of `opts.backend` in `role`, started at `nav` with covariance `p0` (15 × 15).
pub fn filter_at(
    opts: &RunOptions,
    role: FilterRole,
    nav: nekton_seif::NavState,
    p0: &nalgebra::DMatrix<f64>,
) -> Box<dyn Backend + Send> {
    let sparsification = match opts.backend {
        BackendKind::Seif => Sparsification::Seif,
        BackendKind::Eseif => Sparsification::Eseif,
        BackendKind::Ekf => return Box::new(Ekf::new(nav, p0)),
    };
    Box::new(Seif::new(seif_config(opts, sparsification, role), nav, p0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A SEIF own-map filter relaxes with [`OWN_MAP_SWEEPS`] sweeps, the navigation filter and
    /// an ESEIF own-map filter with the default; everything else (ESEIF's refresh, the active
    /// bound) is the same for both roles.
    #[test]
    fn an_own_map_filter_differs_from_the_navigation_filter_only_in_its_sweeps() {
        let opts = RunOptions {
            max_active: 7,
            ..RunOptions::default()
        };
        let Recovery::Relaxation {
            sweeps: default_sweeps,
            ..
        } = SeifConfig::default().recovery
        else {
            panic!("the default recovery is relaxation");
        };
        assert!(OWN_MAP_SWEEPS < default_sweeps);
        for sparsification in [Sparsification::Seif, Sparsification::Eseif] {
            let nav = seif_config(&opts, sparsification, FilterRole::Navigation);
            let own = seif_config(&opts, sparsification, FilterRole::OwnMap);
            assert_eq!(nav.recovery, SeifConfig::default().recovery);
            let Recovery::Relaxation {
                landmarks_per_sweep,
                ..
            } = nav.recovery
            else {
                panic!("the default recovery is relaxation");
            };
            let own_sweeps = match sparsification {
                Sparsification::Seif => OWN_MAP_SWEEPS,
                _ => default_sweeps,
            };
            assert_eq!(
                own.recovery,
                Recovery::Relaxation {
                    sweeps: own_sweeps,
                    landmarks_per_sweep,
                }
            );
            assert_eq!(
                SeifConfig {
                    recovery: nav.recovery,
                    ..own
                },
                nav
            );
            assert_eq!(nav.max_active, 7);
            assert_eq!(nav.sparsification, sparsification);
            assert_eq!(
                nav.refresh_frames,
                match sparsification {
                    Sparsification::Eseif => nekton_seif::seif::ESEIF_REFRESH_FRAMES,
                    _ => 0,
                }
            );
        }
    }

    /// Keys are handed out densely whoever adds them; an import has a tag but no owner.
    #[test]
    fn a_key_book_hands_out_dense_keys_and_remembers_their_creators() {
        let mut book = KeyBook::default();
        assert_eq!(book.add(7, Some("auv0")), MapKey(0));
        assert_eq!(book.add(7, None), MapKey(1));
        assert_eq!(book.add(9, Some("auv1")), MapKey(2));
        assert_eq!(book.next_key(), MapKey(3));
        assert_eq!(
            (
                book.tag_of(MapKey(0)),
                book.tag_of(MapKey(1)),
                book.tag_of(MapKey(2))
            ),
            (Some(7), Some(7), Some(9))
        );
        assert_eq!(book.tag_of(MapKey(3)), None);
        assert_eq!(book.owner_of(MapKey(0)), Some("auv0"));
        assert_eq!(book.owner_of(MapKey(1)), None, "an import");
        assert_eq!(book.owner_of(MapKey(2)), Some("auv1"));
        assert_eq!(book.tags().len(), 3);
    }
}
