//! `nekton run` on a recorded dataset (format 3: `odom0/` wheel odometry and `rb0/`
//! range–bearing readings of point landmarks, as `nekton import mrclam` writes): each robot's
//! odometry through the planar motion model and its readings through the range–bearing model,
//! into the same estimators (SEIF, ESEIF, EKF) that the image path drives, and the same
//! RESULTS/ files.
//!
//! A frame is each time a robot has readings, and every [`FRAME_PERIOD_NS`] between them (so the
//! trajectory has poses where the robot sees nothing). Readings of other robots are counted
//! and not used (robot-to-robot factors are not built yet). Modes: `alone` (each robot its own
//! map, from its own start), `dead-reckoning` (odometry only: the baseline), and `central`
//! (one joint EKF over every robot and one map, robots started at their true initial poses
//! relative to the first robot's, as the image path's central reference is).

use anyhow::anyhow;
use nalgebra::{DMatrix, Vector3};
use nekton_dataset::{
    AssociationRow, AssociationTarget, CovarianceRow, DatasetDir, LandmarkKey, MapLandmarkRow,
    Nanos, Stream, Subject, TagId, TumRow,
};
use nekton_geom::{MapKey, Pose};
use nekton_seif::model::{
    LandmarkMeasurement, Linearised, OdometryNoise, OdometryReading, RangeBearing,
    RangeBearingNoise, planar_initial_covariance,
};
use nekton_seif::pipeline::{PipelineConfig, PointObservation, Stepper};
use nekton_seif::{Backend, Ekf, MeasurementNoise, NavState};
use std::collections::BTreeMap;

use crate::association::{FilterRole, KeyBook, filter_at};
use crate::error::bad_input;
use crate::observer::Observer;
use crate::options::*;

/// Frames between readings: one every 0.25 s.
pub const FRAME_PERIOD_NS: u64 = 250_000_000;

/// The noise values the recorded path assumes: stated, not fitted to the ground truth.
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

/// χ²₂ at 99.9999 %: a reading whose landmark is farther than this is a new landmark.
pub const CHI2_2DOF_999999: f64 = 27.631_021_115_928_547;

/// Whether the dataset is a recorded one: every robot has `odom0/` and `rb0/` and no camera.
pub fn is_recorded(ds: &DatasetDir) -> bool {
    !ds.robots().is_empty()
        && ds.robots().iter().all(|r| {
            ds.has_stream(r, Stream::Odom0)
                && ds.has_stream(r, Stream::Rb0)
                && !ds.has_stream(r, Stream::Cam0)
        })
}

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
pub struct RecordedRobot {
    name: String,
    odometry: Vec<OdometryReading>,
    frames: Vec<(u64, Vec<Reading>)>,
    times: Vec<u64>,
    /// Readings of other robots (not used).
    robot_readings: usize,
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
    let mut by_time: BTreeMap<u64, Vec<Reading>> = BTreeMap::new();
    let mut robot_readings = 0;
    let mut index: (u64, u32) = (u64::MAX, 0);
    for row in ds.read_range_bearing(robot).map_err(bad_input)? {
        let t = row.timestamp.0;
        index = if index.0 == t {
            (t, index.1 + 1)
        } else {
            (t, 0)
        };
        match row.subject {
            Subject::Robot(_) => robot_readings += 1,
            Subject::Landmark(id) => {
                if t >= t0 && t <= t1 {
                    by_time.entry(t).or_default().push(Reading {
                        index: index.1,
                        landmark: id.0,
                        range_m: row.range_m,
                        bearing_rad: row.bearing_rad,
                    });
                }
            }
        }
    }
    let mut times: Vec<u64> = (0..)
        .map(|k| t0 + k * FRAME_PERIOD_NS)
        .take_while(|t| *t <= t1)
        .filter(|t| *t > t0)
        .collect();
    times.extend(by_time.keys().copied().filter(|t| *t > t0));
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
        robot_readings,
    })
}

/// Data association of range–bearing readings (ids are the decoded barcodes):
/// - `id` trusts them;
/// - `nn` pairs a reading with its id's landmark when the innovation passes χ²₂ 99 %;
/// - `jcbb` takes, over the frame's individually compatible pairings, the largest set whose
///   stacked innovation passes the joint gate χ²_{2k} 99 % (ties: the smaller joint d²), with
///   the readings' correlation through the robot's uncertainty (landmark–landmark
///   cross-covariances left out, as the image path's block-diagonal default does).
///
/// With `nn` and `jcbb`, a reading of an unknown id is new, one whose landmark lies beyond
/// χ²₂ 99.9999 % is new too (a duplicate: the rule of the image path, where ids repeat), one in
/// between, or jointly incompatible, is rejected.
struct RangeBearingAssociator {
    robot: String,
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
            let marginals = filter.joint_marginals(&keys);
            let nav = *filter.nav();
            let mut lins: Vec<Option<(usize, Linearised, f64)>> = Vec::new();
            for (r, k) in readings.iter().zip(&known) {
                let lin = k.and_then(|k| {
                    let a = keys.iter().position(|x| *x == k)?;
                    let mean = filter.landmark_mean(k)?;
                    let lin = RangeBearing {
                        key: k,
                        range_m: r.range_m,
                        bearing_rad: r.bearing_rad,
                        noise: RANGE_BEARING_NOISE,
                    }
                    .linearise(&nav, &mean)?;
                    let (ll, xl) = &marginals.landmarks[a];
                    let ll = DMatrix::from_column_slice(6, 6, ll.as_slice());
                    let d2 = lin.mahalanobis(&marginals.robot, &ll, xl)?;
                    Some((a, lin, d2))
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
            let chosen: Vec<usize> = if self.method == AssociationKind::Jcbb {
                jointly_compatible(&compatible, &lins, &marginals)
            } else {
                compatible
            };
            for (i, k) in known.iter().enumerate() {
                decided.push(match (k, &lins[i]) {
                    (None, _) => Decided::New,
                    (Some(k), Some((_, _, d2))) if chosen.contains(&i) => Decided::Pair(*k, *d2),
                    (Some(_), Some((_, _, d2))) if *d2 > CHI2_2DOF_999999 => Decided::New,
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
/// stacked innovation passes χ²_{2k} 99 %, ties by the smaller joint d²; exhaustive (a frame
/// has a handful of readings, at most [`JCBB_MAX_READINGS`] are searched jointly, the rest by
/// their individual gate).
fn jointly_compatible(
    compatible: &[usize],
    lins: &[Option<(usize, Linearised, f64)>],
    marginals: &nekton_seif::backend::JointMarginals,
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
        let Some(d2) = joint_d2(&set, lins, marginals) else {
            continue;
        };
        let half = u32::try_from(set.len()).unwrap_or(u32::MAX);
        let gate = nekton_geom::chi2::quantile_even(0.99, half);
        if d2 > gate {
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

/// The joint d² of the pairings `set`.
fn joint_d2(
    set: &[usize],
    lins: &[Option<(usize, Linearised, f64)>],
    marginals: &nekton_seif::backend::JointMarginals,
) -> Option<f64> {
    let items: Vec<&(usize, Linearised, f64)> = set
        .iter()
        .map(|&i| lins[i].as_ref())
        .collect::<Option<_>>()?;
    let m: usize = items.iter().map(|(_, l, _)| l.residual.len()).sum();
    let mut s = DMatrix::zeros(m, m);
    let mut r = nalgebra::DVector::zeros(m);
    let mut oi = 0;
    for (i, (ai, li, _)) in items.iter().enumerate() {
        let (lli, xli) = &marginals.landmarks[*ai];
        let ni = li.residual.len();
        r.rows_mut(oi, ni).copy_from(&li.residual);
        let mut oj = 0;
        for (j, (aj, lj, _)) in items.iter().enumerate() {
            let nj = lj.residual.len();
            let (_, xlj) = &marginals.landmarks[*aj];
            let mut block = &li.h_robot * &marginals.robot * lj.h_robot.transpose()
                + &li.h_robot * xlj * lj.h_landmark.transpose()
                + &li.h_landmark * xli.transpose() * lj.h_robot.transpose();
            if ai == aj {
                let ll = DMatrix::from_column_slice(6, 6, lli.as_slice());
                block += &li.h_landmark * ll * lj.h_landmark.transpose();
            }
            if i == j {
                block += DMatrix::identity(ni, ni) * li.sigma.powi(2);
            }
            s.view_mut((oi, oj), (ni, nj)).copy_from(&block);
            oj += nj;
        }
        oi += ni;
    }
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

/// Runs every robot of a recorded dataset.
pub(crate) fn run_recorded(
    ds: &DatasetDir,
    opts: &RunOptions,
    observer: &dyn Observer,
) -> anyhow::Result<RecordedRun> {
    if opts.mode == ModeKind::Decentral {
        return Err(bad_input(anyhow!(
            "{}: a recorded dataset (odom0/, rb0/) runs with --mode alone, central or \
             dead-reckoning; decentral map merging of point landmarks is not built yet",
            ds.root().display()
        )));
    }
    if opts.frontend != FrontendKind::Apriltag && opts.frontend != FrontendKind::Labels {
        return Err(bad_input(anyhow!(
            "unsupported front-end for a recorded dataset"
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
    let dead_reckoning = opts.mode == ModeKind::DeadReckoning;
    let mut lines = Vec::new();
    let (outcomes, map) = if opts.mode == ModeKind::Central {
        run_central(ds, &robots, opts, &cfg, observer)?
    } else {
        use rayon::prelude::*;
        let results: Vec<(RecordedOutcome, Vec<MapLandmarkRow>)> = robots
            .par_iter()
            .map(|r| {
                let mut filter = filter_at(
                    opts,
                    FilterRole::Navigation,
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
                let mut assoc = RangeBearingAssociator {
                    robot: r.name.clone(),
                    method: opts.association,
                    associations: Vec::new(),
                    rejected: 0,
                };
                let mut step = Stepper::new(ODOMETRY_NOISE, &r.odometry, &[], &r.times);
                let mut observe = |i: usize, b: &mut dyn Backend| {
                    if dead_reckoning {
                        return Vec::new();
                    }
                    let (t, readings) = &r.frames[i];
                    assoc.observe(&mut book, *t, readings, b)
                };
                step.step_until(
                    filter.as_mut(),
                    &RANGE_BEARING_NOISE,
                    &cfg,
                    u64::MAX,
                    &|f| observer.progress(&r.name, f),
                    &mut observe,
                );
                observer.done(&r.name);
                let report = step.finish();
                let map = map_rows(filter.as_mut(), &book, &r.name);
                let outcome = outcome(
                    r,
                    &report,
                    assoc,
                    crate::team::SolverCounts::of(filter.as_ref()),
                    &Pose::identity(),
                );
                (outcome, map)
            })
            .collect();
        let mut map = Vec::new();
        let mut outcomes = Vec::new();
        for (o, m) in results {
            outcomes.push(o);
            map.extend(m);
        }
        (outcomes, map)
    };
    for o in &outcomes {
        lines.push(format!(
            "{}: {} frames, {} landmark readings ({} rejected), {} readings of robots not used, \
             {} landmarks",
            o.name,
            o.trajectory.len(),
            o.readings,
            o.rejected,
            o.robot_readings,
            map.iter()
                .filter(|m| m.landmark_key.robot == o.name)
                .count()
        ));
    }
    lines.push(format!(
        "noise (every robot, stated defaults): odometry {} m/s/√Hz and {} rad/s/√Hz, range {} m, \
         bearing {} rad",
        ODOMETRY_NOISE.v_density,
        ODOMETRY_NOISE.w_density,
        RANGE_BEARING_NOISE.range_m,
        RANGE_BEARING_NOISE.bearing_rad
    ));
    Ok(RecordedRun {
        robots: outcomes,
        map,
        lines,
    })
}

/// The joint EKF over every robot, each started at its true initial pose relative to the first
/// robot's (the known initial poses of the image path's central reference); results in the
/// first robot's start frame.
fn run_central(
    ds: &DatasetDir,
    robots: &[RecordedRobot],
    opts: &RunOptions,
    cfg: &PipelineConfig,
    observer: &dyn Observer,
) -> anyhow::Result<(Vec<RecordedOutcome>, Vec<MapLandmarkRow>)> {
    let mut starts = Vec::new();
    for r in robots {
        let gt = ds.read_groundtruth_tum(&r.name).map_err(bad_input)?;
        let t0 = r.odometry[0].t_ns;
        let start = gt
            .iter()
            .min_by_key(|g| g.timestamp.0.abs_diff(t0))
            .ok_or_else(|| bad_input(anyhow!("{}/groundtruth/trajectory.tum: no rows", r.name)))?;
        starts.push(Pose::from_isometry(&start.world_from_body));
    }
    let world_from_map = planar_frame(&starts[0]);
    let common_from_start: Vec<Pose> = starts
        .iter()
        .map(|s| world_from_map.inverse() * *s)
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
        .map(|r| Stepper::new(ODOMETRY_NOISE, &r.odometry, &[], &r.times))
        .collect();
    let mut assocs: Vec<RangeBearingAssociator> = robots
        .iter()
        .map(|r| RangeBearingAssociator {
            robot: r.name.clone(),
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
    // Robots take turns in steps of one frame period, so that the joint filter's map is every
    // robot's up to about the same time.
    let mut until = start;
    while until <= end {
        until += FRAME_PERIOD_NS;
        for (k, r) in robots.iter().enumerate() {
            joint.select(k);
            let assoc = &mut assocs[k];
            let mut observe = |i: usize, b: &mut dyn Backend| {
                let (t, readings) = &r.frames[i];
                assoc.observe(&mut book, *t, readings, b)
            };
            steppers[k].step_until(
                &mut joint,
                &RANGE_BEARING_NOISE,
                cfg,
                until,
                &|f| observer.progress(&r.name, f),
                &mut observe,
            );
        }
    }
    let mut map = Vec::new();
    for r in robots {
        observer.done(&r.name);
    }
    // Each robot's results in its own start frame (eval's map frame of that robot), the
    // landmarks in their creator's: the joint filter's frame is the first robot's, and every
    // robot's start is known exactly in it.
    let own_from_common: Vec<Pose> = common_from_start
        .iter()
        .map(|c| planar_frame(c).inverse())
        .collect();
    for (key, pose, cov) in joint.landmarks() {
        let owner = book
            .owner_of(key)
            .ok_or_else(|| crate::team::unbooked(key))?;
        let k = robots
            .iter()
            .position(|r| r.name == owner)
            .ok_or_else(|| crate::team::unbooked(key))?;
        let frame = own_from_common[k];
        let r = frame.rotation.to_rotation_matrix().into_inner();
        let c = r * cov.fixed_view::<3, 3>(0, 0) * r.transpose();
        map.push(MapLandmarkRow {
            landmark_key: LandmarkKey {
                robot: owner.to_owned(),
                index: key.0,
            },
            tag_id: TagId(book.tag_of(key).ok_or_else(|| crate::team::unbooked(key))?),
            world_from_tag: (frame * pose).to_isometry(),
            position_variance: Vector3::new(c[(0, 0)], c[(1, 1)], c[(2, 2)]),
        });
    }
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
            outcome(r, &step.finish(), assoc, counts, &own_from_common[k])
        })
        .collect();
    Ok((outcomes, map))
}

/// The planar frame a robot's start defines: its x, y and heading (eval's map frame).
fn planar_frame(world_from_start: &Pose) -> Pose {
    let forward = world_from_start.rotation * Vector3::x();
    let yaw = forward.y.atan2(forward.x);
    let p = world_from_start.translation;
    Pose::new(
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        Vector3::new(p.x, p.y, 0.0),
    )
}

/// The filter's landmarks as map rows, keys named by the robot that made them.
fn map_rows(filter: &mut dyn Backend, book: &KeyBook, robot: &str) -> Vec<MapLandmarkRow> {
    filter
        .landmarks()
        .into_iter()
        .filter_map(|(key, pose, cov)| {
            let c = cov.fixed_view::<3, 3>(0, 0);
            Some(MapLandmarkRow {
                landmark_key: LandmarkKey {
                    robot: robot.to_owned(),
                    index: key.0,
                },
                tag_id: TagId(book.tag_of(key)?),
                world_from_tag: pose.to_isometry(),
                position_variance: Vector3::new(c[(0, 0)], c[(1, 1)], c[(2, 2)]),
            })
        })
        .collect()
}

fn outcome(
    r: &RecordedRobot,
    report: &nekton_seif::pipeline::RunReport,
    assoc: RangeBearingAssociator,
    solver: crate::team::SolverCounts,
    frame: &Pose,
) -> RecordedOutcome {
    RecordedOutcome {
        name: r.name.clone(),
        trajectory: report
            .frames
            .iter()
            .map(|f| TumRow {
                timestamp: Nanos(f.t_ns),
                world_from_body: (*frame * f.pose).to_isometry(),
            })
            .collect(),
        covariance: report
            .frames
            .iter()
            .map(|f| {
                // Position rotated into `frame`; the rotation is a right perturbation in B.
                let mut spin = nalgebra::Matrix6::identity();
                spin.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(frame.rotation.to_rotation_matrix().matrix());
                CovarianceRow {
                    timestamp: Nanos(f.t_ns),
                    covariance: spin * f.covariance * spin.transpose(),
                }
            })
            .collect(),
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
