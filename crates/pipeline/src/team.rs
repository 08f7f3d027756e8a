//! The robots of a run, together: each robot's filter stepped slot by slot through the link
//! log, and (in decentral mode) the team exchanging and merging map summaries between slots
//! (`crates/merge`). Results are expressed in each team's frame at the end.
//!
//! Determinism: between two slots the robots advance in parallel, each on its own data; the
//! exchange runs in robot order. RESULTS/ is the same at any thread count.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use anyhow::anyhow;
use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3};
use nekton_dataset::{
    AssociationRow, CommRecord, CovarianceRow, DatasetDir, DetectionRow, LandmarkKey,
    MapLandmarkRow, MergeRecord, Nanos, PredictionRow, TagId, TumRow,
};
use nekton_geom::{MapKey, Pose, UnionFind};
use nekton_merge::RobotIndex;
use nekton_merge::team::{
    CommEvent, LandmarkRef, MapEntry, Member, MergeMethod, MergeRecordOut, Team, TeamConfig,
    TeamFrame, TeamStats,
};
use nekton_merge::topology::{LinkRow, Topology};
use nekton_scenario::Scenario;
use nekton_seif::backend::TagObservation;
use nekton_seif::measure::CameraRig;
use nekton_seif::stepper::Stepper;
use nekton_seif::{Backend, PositionFusion};
use rayon::prelude::*;

use crate::association::{Associator, FilterRole, KeyBook, make_backend, make_filter};
use crate::detection::{Detected, detected};
use crate::error::bad_input;
use crate::input::RobotData;
use crate::observer::Observer;
use crate::options::{MergeKind, ModeKind, RunOptions};
use crate::text::count;
use crate::views::ViewLog;

/// What the team needs from the dataset besides each robot's data.
pub struct TeamInput {
    /// The link log, when there is a team to run.
    pub(crate) topology: Option<Topology>,
    pub(crate) config: TeamConfig,
}

impl TeamInput {
    /// Reads `comm/links.csv` and the comm settings (decentral mode with two or more robots).
    pub fn read(
        ds: &DatasetDir,
        opts: &RunOptions,
        scenario: Option<&Scenario>,
    ) -> crate::Result<Self> {
        Ok(Self::read_checked(ds, opts, scenario)?)
    }

    fn read_checked(
        ds: &DatasetDir,
        opts: &RunOptions,
        scenario: Option<&Scenario>,
    ) -> anyhow::Result<Self> {
        let mut config = TeamConfig {
            method: match opts.merge {
                MergeKind::Geometric => MergeMethod::Geometric,
                MergeKind::Id => MergeMethod::Id,
            },
            corruption_rate: opts.corrupt_rate,
            seed: opts.seed,
            ..TeamConfig::default()
        };
        if opts.permissive_alignment {
            config.align.max_chance = f64::INFINITY;
            config.align.ambiguity_ratio = f64::INFINITY;
        }
        let robots = ds.robots().to_vec();
        if opts.mode == ModeKind::Alone || robots.len() < 2 {
            return Ok(Self {
                topology: None,
                config,
            });
        }
        if let Some(s) = scenario {
            config.max_message_bytes = s.comm.max_message_bytes as usize;
            config.bandwidth_bps = s.comm.bandwidth_bps;
        }
        if opts.known_initial_poses {
            config.known_frames = Some(known_frames(ds, scenario)?);
        }
        let topology = read_topology(ds)?;
        Ok(Self {
            topology: Some(topology),
            config,
        })
    }
}

/// T_W_M of every robot's map frame from the scenario's starts (x, y, yaw; the map frame's z is
/// the surface), in the dataset's robot order.
pub(crate) fn known_frames(
    ds: &DatasetDir,
    scenario: Option<&Scenario>,
) -> anyhow::Result<Vec<Pose>> {
    let s = scenario.ok_or_else(|| {
        bad_input(anyhow!(
            "{}: known initial poses need the dataset's scenario.toml (robot starts)",
            ds.root().display()
        ))
    })?;
    ds.robots()
        .iter()
        .map(|name| {
            let r = s.robots.iter().find(|r| &r.name == name).ok_or_else(|| {
                bad_input(anyhow!(
                    "{}: scenario.toml has no [[robot]] named {name}",
                    ds.root().display()
                ))
            })?;
            let [x, y, _, yaw_deg] = r.start;
            Ok(Pose::new(
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()),
                Vector3::new(x, y, 0.0),
            ))
        })
        .collect()
}

/// `comm/links.csv` as the network topology.
pub(crate) fn read_topology(ds: &DatasetDir) -> anyhow::Result<Topology> {
    let rows: Vec<LinkRow> = ds
        .read_links()
        .map_err(bad_input)?
        .into_iter()
        .map(|r| LinkRow {
            t_ns: r.timestamp.0,
            from: r.from,
            to: r.to,
            range_m: r.range_m,
            strength: r.strength,
            delivered: r.delivered,
        })
        .collect();
    Topology::new(ds.robots().to_vec(), &rows)
        .map_err(|e| bad_input(anyhow!("{}: comm/links.csv: {e}", ds.root().display())))
}

/// Prediction-guided detection of one robot during the run (the detector is not `Send`, so
/// these stay on the thread that drives the robots).
pub(crate) struct Guided {
    frontend: nekton_frontend::Frontend,
    planner: nekton_frontend::RoiPlanner,
    ms: Vec<f64>,
    skipped: usize,
    full_frames: usize,
}

impl Guided {
    fn new(data: &RobotData, tag_size: f64, opts: &RunOptions) -> anyhow::Result<Self> {
        let config = nekton_frontend::FrontendConfig {
            tag_size_m: tag_size,
            despeckle_radius_px: opts.despeckle_px,
            flatten_radius_px: opts.flatten_px,
            ..nekton_frontend::FrontendConfig::default()
        };
        Ok(Self {
            frontend: nekton_frontend::Frontend::new(data.rig.camera, config)?,
            planner: nekton_frontend::RoiPlanner::new(nekton_frontend::RoiConfig::default())?,
            ms: Vec::new(),
            skipped: 0,
            full_frames: 0,
        })
    }

    /// Detects frame `i` of `data` around the filter's predictions of `book`'s landmarks.
    #[allow(clippy::too_many_arguments)]
    fn detect(
        &mut self,
        data: &RobotData,
        book: &KeyBook,
        tag_size: f64,
        i: usize,
        backend: &mut dyn Backend,
        observer: &dyn Observer,
    ) -> Vec<Detected> {
        let start = Instant::now();
        let predictions =
            crate::predict::predict_in_view(backend, &data.rig, book.tags(), tag_size);
        let result = nekton_frontend::GrayImage::open(&data.images[i]).and_then(|img| {
            self.frontend
                .process_guided(&img, &mut self.planner, &predictions.candidates)
        });
        let dets = match result {
            Ok(g) => {
                self.full_frames += usize::from(g.full_frame.is_some());
                detected(&g.output)
            }
            Err(e) => {
                observer.warning(&format!(
                    "{}: skipping frame {}: {e}",
                    data.name, data.per_frame[i].0
                ));
                self.frontend.skip_frame();
                self.skipped += 1;
                Vec::new()
            }
        };
        self.ms.push(start.elapsed().as_secs_f64() * 1e3);
        dets
    }
}

/// One robot's filters and association while the run goes.
pub(crate) struct RobotRun<'a> {
    pub(crate) data: &'a RobotData,
    /// Its filters and keys: what the team reads and writes ([`Member`]).
    pub(crate) filters: TeamFilters,
    /// The navigation filter's stepper.
    pub(crate) nav_step: Stepper<'a>,
    /// The own-map filter's (a team member's).
    pub(crate) own_step: Option<Stepper<'a>>,
    pub(crate) assoc: Associator,
    pub(crate) observations: Vec<Vec<TagObservation>>,
    pub(crate) observer: &'a dyn Observer,
}

/// A team member's filters, whatever its sensors: the navigation filter, the own-map filter,
/// their keys, and which landmarks it measured and imported. The team reads and writes it
/// through [`Member`].
pub(crate) struct TeamFilters {
    /// The filter it navigates with: own measurements plus fused summaries.
    pub(crate) nav: Box<dyn Backend + Send>,
    /// Its own map: the same measurements, nothing received (what it may send).
    pub(crate) own: Option<Box<dyn Backend + Send>>,
    /// The keys of its navigation filter (own landmarks and imports).
    pub(crate) book: KeyBook,
    /// Every landmark key its own measurements touched.
    pub(crate) observed: BTreeSet<MapKey>,
    pub(crate) imported: BTreeSet<MapKey>,
    /// The navigation map as last read ([`Member::nav_map`], an exact solve), until the filter
    /// next changes (a step, an import, a fusion). A second exact solve of the same Ω and ξ
    /// changes nothing (ξ is zero after the first), so reusing it is exact, and a slot then
    /// pays one solve per receiver instead of one per source it hears from.
    pub(crate) nav_map: Option<Vec<MapEntry>>,
    /// Side of an imported landmark (the tag size; 0 for a point).
    pub(crate) import_size_m: f64,
    /// Where its camera looked ([`Member::had_in_view`]).
    pub(crate) views: ViewLog,
}

impl TeamFilters {
    /// The filters of a robot (`own`: a team member's own-map filter).
    pub(crate) fn new(
        nav: Box<dyn Backend + Send>,
        own: Option<Box<dyn Backend + Send>>,
        import_size_m: f64,
        camera: Option<CameraRig>,
    ) -> Self {
        Self {
            nav,
            own,
            book: KeyBook::default(),
            observed: BTreeSet::new(),
            imported: BTreeSet::new(),
            nav_map: None,
            import_size_m,
            views: ViewLog::new(camera),
        }
    }

    /// Its navigation map at the end of the run, in its own map frame (an exact solve). Every
    /// key the filter holds came from its book ([`KeyBook::add`]); one that did not is a bug,
    /// an error rather than a landmark written with a made-up tag id.
    pub(crate) fn held_landmarks(&mut self) -> crate::Result<Vec<HeldLandmark>> {
        self.nav
            .landmarks()
            .into_iter()
            .filter(|(key, _, _)| !self.book.retired(*key))
            .map(|(key, pose, cov)| {
                Ok(HeldLandmark {
                    key,
                    tag_id: self.book.tag_of(key).ok_or_else(|| unbooked(key))?,
                    pose,
                    position_cov: cov.fixed_view::<3, 3>(0, 0).into_owned(),
                    observed: self.observed.contains(&key),
                    imported: self.imported.contains(&key),
                })
            })
            .collect()
    }

    /// The solver counters of its filters.
    pub(crate) fn solver_counts(&self) -> SolverCounts {
        SolverCounts::of(self.nav.as_ref())
            + self
                .own
                .as_ref()
                .map_or_else(SolverCounts::default, |own| SolverCounts::of(own.as_ref()))
    }

    fn entries(&self, landmarks: Vec<(MapKey, Pose, Matrix6<f64>)>) -> Vec<MapEntry> {
        landmarks
            .into_iter()
            .filter(|(key, _, _)| !self.book.retired(*key))
            .filter_map(|(key, pose, cov)| {
                Some(MapEntry {
                    key,
                    tag_id: self.book.tag_of(key)?,
                    pose,
                    position_cov: cov.fixed_view::<3, 3>(0, 0).into_owned(),
                })
            })
            .collect()
    }
}

impl<'a> RobotRun<'a> {
    /// Robot `d`'s filters (with the own-map filter when it is part of a team), stopping at
    /// `deadline`.
    pub(crate) fn new(
        d: &'a RobotData,
        opts: &RunOptions,
        tag_size: f64,
        teamwork: bool,
        deadline: Option<Instant>,
        observer: &'a dyn Observer,
    ) -> Self {
        RobotRun {
            data: d,
            filters: TeamFilters::new(
                make_backend(opts, d),
                teamwork.then(|| make_filter(opts, d, FilterRole::OwnMap)),
                tag_size,
                teamwork.then_some(d.rig),
            ),
            nav_step: stepper(d, deadline),
            own_step: teamwork.then(|| {
                let mut step = Stepper::new(d.cfg.imu, &d.imu, &d.depth, &d.times);
                // Only its map is read (summaries): its trajectory's covariance is not.
                step.without_pose_covariance();
                step
            }),
            assoc: Associator::new(&d.name, opts, d.cfg.noise.corner_px, tag_size),
            observations: Vec::new(),
            observer,
        }
    }

    pub(crate) fn advance(&mut self, until_ns: u64, mut guided: Option<&mut Guided>) {
        let Self {
            data,
            filters,
            nav_step,
            own_step,
            assoc,
            observations,
            observer,
        } = self;
        filters.nav_map = None;
        let TeamFilters {
            nav,
            own,
            book,
            observed,
            views,
            ..
        } = filters;
        let mut observe = |i: usize, b: &mut dyn Backend| {
            let (t, dets) = &data.per_frame[i];
            let o = match guided.as_deref_mut() {
                Some(g) => {
                    let found = g.detect(data, book, assoc.tag_size(), i, b, *observer);
                    assoc.observe(book, &data.rig, *t, &found, b)
                }
                None => assoc.observe(book, &data.rig, *t, dets, b),
            };
            observed.extend(o.iter().map(|x| x.key));
            observations.push(o.clone());
            o
        };
        nav_step.step_until(
            nav.as_mut(),
            &data.rig,
            &data.cfg,
            until_ns,
            &|f| observer.progress(&data.name, f),
            &mut observe,
        );
        if let (Some(filter), Some(step)) = (own, own_step) {
            // The own-map filter replays the navigation filter's frames: no further than it
            // went when its time budget stopped it.
            if nav_step.stopped_early() {
                step.set_frame_limit(nav_step.frames_done());
            }
            // Where the camera looked, as the own-map filter places it: fused information
            // (a false merge's included) never moves that estimate.
            let mut replay = |i: usize, b: &mut dyn Backend| {
                let o = observations[i].clone();
                views.record(
                    data.per_frame[i].0,
                    &b.nav().pose(),
                    o.iter().map(|x| x.camera_from_tag.translation.z),
                );
                o
            };
            step.step_until(
                filter.as_mut(),
                &data.rig,
                &data.cfg,
                until_ns,
                &|_| {},
                &mut replay,
            );
        }
    }
}

impl Member for TeamFilters {
    fn own_map(&mut self) -> Vec<MapEntry> {
        let landmarks = match &mut self.own {
            Some(filter) => filter.landmarks(),
            None => Vec::new(),
        };
        self.entries(landmarks)
    }

    fn nav_map(&mut self) -> Vec<MapEntry> {
        if let Some(map) = &self.nav_map {
            return map.clone();
        }
        let landmarks = self.nav.landmarks();
        let map = self.entries(landmarks);
        self.nav_map = Some(map.clone());
        map
    }

    fn nav_map_of_tags(&mut self, tag_ids: &BTreeSet<u32>) -> Vec<MapEntry> {
        if let Some(map) = &self.nav_map {
            return map
                .iter()
                .filter(|e| tag_ids.contains(&e.tag_id))
                .copied()
                .collect();
        }
        let keys: Vec<MapKey> = self
            .book
            .tags()
            .iter()
            .filter(|(_, t)| tag_ids.contains(t))
            .map(|(k, _)| *k)
            .collect();
        let landmarks = self.nav.landmarks_latest_of(&keys);
        self.entries(landmarks)
    }

    fn nav_map_latest(&mut self) -> Vec<MapEntry> {
        match &self.nav_map {
            Some(map) => map.clone(),
            None => {
                let landmarks = self.nav.landmarks_latest();
                self.entries(landmarks)
            }
        }
    }

    fn nav_size(&self) -> usize {
        self.nav.landmark_count()
    }

    fn import(&mut self, tag_id: u32, pose: Pose) -> MapKey {
        self.nav_map = None;
        let key = self.book.add(tag_id, None);
        self.nav.add_landmark_prior(key, pose, self.import_size_m);
        self.imported.insert(key);
        key
    }

    fn fuse(&mut self, fusions: &[PositionFusion]) {
        self.nav_map = None;
        self.nav.fuse_positions(fusions);
    }

    fn observed(&self, key: MapKey) -> bool {
        self.observed.contains(&key)
    }

    fn retire(&mut self, key: MapKey) {
        self.nav_map = None;
        self.book.retire(key);
    }

    fn had_in_view(&self, p: &Vector3<f64>, until_ns: u64) -> bool {
        self.views.had_in_view(p, until_ns)
    }
}

/// The error of a filter landmark whose key the association's book never gave out.
pub(crate) fn unbooked(key: MapKey) -> crate::Error {
    crate::Error::Failed(format!(
        "landmark key {} is in the filter but not in the association's book (no tag id): a bug",
        key.0
    ))
}

/// One robot's results, in its team's frame.
pub struct RobotOutcome {
    /// Pose per frame processed (trajectory.tum).
    pub trajectory: Vec<TumRow>,
    /// Pose covariance per frame processed (covariance.csv).
    pub covariance: Vec<CovarianceRow>,
    /// Every detection (detections.csv).
    pub detections: Vec<DetectionRow>,
    /// Every association decision (associations.csv).
    pub associations: Vec<AssociationRow>,
    /// Every landmark the associator predicted, when the options asked (predictions.csv).
    pub predictions: Option<Vec<PredictionRow>>,
    /// Per frame: the filter's time (with the own-map filter's in a team), ms.
    pub backend_ms: Vec<f64>,
    /// Per frame: the observe callback's time (association, and guided detection), ms.
    pub observe_ms: Vec<f64>,
    /// Per frame: landmarks in the navigation filter's map and its active set.
    pub map_size: Vec<(usize, usize)>,
    /// With guided detection: its time per frame, frames skipped and searched in full.
    pub guided: Option<(Vec<f64>, usize, usize)>,
    /// Landmarks it wrote to the team map.
    pub landmarks: usize,
    /// IMU gaps bridged with inflated process noise.
    pub imu_gaps: usize,
    /// Its filters' failed factorisations and whole-map solves.
    pub solver: SolverCounts,
    /// Camera frames in its data (`trajectory` has one per frame processed).
    pub frames_total: usize,
    /// Whether the time budget stopped its filter with frames left.
    pub stopped_early: bool,
}

/// Everything the run writes besides per-robot inputs.
pub struct TeamOutcome {
    /// Each robot's results, in the dataset's robot order.
    pub robots: Vec<RobotOutcome>,
    /// The team map, one row per physical tag per team (map/landmarks.csv).
    pub map: Vec<MapLandmarkRow>,
    /// The merges (merges.jsonl).
    pub merges: Vec<MergeRecord>,
    /// Every packet (comm.jsonl).
    pub comm: Vec<CommRecord>,
    /// Wall time of each slot's exchange, ms.
    pub team_ms: Vec<f64>,
    /// Summary lines (the team's exchange, the central filter).
    pub lines: Vec<String>,
}

/// A robot's filters' solver counters: failed factorisations ([`Backend::solver_failures`],
/// warned), whole-map solves ([`Backend::exact_solves`]), ESEIF relocalisations and the
/// frames it cut back by SEIF sparsification instead ([`Backend::sparsification_fallbacks`],
/// warned).
#[derive(Debug, Clone, Copy, Default)]
pub struct SolverCounts {
    /// Failed factorisations (each left the estimate as it was).
    pub failures: u64,
    /// Whole-map solves.
    pub exact_solves: u64,
    /// ESEIF relocalisations.
    pub relocalisations: u64,
    /// ESEIF frames sparsified as SEIF would (no consistent tag to relocalise from).
    pub sparsification_fallbacks: u64,
    /// ESEIF frames left over the active bound, waiting for a consistent tag.
    pub overruns: u64,
}

impl SolverCounts {
    /// timing.json's entry for a robot that processed `processed` of `total` frames with
    /// these counts.
    pub(crate) fn robot_frames(
        &self,
        processed: usize,
        total: usize,
    ) -> nekton_dataset::RobotFrames {
        nekton_dataset::RobotFrames {
            frames_processed: processed as u64,
            frames_total: total as u64,
            solver_failures: self.failures,
            exact_solves: self.exact_solves,
            relocalisations: self.relocalisations,
            sparsification_fallbacks: self.sparsification_fallbacks,
        }
    }

    /// The counters of `b`.
    pub fn of(b: &dyn Backend) -> Self {
        Self {
            failures: b.solver_failures(),
            exact_solves: b.exact_solves(),
            relocalisations: b.relocalisations(),
            sparsification_fallbacks: b.sparsification_fallbacks(),
            overruns: b.active_overruns(),
        }
    }
}

impl std::ops::Add for SolverCounts {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            failures: self.failures + o.failures,
            exact_solves: self.exact_solves + o.exact_solves,
            relocalisations: self.relocalisations + o.relocalisations,
            sparsification_fallbacks: self.sparsification_fallbacks + o.sparsification_fallbacks,
            overruns: self.overruns + o.overruns,
        }
    }
}

/// One robot's outcome from its run report (and its own-map filter's, `own`, in a team), its
/// poses expressed by `frame_from_map` (warning about every IMU gap bridged, and about failed
/// factorisations of its filters, see [`SolverCounts`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn robot_outcome(
    name: &str,
    report: &nekton_seif::stepper::RunReport,
    own: Option<&nekton_seif::stepper::RunReport>,
    frame: &TeamFrame,
    assoc: &mut Associator,
    guided: Option<(Vec<f64>, usize, usize)>,
    landmarks: usize,
    solver: SolverCounts,
    observer: &dyn Observer,
) -> RobotOutcome {
    let solver_failures = solver.failures;
    for (start, len) in &report.imu_gaps {
        observer.warning(&format!(
            "{name}: IMU gap of {:.3} s at t = {:.3} s bridged with inflated process noise",
            *len as f64 * 1e-9,
            *start as f64 * 1e-9
        ));
    }
    if solver_failures > 0 {
        observer.warning(&format!(
            "{name}: {solver_failures} factorisations failed (information matrix not positive \
             definite); each left the estimate as it was"
        ));
    }
    if solver.sparsification_fallbacks > 0 {
        observer.warning(&format!(
            "{name}: ESEIF cut the active set back by SEIF sparsification in {} frames (past twice \
             its bound with fewer than two of the frame's known tags or readings consistent \
             enough to relocalise from); that step is overconfident",
            solver.sparsification_fallbacks
        ));
    }
    let (trajectory, covariance) = frame_rows(report, frame);
    RobotOutcome {
        trajectory,
        covariance,
        detections: std::mem::take(&mut assoc.detections),
        associations: std::mem::take(&mut assoc.associations),
        predictions: assoc.predictions.take(),
        backend_ms: report
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| {
                f.backend_ms
                    + own
                        .and_then(|o| o.frames.get(i))
                        .map_or(0.0, |o| o.backend_ms)
            })
            .collect(),
        observe_ms: report.frames.iter().map(|f| f.observe_ms).collect(),
        map_size: report
            .frames
            .iter()
            .map(|f| (f.landmarks, f.active))
            .collect(),
        guided,
        landmarks,
        imu_gaps: report.imu_gaps.len(),
        solver,
        frames_total: report.frames_total,
        stopped_early: report.stopped_early,
    }
}

/// trajectory.tum's and covariance.csv's rows of a run's frames, expressed in `frame` (the
/// robot's team frame: poses moved, covariances rotated and the frame's uncertainty added).
pub(crate) fn frame_rows(
    report: &nekton_seif::stepper::RunReport,
    frame: &TeamFrame,
) -> (Vec<TumRow>, Vec<CovarianceRow>) {
    let trajectory = report
        .frames
        .iter()
        .map(|f| TumRow {
            timestamp: Nanos(f.t_ns),
            world_from_body: frame.pose(&f.pose).to_isometry(),
        })
        .collect();
    let covariance = report
        .frames
        .iter()
        .map(|f| CovarianceRow {
            timestamp: Nanos(f.t_ns),
            covariance: frame.pose_covariance(&f.pose, &f.covariance),
        })
        .collect();
    (trajectory, covariance)
}

/// A robot's navigation stepper, stopping at `deadline`.
fn stepper(d: &RobotData, deadline: Option<Instant>) -> Stepper<'_> {
    let mut s = Stepper::new(d.cfg.imu, &d.imu, &d.depth, &d.times);
    if let Some(deadline) = deadline {
        s.set_deadline(deadline);
    }
    s
}

/// One landmark of a robot's navigation map at the end of a run, in its own map frame.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(crate) struct HeldLandmark {
    pub(crate) key: MapKey,
    pub(crate) tag_id: u32,
    pub(crate) pose: Pose,
    pub(crate) position_cov: Matrix3<f64>,
    /// Measured by the robot itself.
    pub(crate) observed: bool,
    /// Imported from another robot's summary.
    pub(crate) imported: bool,
}

/// A robot's navigation map at the end of a run.
pub(crate) struct HeldMap {
    pub(crate) me: RobotIndex,
    pub(crate) landmarks: Vec<HeldLandmark>,
}

/// Drives a team over its link slots: every robot advanced to each slot (`advance`), then the
/// slot's exchange among their filters (`filters`), until `deadline` (no slot after it); then
/// every robot to the end. Returns each slot's exchange time, ms. Without a topology (alone)
/// the robots only run to the end.
pub(crate) fn run_slots<R>(
    team: &mut Team,
    topology: Option<&Topology>,
    runs: &mut Vec<R>,
    deadline: Option<Instant>,
    advance: &mut dyn FnMut(&mut Vec<R>, u64),
    filters: fn(&mut R) -> &mut TeamFilters,
) -> Vec<f64> {
    let mut team_ms = Vec::new();
    if let Some(topology) = topology {
        for slot in &topology.slots {
            advance(runs, slot.t_ns);
            if deadline.is_some_and(|d| Instant::now() >= d) {
                break;
            }
            let start = Instant::now();
            let mut members: Vec<&mut dyn Member> = runs
                .iter_mut()
                .map(|r| filters(r) as &mut dyn Member)
                .collect();
            team.slot(slot, &mut members);
            team_ms.push(start.elapsed().as_secs_f64() * 1e3);
        }
    }
    advance(runs, u64::MAX);
    team_ms
}

/// The team map at the end of a run ([`team_map`] over every member's held landmarks, in
/// robot order) and the rows each robot wrote.
pub(crate) fn final_team_map<'f>(
    names: &[String],
    team: &Team,
    frames: &[TeamFrame],
    filters: impl Iterator<Item = &'f mut TeamFilters>,
) -> crate::Result<(Vec<MapLandmarkRow>, Vec<usize>)> {
    let held: Vec<HeldMap> = team
        .robots()
        .zip(filters)
        .map(|(me, f)| {
            Ok(HeldMap {
                me,
                landmarks: f.held_landmarks()?,
            })
        })
        .collect::<crate::Result<_>>()?;
    Ok(team_map(names, frames, &team.equivalences(), &held))
}

/// The team map (map/landmarks.csv): every robot's landmarks in its team's frame (`frames`,
/// [`Team::frames`], the frame's uncertainty added to their variances), one row per physical tag per team (landmarks found equal, `equivalences`,
/// written once, by the first robot that holds one), a robot's imports only where it also
/// observed them. Also the rows each robot wrote, by robot index.
pub(crate) fn team_map(
    names: &[String],
    frames: &[TeamFrame],
    equivalences: &[(LandmarkRef, LandmarkRef)],
    held: &[HeldMap],
) -> (Vec<MapLandmarkRow>, Vec<usize>) {
    let mut classes = UnionFind::<LandmarkRef>::default();
    for (a, b) in equivalences {
        classes.union(*a, *b);
    }
    let mut map = Vec::new();
    let mut written: BTreeSet<(RobotIndex, LandmarkRef)> = BTreeSet::new();
    let mut counts = vec![0; names.len()];
    for h in held {
        let i = h.me.get();
        let frame = &frames[i];
        let root = frame.root;
        for l in &h.landmarks {
            if !l.observed && l.imported {
                continue;
            }
            let class = classes.find(LandmarkRef::new(h.me, l.key));
            if !written.insert((root, class)) {
                continue;
            }
            counts[i] += 1;
            let p = frame.pose(&l.pose);
            let c = frame.position_covariance(&l.pose.translation, &l.position_cov);
            map.push(MapLandmarkRow {
                landmark_key: LandmarkKey {
                    robot: names[i].clone(),
                    index: l.key.0,
                },
                tag_id: TagId(l.tag_id),
                world_from_tag: p.to_isometry(),
                position_variance: Vector3::new(c[(0, 0)], c[(1, 1)], c[(2, 2)]),
            });
        }
    }
    (map, counts)
}

/// merges.jsonl and comm.jsonl's records, robots named.
pub(crate) fn team_records(
    names: &[String],
    merges: &[MergeRecordOut],
    comm: &[CommEvent],
) -> (Vec<MergeRecord>, Vec<CommRecord>) {
    let name = |i: RobotIndex| names[i.get()].clone();
    let key = |l: LandmarkRef| LandmarkKey {
        robot: name(l.robot),
        index: l.key.0,
    };
    let merges = merges
        .iter()
        .map(|m| MergeRecord {
            timestamp: Nanos(m.t_ns),
            robots: [name(m.a), name(m.b)],
            matched: m.matched.iter().map(|(x, y)| [key(*x), key(*y)]).collect(),
            a_from_b: m.a_from_b.to_isometry(),
            bytes: m.bytes as u64,
            received: m.received.iter().map(|x| key(*x)).collect(),
            revoked: m.revoked,
        })
        .collect();
    let comm = comm
        .iter()
        .map(|c| CommRecord {
            timestamp: Nanos(c.t_ns),
            from: name(c.from),
            to: name(c.to),
            bytes: c.bytes as u64,
            kind: c.kind.as_str().to_owned(),
            delivered: c.delivered,
        })
        .collect();
    (merges, comm)
}

/// The run summary's line for the team's exchange.
pub(crate) fn team_line(
    names: &[String],
    frames: &[TeamFrame],
    st: &TeamStats,
    merges: usize,
) -> String {
    let mut teams: BTreeMap<RobotIndex, Vec<&str>> = BTreeMap::new();
    for (i, f) in frames.iter().enumerate() {
        teams.entry(f.root).or_default().push(&names[i]);
    }
    let teams: Vec<String> = teams.values().map(|t| t.join("+")).collect();
    // Said only when it happened: a run without either prints the line it always printed.
    let doubted = if st.links_revoked + st.matches_refuted > 0 {
        format!(
            "; {} withdrawn when the grown maps contradicted them ({} imports retired), {} undone \
             where the own map refuted them",
            count(st.links_revoked, "alignment"),
            st.imports_retired,
            count(st.matches_refuted, "landmark pair"),
        )
    } else {
        String::new()
    };
    format!(
        "team: {} sent ({} delivered, {} dropped as corrupt), {}; {}; {} fused, {} imported; \
         {} for summaries; {} tried ({} passed the screen, {} found){doubted}; teams: {}",
        count(st.sent, "packet"),
        st.delivered,
        st.corrupt,
        count(st.bytes, "byte"),
        count(merges, "merge"),
        count(st.fused, "landmark term"),
        st.imported,
        count(st.summaries, "own-map read"),
        count(st.alignment_tries, "alignment"),
        st.alignments_screened,
        st.alignments_found,
        teams.join(", ")
    )
}

/// Runs every robot (and the team) over the data; with a `deadline` (the run's time budget) the
/// filters process no frame after it, and no link slot is exchanged after it.
pub fn run_team(
    data: &[RobotData],
    opts: &RunOptions,
    tag_size: f64,
    input: TeamInput,
    deadline: Option<Instant>,
    observer: &dyn Observer,
) -> crate::Result<TeamOutcome> {
    let teamwork = input.topology.is_some();
    let mut runs: Vec<RobotRun<'_>> = data
        .iter()
        .map(|d| RobotRun::new(d, opts, tag_size, teamwork, deadline, observer))
        .collect();
    let mut guided: Vec<Guided> = if opts.roi && !data.iter().any(|d| d.images.is_empty()) {
        data.iter()
            .map(|d| Guided::new(d, tag_size, opts))
            .collect::<anyhow::Result<_>>()?
    } else {
        Vec::new()
    };
    // Robots advance in parallel, except with guided detection (one detector per robot, on this
    // thread).
    let advance = |runs: &mut Vec<RobotRun<'_>>, guided: &mut Vec<Guided>, t: u64| {
        if guided.is_empty() {
            runs.par_iter_mut().for_each(|r| r.advance(t, None));
        } else {
            for (r, g) in runs.iter_mut().zip(guided.iter_mut()) {
                r.advance(t, Some(g));
            }
        }
    };
    let names: Vec<String> = data.iter().map(|d| d.name.clone()).collect();
    let mut team = Team::new(data.len(), input.config);
    let team_ms = run_slots(
        &mut team,
        input.topology.as_ref(),
        &mut runs,
        deadline,
        &mut |runs, t| advance(runs, &mut guided, t),
        |r| &mut r.filters,
    );
    for d in data {
        observer.done(&d.name);
    }

    // Each robot's team frame.
    let frames = team.frames();
    let (map, written) = final_team_map(
        &names,
        &team,
        &frames,
        runs.iter_mut().map(|r| &mut r.filters),
    )?;
    let mut outcomes = Vec::new();
    for (me, mut r) in team.robots().zip(runs) {
        let i = me.get();
        let report = r.nav_step.finish();
        let own_report = r.own_step.as_ref().map(Stepper::report);
        let guided = guided
            .get_mut(i)
            .map(|g| (std::mem::take(&mut g.ms), g.skipped, g.full_frames));
        let failures = r.filters.solver_counts();
        outcomes.push(robot_outcome(
            &names[i],
            &report,
            own_report,
            &frames[i],
            &mut r.assoc,
            guided,
            written[i],
            failures,
            observer,
        ));
    }
    let (merges, comm) = team_records(&names, &team.merge_records(), &team.comm);
    let mut lines = Vec::new();
    if teamwork {
        lines.push(team_line(
            &names,
            &frames,
            &team.stats,
            merges.iter().filter(|m| !m.revoked).count(),
        ));
    }
    Ok(TeamOutcome {
        robots: outcomes,
        map,
        merges,
        comm,
        team_ms,
        lines,
    })
}
