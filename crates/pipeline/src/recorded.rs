//! `nekton run` on a recorded dataset (format 3: `odom0/` wheel odometry and `rb0/`
//! range–bearing readings of point landmarks, as `nekton import mrclam` writes): each robot's
//! odometry through the planar motion model and its readings through the range–bearing model,
//! into the same estimators (SEIF, ESEIF, EKF), association methods, team and merging that the
//! image path drives, and the same RESULTS/ files.
//!
//! A frame is each time a robot has readings, and every [`FRAME_PERIOD_NS`] between them (so the
//! trajectory has poses where the robot sees nothing). Modes:
//! - `alone`: each robot its own map, from its own start;
//! - `dead-reckoning`: odometry only, the baseline;
//! - `decentral`: each robot its own filters, map summaries exchanged over `comm/links.csv` and
//!   merged by [`nekton_merge::team::Team`];
//! - `central`: one joint EKF over every robot and one map, robots started at their true initial
//!   poses relative to the first robot's (as the image path's central reference is); with
//!   `--robot-readings` the robots' readings of each other are joint factors
//!   ([`Ekf::robot_reading`]). Otherwise readings of other robots are counted and not used.

use std::collections::BTreeMap;

use anyhow::anyhow;
use nalgebra::{DMatrix, Vector3};
use nekton_dataset::{
    AssociationRow, AssociationTarget, CovarianceRow, DatasetDir, LandmarkKey, MapLandmarkRow,
    Nanos, Subject, TagId, TumRow,
};
use nekton_eval::frames::world_from_map;
use nekton_geom::{MapKey, Pose};
use nekton_merge::RobotIndex;
use nekton_merge::team::{Team, TeamFrame};
use nekton_seif::ekf::RobotReading;
use nekton_seif::model::{
    LandmarkMeasurement, Linearised, OdometryNoise, OdometryReading, RangeBearing,
    RangeBearingNoise, planar_initial_covariance,
};
use nekton_seif::stepper::{PipelineConfig, PointObservation, Stepper};
use nekton_seif::{Backend, Ekf, MeasurementNoise, NavState};

use crate::association::{FilterRole, KeyBook, filter_at};
use crate::error::bad_input;
use crate::observer::Observer;
use crate::options::*;
use crate::team::{TeamFilters, TeamInput, final_team_map, run_slots, team_line, team_records};

/// Frames between readings: one every 0.25 s.
pub const FRAME_PERIOD_NS: u64 = 250_000_000;

/// The noise values the recorded path assumes where a robot has no `odom0/sensor.yaml` or
/// `rb0/sensor.yaml`: stated, not fitted to the ground truth.
///
/// MR.CLAM's odometry is the *commanded* forward and turn rates (README_DATA.md), which the
/// robots follow with lag and slip: 0.05 m/s/√Hz and 0.1 rad/s/√Hz give σ = 0.16 m and 0.32 rad
/// over 10 s of driving, about 10 % of what the commands cover in that time. The range and
/// bearing come from a monocular camera measuring a barcoded cylinder: σ 0.15 m and 0.05 rad
/// (3°).
pub const ODOMETRY_NOISE: OdometryNoise = OdometryNoise {
    v_density: 0.05,
    w_density: 0.1,
};

/// See [`ODOMETRY_NOISE`].
pub const RANGE_BEARING_NOISE: RangeBearingNoise = RangeBearingNoise {
    range_m: 0.15,
    bearing_rad: 0.05,
};

/// χ²₂ at 99 %: the individual gate of a reading against its landmark (`nn`, `jcbb`).
pub const CHI2_2DOF_99: f64 = nekton_geom::chi2::CHI2_2DOF_99;

/// One range–bearing reading of a point landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reading {
    /// Index of the row among `rb0/data.csv`'s rows of its timestamp (the results'
    /// `detection`).
    index: u32,
    /// The landmark's number (its decoded barcode).
    landmark: u32,
    range_m: f64,
    bearing_rad: f64,
}

/// One robot's recorded inputs.
#[derive(Clone)]
pub struct RecordedRobot {
    name: String,
    odometry: Vec<OdometryReading>,
    frames: Vec<(u64, Vec<Reading>)>,
    times: Vec<u64>,
    /// Readings of other robots within its odometry: (time, robot, range, bearing).
    robot_rows: Vec<(u64, String, f64, f64)>,
    /// Readings of other robots in all.
    robot_readings: usize,
    /// Landmark readings outside its odometry's time span (not used).
    outside: usize,
    /// Its odometry's noise (`odom0/sensor.yaml`, else [`ODOMETRY_NOISE`]).
    odometry_noise: OdometryNoise,
    /// Its range–bearing sensor's (`rb0/sensor.yaml`, else [`RANGE_BEARING_NOISE`]).
    sensor_noise: RangeBearingNoise,
    /// Where each came from, for the run summary.
    noise_source: String,
}

/// Reads one robot's odometry and readings.
fn load(ds: &DatasetDir, robot: &str) -> anyhow::Result<RecordedRobot> {
    let odometry: Vec<OdometryReading> = ds
        .read_odometry(robot)
        .map_err(bad_input)?
        .iter()
        .map(|r| OdometryReading {
            t_ns: r.timestamp.0,
            v: r.v_mps,
            w: r.w_radps,
        })
        .collect();
    let (Some(first), Some(last)) = (odometry.first(), odometry.last()) else {
        return Err(bad_input(anyhow!(
            "{robot}/odom0/data.csv: no odometry samples"
        )));
    };
    let (t0, t1) = (first.t_ns, last.t_ns);
    let (odometry_noise, odometry_source) =
        match ds.read_odometry_sensor(robot).map_err(bad_input)? {
            Some(s) => (
                OdometryNoise {
                    v_density: s.v_noise_density,
                    w_density: s.w_noise_density,
                },
                "odom0/sensor.yaml",
            ),
            None => (ODOMETRY_NOISE, "default"),
        };
    let (sensor_noise, sensor_source) =
        match ds.read_range_bearing_sensor(robot).map_err(bad_input)? {
            Some(s) => (
                RangeBearingNoise {
                    range_m: s.range_noise_std_m,
                    bearing_rad: s.bearing_noise_std_rad,
                },
                "rb0/sensor.yaml",
            ),
            None => (RANGE_BEARING_NOISE, "default"),
        };
    let noise_source = format!(
        "odometry {} m/s/√Hz and {} rad/s/√Hz ({odometry_source}), range {} m and bearing {} rad \
         ({sensor_source})",
        odometry_noise.v_density,
        odometry_noise.w_density,
        sensor_noise.range_m,
        sensor_noise.bearing_rad
    );
    let mut by_time: BTreeMap<u64, Vec<Reading>> = BTreeMap::new();
    let mut robot_readings = 0;
    let mut robot_rows = Vec::new();
    let mut outside = 0;
    let mut index: (u64, u32) = (u64::MAX, 0);
    for row in ds.read_range_bearing(robot).map_err(bad_input)? {
        let t = row.timestamp.0;
        index = if index.0 == t {
            (t, index.1 + 1)
        } else {
            (t, 0)
        };
        match row.subject {
            Subject::Robot(other) => {
                robot_readings += 1;
                if t >= t0 && t <= t1 {
                    robot_rows.push((t, other, row.range_m, row.bearing_rad));
                }
            }
            Subject::Landmark(id) => {
                if t >= t0 && t <= t1 {
                    by_time.entry(t).or_default().push(Reading {
                        index: index.1,
                        landmark: id.0,
                        range_m: row.range_m,
                        bearing_rad: row.bearing_rad,
                    });
                } else {
                    outside += 1;
                }
            }
        }
    }
    let mut times: Vec<u64> = (0..)
        .map(|k| t0 + k * FRAME_PERIOD_NS)
        .take_while(|t| *t <= t1)
        .filter(|t| *t > t0)
        .collect();
    // Every reading time is a frame (one at the first odometry sample too).
    times.extend(by_time.keys().copied());
    times.sort_unstable();
    times.dedup();
    let frames = times
        .iter()
        .map(|t| (*t, by_time.remove(t).unwrap_or_default()))
        .collect();
    Ok(RecordedRobot {
        name: robot.to_owned(),
        odometry,
        frames,
        times,
        robot_rows,
        robot_readings,
        outside,
        odometry_noise,
        sensor_noise,
        noise_source,
    })
}

/// `robots` with a frame at every robot-to-robot reading, for both robots (so that both states
/// are at the reading's time when it is fused).
fn with_robot_reading_frames(robots: &[RecordedRobot]) -> Vec<RecordedRobot> {
    let mut extra: Vec<Vec<u64>> = vec![Vec::new(); robots.len()];
    for (a, r) in robots.iter().enumerate() {
        for (t, other, _, _) in &r.robot_rows {
            extra[a].push(*t);
            if let Some(b) = robots.iter().position(|x| &x.name == other) {
                extra[b].push(*t);
            }
        }
    }
    robots
        .iter()
        .zip(extra)
        .map(|(r, extra)| {
            let (t0, t1) = (r.odometry[0].t_ns, r.odometry[r.odometry.len() - 1].t_ns);
            let mut frames: BTreeMap<u64, Vec<Reading>> = r.frames.iter().cloned().collect();
            for t in extra.into_iter().filter(|t| *t > t0 && *t <= t1) {
                frames.entry(t).or_default();
            }
            RecordedRobot {
                times: frames.keys().copied().collect(),
                frames: frames.into_iter().collect(),
                ..r.clone()
            }
        })
        .collect()
}

/// Step of the central run's turns when robot readings are fused: both robots' states are
/// within it of the reading's time.
const ROBOT_READING_STEP_NS: u64 = 20_000_000;

/// Data association of range–bearing readings (ids are the decoded barcodes):
/// - `id` trusts them;
/// - `nn` pairs a reading with its id's landmark when the innovation passes χ²₂ 99 %;
/// - `jcbb` takes, over the frame's individually compatible pairings, the largest set whose
///   stacked innovation passes the joint gate χ²_{2k} 99 % (ties: the smaller joint d²), under
///   the filter's joint covariance of the robot and the landmarks read
///   ([`Backend::joint_covariance`], landmark–landmark blocks included). A filter that cannot
///   form it leaves every known reading unevaluated: rejected.
///
/// With `nn` and `jcbb`, a reading of an id the map does not hold is a new landmark; one that
/// fails its gate, or is jointly incompatible, is rejected. Unlike tags (whose ids repeat, so
/// that a same-id candidate far beyond the gate means another tag), a point landmark's code is
/// unique (datasets/FORMAT.md): a reading far from its landmark is an outlier or a lost robot,
/// never a second landmark. Where the map holds several keys with the reading's id (imported
/// and own copies before a merge finds them equal), the first by key is its candidate.
struct RangeBearingAssociator {
    robot: String,
    noise: RangeBearingNoise,
    method: AssociationKind,
    associations: Vec<AssociationRow>,
    rejected: usize,
}

/// One reading's decision.
enum Decided {
    Pair(MapKey, f64),
    New,
    Reject(f64),
}

impl RangeBearingAssociator {
    fn observe(
        &mut self,
        book: &mut KeyBook,
        t_ns: u64,
        readings: &[Reading],
        filter: &mut dyn Backend,
    ) -> Vec<PointObservation> {
        let key_of = |book: &KeyBook, id: u32| {
            book.tags()
                .iter()
                .filter(|(k, t)| **t == id && filter.landmark_mean(**k).is_some())
                .map(|(k, _)| *k)
                .next()
        };
        let known: Vec<Option<MapKey>> =
            readings.iter().map(|r| key_of(book, r.landmark)).collect();
        let keys: Vec<MapKey> = known.iter().flatten().copied().collect();
        let mut decided: Vec<Decided> = Vec::new();
        if self.method == AssociationKind::Id {
            decided.extend(known.iter().map(|k| match k {
                Some(k) => Decided::Pair(*k, 0.0),
                None => Decided::New,
            }));
        } else {
            // One joint covariance of the robot and every landmark read (cross-covariances
            // included) serves the individual and the joint tests.
            let mut unique: Vec<MapKey> = Vec::new();
            for k in &keys {
                if !unique.contains(k) {
                    unique.push(*k);
                }
            }
            let cov = filter.joint_covariance(&unique);
            let nav = *filter.nav();
            let mut lins: Vec<Option<(DMatrix<f64>, Linearised, f64)>> = Vec::new();
            for (r, k) in readings.iter().zip(&known) {
                let lin = k.and_then(|k| {
                    let cov = cov.as_ref()?;
                    let a = unique.iter().position(|x| *x == k)?;
                    let mean = filter.landmark_mean(k)?;
                    let lin = RangeBearing {
                        key: k,
                        range_m: r.range_m,
                        bearing_rad: r.bearing_rad,
                        noise: self.noise,
                    }
                    .linearise(&nav, &mean)?;
                    // The reading's Jacobian over [robot, landmarks read].
                    let mut j = DMatrix::zeros(lin.residual.len(), cov.nrows());
                    j.columns_mut(0, 15).copy_from(&lin.h_robot);
                    j.columns_mut(15 + 6 * a, 6).copy_from(&lin.h_landmark);
                    let d2 = joint_d2(&[(&j, &lin)], cov)?;
                    Some((j, lin, d2))
                });
                lins.push(lin);
            }
            let compatible: Vec<usize> = (0..readings.len())
                .filter(|&i| {
                    lins[i]
                        .as_ref()
                        .is_some_and(|(_, _, d2)| *d2 < CHI2_2DOF_99)
                })
                .collect();
            let chosen: Vec<usize> = match (&cov, self.method) {
                (Some(cov), AssociationKind::Jcbb) => jointly_compatible(&compatible, &lins, cov),
                _ => compatible,
            };

            for (i, k) in known.iter().enumerate() {
                decided.push(match (k, &lins[i]) {
                    (None, _) => Decided::New,
                    (Some(k), Some((_, _, d2))) if chosen.contains(&i) => Decided::Pair(*k, *d2),
                    (Some(_), Some((_, _, d2))) => Decided::Reject(*d2),
                    // Not evaluable (S not positive definite, on the robot's axis): neither
                    // matched nor ruled out.
                    (Some(_), None) => Decided::Reject(0.0),
                });
            }
        }
        let mut out = Vec::new();
        let method = self.method.name().to_owned();
        for (r, d) in readings.iter().zip(decided) {
            let (target, key, score) = match d {
                Decided::Pair(k, s) => (
                    AssociationTarget::Existing(LandmarkKey {
                        robot: book.owner_of(k).unwrap_or(&self.robot).to_owned(),
                        index: k.0,
                    }),
                    Some(k),
                    s,
                ),
                Decided::New => {
                    let k = book.add(r.landmark, Some(&self.robot));
                    (AssociationTarget::New(k.0), Some(k), 0.0)
                }
                Decided::Reject(s) => {
                    self.rejected += 1;
                    (AssociationTarget::Reject, None, s)
                }
            };
            self.associations.push(AssociationRow {
                timestamp: Nanos(t_ns),
                detection: r.index,
                landmark_key: target,
                method: method.clone(),
                score,
            });
            if let Some(key) = key {
                out.push(PointObservation {
                    key,
                    range_m: r.range_m,
                    bearing_rad: r.bearing_rad,
                });
            }
        }
        out
    }
}

/// The largest subset of `compatible` (readings with an individually gated pairing) whose
/// stacked innovation passes χ²_{2k} 99 % under the joint covariance `cov`, ties by the smaller
/// joint d²; exhaustive (a frame has a handful of readings; at most [`JCBB_MAX_READINGS`] are
/// searched jointly, the rest by their individual gate).
fn jointly_compatible(
    compatible: &[usize],
    lins: &[Option<(DMatrix<f64>, Linearised, f64)>],
    cov: &DMatrix<f64>,
) -> Vec<usize> {
    if compatible.len() <= 1 {
        return compatible.to_vec();
    }
    let (searched, rest) = compatible.split_at(compatible.len().min(JCBB_MAX_READINGS));
    let mut best: Option<(usize, f64, Vec<usize>)> = None;
    for mask in 1u32..(1 << searched.len()) {
        let set: Vec<usize> = (0..searched.len())
            .filter(|b| mask & (1 << b) != 0)
            .map(|b| searched[b])
            .collect();
        let Some(rows) = set
            .iter()
            .map(|&i| lins[i].as_ref().map(|(j, l, _)| (j, l)))
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let Some(d2) = joint_d2(&rows, cov) else {
            continue;
        };
        let half = u32::try_from(set.len()).unwrap_or(u32::MAX);
        if d2 > nekton_geom::chi2::quantile_even(0.99, half) {
            continue;
        }
        let better = best
            .as_ref()
            .is_none_or(|(n, b, _)| set.len() > *n || (set.len() == *n && d2 < *b));
        if better {
            best = Some((set.len(), d2, set));
        }
    }
    let mut out = best.map(|(_, _, s)| s).unwrap_or_default();
    out.extend_from_slice(rest);
    out
}

/// Most readings of one frame searched jointly (2^n subsets).
const JCBB_MAX_READINGS: usize = 8;

/// The squared Mahalanobis distance of the stacked innovation of `rows` (each the reading's
/// Jacobian over the joint state of `cov` and its linearisation): `rᵀ S⁻¹ r` with
/// `S = J Σ Jᵀ + diag(σ²)`; None when S is not positive definite.
fn joint_d2(rows: &[(&DMatrix<f64>, &Linearised)], cov: &DMatrix<f64>) -> Option<f64> {
    let m: usize = rows.iter().map(|(_, l)| l.residual.len()).sum();
    let mut j = DMatrix::zeros(m, cov.nrows());
    let mut r = nalgebra::DVector::zeros(m);
    let mut noise = nalgebra::DVector::zeros(m);
    let mut at = 0;
    for (ji, li) in rows {
        let k = li.residual.len();
        j.rows_mut(at, k).copy_from(ji);
        r.rows_mut(at, k).copy_from(&li.residual);
        noise.rows_mut(at, k).fill(li.sigma.powi(2));
        at += k;
    }
    let s = &j * cov * j.transpose() + DMatrix::from_diagonal(&noise);
    let chol = s.cholesky()?;
    let d2 = r.dot(&chol.solve(&r));
    d2.is_finite().then_some(d2)
}

/// What one robot's run produced.
pub(crate) struct RecordedOutcome {
    pub(crate) name: String,
    pub(crate) trajectory: Vec<TumRow>,
    pub(crate) covariance: Vec<CovarianceRow>,
    pub(crate) associations: Vec<AssociationRow>,
    pub(crate) backend_ms: Vec<f64>,
    pub(crate) observe_ms: Vec<f64>,
    pub(crate) map_size: Vec<(usize, usize)>,
    pub(crate) frames_total: usize,
    pub(crate) readings: usize,
    pub(crate) rejected: usize,
    pub(crate) robot_readings: usize,
    pub(crate) solver: crate::team::SolverCounts,
}

/// Everything a recorded run writes.
pub(crate) struct RecordedRun {
    pub(crate) robots: Vec<RecordedOutcome>,
    pub(crate) map: Vec<MapLandmarkRow>,
    pub(crate) merges: Vec<nekton_dataset::MergeRecord>,
    pub(crate) comm: Vec<nekton_dataset::CommRecord>,
    pub(crate) team_ms: Vec<f64>,
    pub(crate) lines: Vec<String>,
}

/// The filter settings of a planar robot (no depth, no IMU).
fn config() -> PipelineConfig {
    let noise = MeasurementNoise {
        corner_px: 1.0,
        depth_m: 1.0,
    };
    let imu = nekton_seif::imu::ImuNoise {
        gyro: 0.0,
        accel: 0.0,
        gyro_walk: 0.0,
        accel_walk: 0.0,
    };
    PipelineConfig::new(noise, imu)
}

/// Gauge of a robot's map frame: its start, σ 1 mm and 1 mrad.
const GAUGE_SIGMA: f64 = 1e-3;

/// A robot's filter at its own start (the map frame's origin), with the planar prior.
fn start_filter(opts: &RunOptions, role: FilterRole) -> Box<dyn Backend + Send> {
    let nav = NavState {
        p: Vector3::zeros(),
        v: Vector3::zeros(),
        q: nalgebra::UnitQuaternion::identity(),
        bg: Vector3::zeros(),
        ba: Vector3::zeros(),
    };
    filter_at(opts, role, nav, &planar_initial_covariance(GAUGE_SIGMA))
}

/// One recorded robot while the run goes: its filters (a team member's, [`TeamFilters`]), their
/// steppers over its odometry and frames, and its association.
struct RecordedMember<'a> {
    robot: &'a RecordedRobot,
    filters: TeamFilters,
    nav_step: Stepper<'a, OdometryNoise>,
    own_step: Option<Stepper<'a, OdometryNoise>>,
    assoc: RangeBearingAssociator,
    observations: Vec<Vec<PointObservation>>,
    dead_reckoning: bool,
}

impl<'a> RecordedMember<'a> {
    fn new(robot: &'a RecordedRobot, opts: &RunOptions, teamwork: bool) -> Self {
        Self {
            robot,
            filters: TeamFilters::new(
                start_filter(opts, FilterRole::Navigation),
                teamwork.then(|| start_filter(opts, FilterRole::OwnMap)),
                0.0,
                None,
            ),
            nav_step: Stepper::new(robot.odometry_noise, &robot.odometry, &[], &robot.times),
            own_step: teamwork.then(|| {
                let mut step =
                    Stepper::new(robot.odometry_noise, &robot.odometry, &[], &robot.times);
                step.without_pose_covariance();
                step
            }),
            assoc: RangeBearingAssociator {
                robot: robot.name.clone(),
                noise: robot.sensor_noise,
                method: opts.association,
                associations: Vec::new(),
                rejected: 0,
            },
            observations: Vec::new(),
            dead_reckoning: opts.mode == ModeKind::DeadReckoning,
        }
    }

    /// Processes its frames up to `until_ns` (the own-map filter replays the navigation
    /// filter's observations).
    fn advance(&mut self, until_ns: u64, cfg: &PipelineConfig, observer: &dyn Observer) {
        let Self {
            robot,
            filters,
            nav_step,
            own_step,
            assoc,
            observations,
            dead_reckoning,
        } = self;
        filters.nav_map = None;
        let TeamFilters {
            nav,
            own,
            book,
            observed,
            ..
        } = filters;
        let mut observe = |i: usize, b: &mut dyn Backend| {
            let o = if *dead_reckoning {
                Vec::new()
            } else {
                let (t, readings) = &robot.frames[i];
                assoc.observe(book, *t, readings, b)
            };
            observed.extend(o.iter().map(|x| x.key));
            observations.push(o.clone());
            o
        };
        nav_step.step_until(
            nav.as_mut(),
            &robot.sensor_noise,
            cfg,
            until_ns,
            &|f| observer.progress(&robot.name, f),
            &mut observe,
        );
        if let (Some(filter), Some(step)) = (own, own_step) {
            let mut replay = |i: usize, _: &mut dyn Backend| observations[i].clone();
            step.step_until(
                filter.as_mut(),
                &robot.sensor_noise,
                cfg,
                until_ns,
                &|_| {},
                &mut replay,
            );
        }
    }
}

/// Runs every robot of a recorded dataset.
pub(crate) fn run_recorded(
    ds: &DatasetDir,
    opts: &RunOptions,
    observer: &dyn Observer,
) -> anyhow::Result<RecordedRun> {
    if opts.roi || opts.frontend != FrontendKind::Apriltag {
        return Err(bad_input(anyhow!(
            "{}: a recorded dataset has no images: --frontend and --roi do not apply",
            ds.root().display()
        )));
    }
    if opts.robot_readings && opts.mode != ModeKind::Central {
        return Err(bad_input(anyhow!(
            "--robot-readings is for --mode central (decentral robots do not exchange them yet)"
        )));
    }
    let robots: Vec<RecordedRobot> = {
        use rayon::prelude::*;
        ds.robots()
            .par_iter()
            .map(|r| load(ds, r))
            .collect::<anyhow::Result<_>>()?
    };
    let cfg = config();
    let mut run = if opts.mode == ModeKind::Central {
        run_central(ds, &robots, opts, &cfg, observer)?
    } else {
        run_team(ds, &robots, opts, &cfg, observer)?
    };
    let mut lines: Vec<String> = run
        .robots
        .iter()
        .zip(&robots)
        .map(|(o, r)| {
            format!(
                "{}: {}, {} landmark readings ({} rejected, {} outside the odometry not used), {} \
                 readings of robots",
                o.name,
                crate::text::count(o.trajectory.len(), "frame"),
                o.readings,
                o.rejected,
                r.outside,
                o.robot_readings,
            )
        })
        .collect();
    lines.append(&mut run.lines);
    run.lines = lines;
    match robots.first() {
        Some(first) if robots.iter().all(|r| r.noise_source == first.noise_source) => run
            .lines
            .push(format!("noise (every robot): {}", first.noise_source)),
        _ => {
            for r in &robots {
                run.lines
                    .push(format!("noise ({}): {}", r.name, r.noise_source));
            }
        }
    }
    Ok(run)
}

/// Alone, dead reckoning and decentral: each robot its own filters; in decentral mode the team
/// exchanges map summaries over `comm/links.csv` and merges as on the image path
/// ([`nekton_merge::team::Team`]), and each robot's results are in its team's frame.
fn run_team(
    ds: &DatasetDir,
    robots: &[RecordedRobot],
    opts: &RunOptions,
    cfg: &PipelineConfig,
    observer: &dyn Observer,
) -> anyhow::Result<RecordedRun> {
    // Known initial poses come from the ground truth here (a recording has no scenario);
    // dead reckoning has no team (no map to exchange).
    let read_opts = RunOptions {
        known_initial_poses: false,
        mode: if opts.mode == ModeKind::DeadReckoning {
            ModeKind::Alone
        } else {
            opts.mode
        },
        ..opts.clone()
    };
    let mut input = TeamInput::read(ds, &read_opts, None)?;
    if let Some(rec) = ds.recording() {
        input.config.max_message_bytes = rec.links.max_message_bytes as usize;
        input.config.bandwidth_bps = rec.links.bandwidth_bps;
    }
    if opts.known_initial_poses && input.topology.is_some() {
        let starts = true_starts(ds, robots)?;
        input.config.known_frames = Some(starts.iter().map(world_from_map).collect());
    }
    let teamwork = input.topology.is_some();
    let mut members: Vec<RecordedMember<'_>> = robots
        .iter()
        .map(|r| RecordedMember::new(r, opts, teamwork))
        .collect();
    let advance = |members: &mut Vec<RecordedMember<'_>>, t: u64| {
        use rayon::prelude::*;
        members
            .par_iter_mut()
            .for_each(|m| m.advance(t, cfg, observer));
    };
    let names: Vec<String> = robots.iter().map(|r| r.name.clone()).collect();
    let mut team = Team::new(robots.len(), input.config);
    let team_ms = run_slots(
        &mut team,
        input.topology.as_ref(),
        &mut members,
        None,
        &mut |members, t| advance(members, t),
        |m| &mut m.filters,
    );
    for r in robots {
        observer.done(&r.name);
    }
    let frames = team.frames();
    let (map, _) = final_team_map(
        &names,
        &team,
        &frames,
        members.iter_mut().map(|m| &mut m.filters),
    )?;
    let outcomes = members
        .into_iter()
        .zip(&frames)
        .map(|(m, frame)| {
            let solver = m.filters.solver_counts();
            outcome(m.robot, &m.nav_step.finish(), m.assoc, solver, frame)
        })
        .collect();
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
    Ok(RecordedRun {
        robots: outcomes,
        map,
        merges,
        comm,
        team_ms,
        lines,
    })
}

/// Each robot's true pose at its first odometry sample (the nearest ground-truth row).
fn true_starts(ds: &DatasetDir, robots: &[RecordedRobot]) -> anyhow::Result<Vec<Pose>> {
    robots
        .iter()
        .map(|r| {
            let gt = ds.read_groundtruth_tum(&r.name).map_err(bad_input)?;
            let t0 = r.odometry[0].t_ns;
            gt.iter()
                .min_by_key(|g| g.timestamp.0.abs_diff(t0))
                .map(|g| Pose::from_isometry(&g.world_from_body))
                .ok_or_else(|| bad_input(anyhow!("{}/groundtruth/trajectory.tum: no rows", r.name)))
        })
        .collect()
}

/// The joint EKF over every robot, each started at its true initial pose relative to the first
/// robot's (the known initial poses of the image path's central reference); results in the
/// first robot's start frame, joined by merges.jsonl records as the image path's central run
/// writes them (datasets/FORMAT.md).
fn run_central(
    ds: &DatasetDir,
    robots: &[RecordedRobot],
    opts: &RunOptions,
    cfg: &PipelineConfig,
    observer: &dyn Observer,
) -> anyhow::Result<RecordedRun> {
    let starts = true_starts(ds, robots)?;
    let augmented;
    let robots = if opts.robot_readings {
        augmented = with_robot_reading_frames(robots);
        augmented.as_slice()
    } else {
        robots
    };
    let world_from_first = world_from_map(&starts[0]);
    let common_from_start: Vec<Pose> = starts
        .iter()
        .map(|s| world_from_first.inverse() * *s)
        .collect();
    let initial: Vec<(NavState, DMatrix<f64>)> = common_from_start
        .iter()
        .map(|c| {
            (
                NavState {
                    p: c.translation,
                    v: Vector3::zeros(),
                    q: c.rotation,
                    bg: Vector3::zeros(),
                    ba: Vector3::zeros(),
                },
                planar_initial_covariance(GAUGE_SIGMA),
            )
        })
        .collect();
    let mut joint = Ekf::joint(&initial);
    let mut steppers: Vec<Stepper<'_, OdometryNoise>> = robots
        .iter()
        .map(|r| Stepper::new(r.odometry_noise, &r.odometry, &[], &r.times))
        .collect();
    let mut assocs: Vec<RangeBearingAssociator> = robots
        .iter()
        .map(|r| RangeBearingAssociator {
            robot: r.name.clone(),
            noise: r.sensor_noise,
            method: opts.association,
            associations: Vec::new(),
            rejected: 0,
        })
        .collect();
    let mut book = KeyBook::default();
    let end = robots
        .iter()
        .filter_map(|r| r.times.last())
        .max()
        .copied()
        .unwrap_or(0);
    let start = robots.iter().map(|r| r.odometry[0].t_ns).min().unwrap_or(0);
    // Robots take turns in steps of one frame period (of 20 ms when robot readings are
    // fused), so that the joint filter's map is every robot's up to about the same time.
    let period = if opts.robot_readings {
        ROBOT_READING_STEP_NS
    } else {
        FRAME_PERIOD_NS
    };
    let mut readings: Vec<(u64, usize, usize, f64, f64)> = Vec::new();
    if opts.robot_readings {
        for (a, r) in robots.iter().enumerate() {
            for (t, other, range_m, bearing_rad) in &r.robot_rows {
                if let Some(b) = robots.iter().position(|x| &x.name == other) {
                    readings.push((*t, a, b, *range_m, *bearing_rad));
                }
            }
        }
        readings.sort_by_key(|x| (x.0, x.1, x.2));
    }
    let gate = (opts.association != AssociationKind::Id).then_some(CHI2_2DOF_99);
    let (mut next, mut applied, mut gated, mut unusable) = (0, 0usize, 0usize, 0usize);
    let mut until = start;
    while until <= end {
        until += period;
        for (k, r) in robots.iter().enumerate() {
            joint.select(k);
            let assoc = &mut assocs[k];
            let mut observe = |i: usize, b: &mut dyn Backend| {
                let (t, readings) = &r.frames[i];
                assoc.observe(&mut book, *t, readings, b)
            };
            steppers[k].step_until(
                &mut joint,
                &r.sensor_noise,
                cfg,
                until,
                &|f| observer.progress(&r.name, f),
                &mut observe,
            );
        }
        // The step's robot-to-robot readings, each a joint factor on both robots.
        while next < readings.len() && readings[next].0 <= until {
            let (_, a, b, range_m, bearing_rad) = readings[next];
            let m = RangeBearing {
                key: MapKey(u32::MAX),
                range_m,
                bearing_rad,
                // The reader's sensor.
                noise: robots[a].sensor_noise,
            };
            match joint.robot_reading(a, b, &m, gate) {
                RobotReading::Applied(_) => applied += 1,
                RobotReading::Gated(_) => gated += 1,
                RobotReading::NotApplicable => unusable += 1,
            }
            next += 1;
        }
    }
    let mut map = Vec::new();
    for r in robots {
        observer.done(&r.name);
    }
    // One filter in the first robot's frame, where every robot's start is known exactly: the
    // results stay in it (as the image path's central reference writes them), with one
    // frame-join record per other robot at its first frame (the known transform, nothing
    // matched or sent).
    for (key, pose, cov) in joint.landmarks() {
        let owner = book
            .owner_of(key)
            .ok_or_else(|| crate::team::unbooked(key))?;
        let c = cov.fixed_view::<3, 3>(0, 0);
        map.push(MapLandmarkRow {
            landmark_key: LandmarkKey {
                robot: owner.to_owned(),
                index: key.0,
            },
            tag_id: TagId(book.tag_of(key).ok_or_else(|| crate::team::unbooked(key))?),
            world_from_tag: pose.to_isometry(),
            position_variance: Vector3::new(c[(0, 0)], c[(1, 1)], c[(2, 2)]),
        });
    }
    let merges = robots
        .iter()
        .enumerate()
        .skip(1)
        .map(|(k, r)| nekton_dataset::MergeRecord {
            timestamp: Nanos(r.times.first().copied().unwrap_or(0)),
            robots: [robots[0].name.clone(), r.name.clone()],
            matched: Vec::new(),
            a_from_b: world_from_map(&common_from_start[k]).to_isometry(),
            bytes: 0,
            received: Vec::new(),
            revoked: false,
        })
        .collect();
    let solver = crate::team::SolverCounts::of(&joint);
    let outcomes = robots
        .iter()
        .zip(steppers)
        .zip(assocs)
        .enumerate()
        .map(|(k, ((r, step), assoc))| {
            // One filter for every robot: its solver counts are reported once, with robot 0.
            let counts = if k == 0 {
                solver
            } else {
                crate::team::SolverCounts::default()
            };
            outcome(
                r,
                &step.finish(),
                assoc,
                counts,
                &TeamFrame::own(RobotIndex::from_byte(0)),
            )
        })
        .collect();
    Ok(RecordedRun {
        robots: outcomes,
        map,
        merges,
        comm: Vec::new(),
        team_ms: Vec::new(),
        lines: vec![format!(
            "central: one joint EKF over {}, started at their true initial poses; {}",
            crate::text::count(robots.len(), "robot"),
            if opts.robot_readings {
                format!(
                    "robot-to-robot readings: {applied} fused, {gated} refused by the χ²₂ 99 % \
                     gate, {unusable} not usable"
                )
            } else {
                "robot-to-robot readings not used (--robot-readings fuses them)".to_owned()
            }
        )],
    })
}

fn outcome(
    r: &RecordedRobot,
    report: &nekton_seif::stepper::RunReport,
    assoc: RangeBearingAssociator,
    solver: crate::team::SolverCounts,
    frame: &TeamFrame,
) -> RecordedOutcome {
    let (trajectory, covariance) = crate::team::frame_rows(report, frame);
    RecordedOutcome {
        name: r.name.clone(),
        trajectory,
        covariance,
        readings: assoc.associations.len(),
        rejected: assoc.rejected,
        associations: assoc.associations,
        backend_ms: report.frames.iter().map(|f| f.backend_ms).collect(),
        observe_ms: report.frames.iter().map(|f| f.observe_ms).collect(),
        map_size: report
            .frames
            .iter()
            .map(|f| (f.landmarks, f.active))
            .collect(),
        frames_total: report.frames_total,
        robot_readings: r.robot_readings,
        solver,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nekton_seif::stepper::Sensor;

    /// An EKF at the origin that has mapped landmark 7 at (3, 0) and landmark 8 at (0, 2) from
    /// readings, then `method`'s decisions on a frame of readings.
    fn decide(method: AssociationKind, readings: &[Reading]) -> (Vec<AssociationRow>, usize) {
        let mut filter = Ekf::new(
            NavState {
                p: Vector3::zeros(),
                v: Vector3::zeros(),
                q: nalgebra::UnitQuaternion::identity(),
                bg: Vector3::zeros(),
                ba: Vector3::zeros(),
            },
            &planar_initial_covariance(GAUGE_SIGMA),
        );
        let mut book = KeyBook::default();
        let mut first = RangeBearingAssociator {
            robot: "r".into(),
            noise: RANGE_BEARING_NOISE,
            method: AssociationKind::Id,
            associations: Vec::new(),
            rejected: 0,
        };
        let seen = [
            Reading {
                index: 0,
                landmark: 7,
                range_m: 3.0,
                bearing_rad: 0.0,
            },
            Reading {
                index: 1,
                landmark: 8,
                range_m: 2.0,
                bearing_rad: std::f64::consts::FRAC_PI_2,
            },
        ];
        for _ in 0..5 {
            let obs = first.observe(&mut book, 0, &seen, &mut filter);
            RANGE_BEARING_NOISE.update(&mut filter, &obs, &config().noise);
        }
        let mut assoc = RangeBearingAssociator {
            robot: "r".into(),
            noise: RANGE_BEARING_NOISE,
            method,
            associations: Vec::new(),
            rejected: 0,
        };
        let obs = assoc.observe(&mut book, 1, readings, &mut filter);
        assert_eq!(obs.len() + assoc.rejected, readings.len());
        (assoc.associations, assoc.rejected)
    }

    fn reading(index: u32, landmark: u32, range_m: f64, bearing_rad: f64) -> Reading {
        Reading {
            index,
            landmark,
            range_m,
            bearing_rad,
        }
    }

    #[test]
    fn nn_and_jcbb_reject_an_outlier_that_id_takes() {
        // Landmark 7 read 1.5 m long (10 σ), landmark 8 as mapped, landmark 9 for the first time.
        let frame = [
            reading(0, 7, 4.5, 0.0),
            reading(1, 8, 2.02, std::f64::consts::FRAC_PI_2),
            reading(2, 9, 1.0, -1.0),
        ];
        let key = |k: u32| {
            AssociationTarget::Existing(LandmarkKey {
                robot: "r".into(),
                index: k,
            })
        };
        let (id, rejected) = decide(AssociationKind::Id, &frame);
        assert_eq!(rejected, 0);
        assert_eq!(id[0].landmark_key, key(0));
        assert_eq!(id[1].landmark_key, key(1));
        assert_eq!(id[2].landmark_key, AssociationTarget::New(2));
        for method in [AssociationKind::Nn, AssociationKind::Jcbb] {
            let (rows, rejected) = decide(method, &frame);
            assert_eq!(rejected, 1, "{method:?}");
            // Far beyond the gate, and still not a second landmark 7: codes are unique.
            assert_eq!(
                rows[0].landmark_key,
                AssociationTarget::Reject,
                "{method:?}"
            );
            assert!(rows[0].score > 50.0, "{method:?}: d² {}", rows[0].score);
            assert_eq!(rows[1].landmark_key, key(1), "{method:?}");
            assert!(rows[1].score < CHI2_2DOF_99);
            assert_eq!(
                rows[2].landmark_key,
                AssociationTarget::New(2),
                "{method:?}"
            );
            // The row names the reading's index among its timestamp's rows.
            assert_eq!(
                rows.iter().map(|r| r.detection).collect::<Vec<_>>(),
                [0, 1, 2]
            );
        }
    }

    #[test]
    fn jcbb_drops_the_pairing_that_is_jointly_incompatible() {
        // Both readings pass their own gate, each off by about 3 σ in opposite bearings: the
        // robot's heading cannot explain both at once, so the joint test keeps one.
        let s = RANGE_BEARING_NOISE.bearing_rad;
        let frame = [
            reading(0, 7, 3.0, 3.2 * s),
            reading(1, 8, 2.0, std::f64::consts::FRAC_PI_2 - 3.2 * s),
        ];
        let (nn, nn_rejected) = decide(AssociationKind::Nn, &frame);
        let (jcbb, jcbb_rejected) = decide(AssociationKind::Jcbb, &frame);
        assert_eq!(nn_rejected, 0, "{nn:?}");
        assert!(nn.iter().all(|r| r.score < CHI2_2DOF_99));
        assert_eq!(jcbb_rejected, 1, "{jcbb:?}");
    }
}
