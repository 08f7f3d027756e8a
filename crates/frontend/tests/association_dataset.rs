//! Data association on a simulated `four-auvs-reuse` dataset (every tag id used three times)
//! with oracle poses: `jcbb` must be near perfect and `id` visibly worse.
//!
//! Set-up. Each robot keeps its own map, as the per-robot filter does. The observations are
//! the simulator's exact labels (`labels/visible.csv` without images) plus independent
//! Gaussian corner noise of [`CORNER_SIGMA_PX`]. The oracle predictor projects each mapped
//! landmark's true pose from the robot's true pose through the camera model
//! (`PinholeRadtan::project`, `sim.body_from_camera`), and its covariance is what a filter
//! with [`POSE_SIGMA_M`] / [`POSE_SIGMA_DEG`] of uncertainty (per axis) on the robot pose and
//! on each landmark pose would predict, propagated through central-difference Jacobians. A
//! detection declared new adds a map entry for the physical tag it truly is, with its true
//! pose (what a perfect back-end would initialise); a wrong "new" for a mapped tag adds a
//! duplicate, whose later matches count as correct, like the majority labelling of the
//! evaluation (DESIGN.md).
//!
//! The predictor hands every mapped landmark in front of the camera, in view or not, so that
//! `id` is the naive global id lookup; to save time it skips landmarks whose id no detection of
//! the frame carries, which every method ignores anyway.

// Test code: panics on broken fixtures are the point; the table is for `--nocapture`.
#![allow(clippy::unwrap_used, clippy::print_stderr)]

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{SMatrix, SVector, Vector2, Vector6};
use nekton_frontend::{
    AssociationConfig, Candidate, MapPredictor, Method, Observed, Target, associate,
    associate_detailed,
};
use nekton_geom::camera::PinholeRadtan;
use nekton_geom::{MapKey, Pose, tag::tag_corners_in_tag};
use nekton_scenario::Scenario;
use rand_distr::{Distribution, Normal};

/// Corner noise added to the exact labels, and the σ association is told, pixels.
const CORNER_SIGMA_PX: f64 = 0.5;
/// Position uncertainty (per axis) of the robot pose and of each landmark pose, metres.
const POSE_SIGMA_M: f64 = 0.02;
/// Attitude uncertainty (per axis) of the robot pose and of each landmark pose, degrees.
const POSE_SIGMA_DEG: f64 = 0.5;
/// Central-difference step of the covariance Jacobians (metres and radians).
const JACOBIAN_STEP: f64 = 1e-6;
/// Corners closer to the camera plane than this (metres) do not give a prediction.
const MIN_DEPTH_M: f64 = 0.05;

/// `jcbb`'s required precision and recall (the acceptance bar).
const JCBB_MIN: f64 = 0.99;
/// "Visibly worse": `id`'s fraction of wrong matches must be at least three times the 1% that
/// `jcbb` is allowed (measured 5.7%: every sighting of a tag whose id twin the robot mapped
/// first goes to the twin) ...
const ID_MIN_WRONG_FRACTION: f64 = 0.03;
/// ... and that many wrong matches at least (measured 225 of 3925), so that it is not noise.
const ID_MIN_WRONG_MATCHES: u64 = 100;

/// One landmark of a robot's test map.
struct Entry {
    key: MapKey,
    tag_id: u32,
    /// The physical tag it was created for.
    landmark: u32,
    world_from_tag: Pose,
}

/// The oracle predictor of one frame.
struct Oracle {
    candidates: Vec<Candidate>,
    /// Per key, `d corners / d robot pose` (8x6) times the robot's √Σ, for the
    /// cross-covariances; `None` when the predictor is to report none.
    robot_jacobians: Option<BTreeMap<MapKey, SMatrix<f64, 8, 6>>>,
}

impl MapPredictor for Oracle {
    fn candidates(&self) -> Vec<Candidate> {
        self.candidates.clone()
    }

    fn cross_covariance(&self, a: MapKey, b: MapKey) -> Option<SMatrix<f64, 8, 8>> {
        let jacobians = self.robot_jacobians.as_ref()?;
        Some(jacobians[&a] * jacobians[&b].transpose())
    }
}

/// Corners of `world_from_tag` seen from `world_from_camera`; `None` behind the camera.
fn project(
    camera: &PinholeRadtan,
    world_from_camera: &Pose,
    world_from_tag: &Pose,
    size_m: f64,
) -> Option<SVector<f64, 8>> {
    let camera_from_tag = world_from_camera.inverse() * *world_from_tag;
    let mut out = SVector::<f64, 8>::zeros();
    for (c, p) in tag_corners_in_tag(size_m).iter().enumerate() {
        let in_camera = camera_from_tag.transform_point(p);
        if in_camera.z < MIN_DEPTH_M {
            return None;
        }
        let px = camera.project(&in_camera)?;
        out[2 * c] = px.x;
        out[2 * c + 1] = px.y;
    }
    Some(out)
}

/// `√Σ` of a pose: diag(σ_m, σ_m, σ_m, σ_rad, σ_rad, σ_rad) in `[rho; phi]` order.
fn pose_sqrt_covariance() -> SMatrix<f64, 6, 6> {
    let r = POSE_SIGMA_DEG.to_radians();
    SMatrix::from_diagonal(&Vector6::new(
        POSE_SIGMA_M,
        POSE_SIGMA_M,
        POSE_SIGMA_M,
        r,
        r,
        r,
    ))
}

/// Predicted corners and `(J_robot √Σ, J_landmark √Σ)`, by central differences on the right
/// perturbations of `world_from_body` and `world_from_tag`.
fn predict(
    camera: &PinholeRadtan,
    world_from_body: &Pose,
    body_from_camera: &Pose,
    world_from_tag: &Pose,
    size_m: f64,
) -> Option<(SVector<f64, 8>, SMatrix<f64, 8, 6>, SMatrix<f64, 8, 6>)> {
    let corners =
        |body: &Pose, tag: &Pose| project(camera, &(*body * *body_from_camera), tag, size_m);
    let predicted = corners(world_from_body, world_from_tag)?;
    let mut j_robot = SMatrix::<f64, 8, 6>::zeros();
    let mut j_landmark = SMatrix::<f64, 8, 6>::zeros();
    for i in 0..6 {
        let mut d = Vector6::zeros();
        d[i] = JACOBIAN_STEP;
        let robot = (corners(&world_from_body.retract(&d), world_from_tag)?
            - corners(&world_from_body.retract(&-d), world_from_tag)?)
            / (2.0 * JACOBIAN_STEP);
        let landmark = (corners(world_from_body, &world_from_tag.retract(&d))?
            - corners(world_from_body, &world_from_tag.retract(&-d))?)
            / (2.0 * JACOBIAN_STEP);
        j_robot.set_column(i, &robot);
        j_landmark.set_column(i, &landmark);
    }
    let sqrt = pose_sqrt_covariance();
    Some((predicted, j_robot * sqrt, j_landmark * sqrt))
}

/// Counts of one method over the whole dataset.
///
/// - `matches`: decisions `Existing(key)`.
/// - `correct`: matches whose map entry was created for the detection's physical tag (its
///   label's `landmark`).
/// - `mapped`: detections whose physical tag has an entry in the robot's map at the start of
///   the frame (so a right match was possible).
/// - precision = `correct / matches`: of the matches made, the fraction to the right tag;
///   recall = `correct / mapped`: of the detections that could have been matched, the fraction
///   that were, to the right tag. `correct ≤ mapped`, since a correct match needs an entry.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    detections: u64,
    mapped: u64,
    matches: u64,
    correct: u64,
    new: u64,
    /// New for a tag that already had an entry.
    duplicate_new: u64,
    rejected: u64,
    jcbb_fallbacks: u64,
}

impl Counts {
    fn precision(&self) -> f64 {
        self.correct as f64 / self.matches.max(1) as f64
    }

    fn recall(&self) -> f64 {
        self.correct as f64 / self.mapped.max(1) as f64
    }
}

/// A method as run here: `jcbb` with or without the oracle's cross-covariances.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Variant {
    method: Method,
    cross: bool,
}

const VARIANTS: [Variant; 4] = [
    Variant {
        method: Method::Id,
        cross: false,
    },
    Variant {
        method: Method::Nn,
        cross: false,
    },
    Variant {
        method: Method::Jcbb,
        cross: false,
    },
    Variant {
        method: Method::Jcbb,
        cross: true,
    },
];

fn scenario() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/four-auvs-reuse.toml");
    Scenario::load(&path).unwrap()
}

/// Runs `variant` over every robot; per-frame decisions (for the determinism check) and counts.
fn run(
    sim: &nekton_sim::Simulation,
    scenario: &Scenario,
    variant: Variant,
) -> (Vec<Vec<Target>>, Counts) {
    let config = AssociationConfig::default();
    let truth: BTreeMap<u32, &nekton_sim::Tag> = sim.tags.iter().map(|t| (t.landmark, t)).collect();
    let noise = Normal::new(0.0, CORNER_SIGMA_PX).unwrap();
    let mut counts = Counts::default();
    let mut all = Vec::new();
    for robot in &sim.robots {
        // The same noise for every method: a stream per robot, drawn for every label.
        let mut rng = scenario.rng(&format!("test.association.corners/{}", robot.name));
        let mut map: Vec<Entry> = Vec::new();
        for frame in &robot.frames {
            let observed: Vec<Observed> = frame
                .labels
                .iter()
                .map(|l| Observed {
                    tag_id: l.tag_id,
                    corners: l
                        .corners
                        .map(|c| c + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng))),
                })
                .collect();
            if observed.is_empty() {
                continue;
            }
            let mut candidates = Vec::new();
            let mut robot_jacobians = BTreeMap::new();
            for e in &map {
                if !observed.iter().any(|o| o.tag_id == e.tag_id) {
                    continue;
                }
                let size = truth[&e.landmark].size_m;
                let Some((predicted, j_robot, j_landmark)) = predict(
                    &sim.camera,
                    &frame.world_from_body,
                    &sim.body_from_camera,
                    &e.world_from_tag,
                    size,
                ) else {
                    continue;
                };
                candidates.push(Candidate {
                    key: e.key,
                    tag_id: e.tag_id,
                    predicted: std::array::from_fn(|c| {
                        Vector2::new(predicted[2 * c], predicted[2 * c + 1])
                    }),
                    covariance: j_robot * j_robot.transpose() + j_landmark * j_landmark.transpose(),
                });
                robot_jacobians.insert(e.key, j_robot);
            }
            let oracle = Oracle {
                candidates,
                robot_jacobians: variant.cross.then_some(robot_jacobians),
            };
            let result =
                associate_detailed(variant.method, &observed, &oracle, CORNER_SIGMA_PX, &config);
            counts.jcbb_fallbacks += u64::from(result.fell_back_to_nn);
            let mut new_entries = Vec::new();
            for (decision, label) in result.decisions.iter().zip(&frame.labels) {
                let mapped = map.iter().any(|e| e.landmark == label.landmark);
                counts.detections += 1;
                counts.mapped += u64::from(mapped);
                match decision.target {
                    Target::Existing(key) => {
                        counts.matches += 1;
                        let entry = map.iter().find(|e| e.key == key).unwrap();
                        counts.correct += u64::from(entry.landmark == label.landmark);
                    }
                    Target::New => {
                        counts.new += 1;
                        counts.duplicate_new += u64::from(mapped);
                        new_entries.push(Entry {
                            key: MapKey(0),
                            tag_id: label.tag_id,
                            landmark: label.landmark,
                            world_from_tag: truth[&label.landmark].world_from_tag,
                        });
                    }
                    Target::Reject => counts.rejected += 1,
                }
            }
            for mut e in new_entries {
                e.key = MapKey(u32::try_from(map.len()).unwrap());
                map.push(e);
            }
            all.push(result.decisions.iter().map(|d| d.target).collect());
        }
    }
    (all, counts)
}

#[test]
fn jcbb_is_near_perfect_and_id_is_not_under_reused_ids() {
    let scenario = scenario();
    assert!(
        scenario.tags.id_pool < scenario.tags.count,
        "the scenario must reuse ids"
    );
    let sim = nekton_sim::simulate(&scenario, &|_| {}).unwrap();
    let mut results = Vec::new();
    for variant in VARIANTS {
        let (_, counts) = run(&sim, &scenario, variant);
        let name = format!(
            "{}{}",
            variant.method,
            if variant.cross { "+cross" } else { "" }
        );
        eprintln!(
            "{name:>10}: precision {:.4} recall {:.4} ({counts:?})",
            counts.precision(),
            counts.recall()
        );
        results.push((variant, counts));
    }
    let get = |method: Method, cross: bool| {
        results
            .iter()
            .find(|(v, _)| v.method == method && v.cross == cross)
            .unwrap()
            .1
    };
    let (id, nn, jcbb, jcbb_cross) = (
        get(Method::Id, false),
        get(Method::Nn, false),
        get(Method::Jcbb, false),
        get(Method::Jcbb, true),
    );
    // Enough evidence for two-decimal rates, with re-observations of mapped tags.
    assert!(jcbb.detections > 1000 && jcbb.mapped > 500, "{jcbb:?}");
    for (what, c) in [("jcbb", jcbb), ("jcbb+cross", jcbb_cross)] {
        assert!(c.precision() >= JCBB_MIN, "{what} precision: {c:?}");
        assert!(c.recall() >= JCBB_MIN, "{what} recall: {c:?}");
        assert_eq!(
            c.jcbb_fallbacks, 0,
            "{what}: small frames never hit the node cap"
        );
    }
    assert!(
        nn.precision() >= JCBB_MIN && nn.recall() >= JCBB_MIN,
        "{nn:?}"
    );
    assert!(
        id.precision() <= 1.0 - ID_MIN_WRONG_FRACTION
            && id.matches - id.correct >= ID_MIN_WRONG_MATCHES,
        "id should be visibly worse: id {id:?} vs jcbb {jcbb:?}"
    );
}

#[test]
fn association_of_the_dataset_is_deterministic() {
    let scenario = scenario();
    let sim = nekton_sim::simulate(&scenario, &|_| {}).unwrap();
    let variant = Variant {
        method: Method::Jcbb,
        cross: true,
    };
    let (first, _) = run(&sim, &scenario, variant);
    let (second, _) = run(&sim, &scenario, variant);
    assert_eq!(first, second);
    // `associate` is `associate_detailed` without the statistics.
    let observed = [Observed {
        tag_id: sim.tags[0].tag_id,
        corners: [Vector2::new(10.0, 10.0); 4],
    }];
    let empty = Oracle {
        candidates: Vec::new(),
        robot_jacobians: None,
    };
    let config = AssociationConfig::default();
    assert_eq!(
        associate(Method::Jcbb, &observed, &empty, 0.5, &config),
        associate_detailed(Method::Jcbb, &observed, &empty, 0.5, &config).decisions
    );
}
