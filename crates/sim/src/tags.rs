//! Tag layout: where each physical tag lies, which id it carries, how it is oriented.
//!
//! Positions come from Poisson-disc sampling (Bridson 2007, deterministic under the scenario's
//! `tags.layout` stream) over the seabed shrunk by half the spacing, shuffled, of which the
//! first `count` are kept; or from a centred grid. Each tag lies flat on the local slope
//! (z_T = −normal, the apriltag frame's z points into the tag) with a yaw jitter, raised so
//! that it rests `TAG_CLEARANCE_M` above the highest seabed point under it, like a plate. Ids: with `count ≤ id_pool` all
//! distinct, drawn from `0..id_pool`; otherwise id `i mod id_pool` for the i-th tag, shuffled,
//! so every id is used ⌊count/id_pool⌋ or one more times.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use nekton_geom::Pose;
use nekton_scenario::{Layout, Scenario};
use rand::Rng;
use rand::seq::SliceRandom;

use crate::SimError;
use crate::terrain::Terrain;

/// Clearance between a tag's plane and the highest point of the seabed under it, metres: the
/// plate rests on the ripple crests, not inside them.
pub const TAG_CLEARANCE_M: f64 = 0.005;
/// Samples per side of the grid over the tag's outer square used to find that highest point.
const FOOTPRINT_SAMPLES: usize = 9;
/// Candidates tried around each active sample in Bridson's algorithm.
const BRIDSON_TRIES: u32 = 30;

/// One physical tag.
#[derive(Debug, Clone, PartialEq)]
pub struct Tag {
    /// Index of the physical tag (0..count): the landmark's identity in the truth.
    pub landmark: u32,
    /// The code it carries; repeats when `id_pool < count`.
    pub tag_id: u32,
    /// Side of the black square, metres.
    pub size_m: f64,
    /// T_W_T.
    pub world_from_tag: Pose,
}

fn bridson(rng: &mut impl Rng, half: [f64; 2], spacing: f64) -> Vec<[f64; 2]> {
    let cell = spacing / std::f64::consts::SQRT_2;
    // Cell counts over the validated seabed, far inside usize: rounding up is the intent.
    #[allow(clippy::cast_possible_truncation)]
    let (nx, ny) = (
        ((2.0 * half[0] / cell).ceil() as usize).max(1),
        ((2.0 * half[1] / cell).ceil() as usize).max(1),
    );
    let mut grid: Vec<Option<usize>> = vec![None; nx * ny];
    // Cell indices of points on the seabed: flooring, then clamping to the grid, is the intent.
    #[allow(clippy::cast_possible_truncation)]
    let cell_of = |p: [f64; 2]| {
        let i = (((p[0] + half[0]) / cell) as usize).min(nx - 1);
        let j = (((p[1] + half[1]) / cell) as usize).min(ny - 1);
        (i, j)
    };
    let mut points: Vec<[f64; 2]> = Vec::new();
    let mut active: Vec<usize> = Vec::new();
    let first = [
        rng.random_range(-half[0]..=half[0]),
        rng.random_range(-half[1]..=half[1]),
    ];
    let (i, j) = cell_of(first);
    grid[j * nx + i] = Some(0);
    points.push(first);
    active.push(0);
    while !active.is_empty() {
        let a = rng.random_range(0..active.len());
        let centre = points[active[a]];
        let mut placed = false;
        for _ in 0..BRIDSON_TRIES {
            let r = spacing * (1.0 + rng.random::<f64>());
            let theta = std::f64::consts::TAU * rng.random::<f64>();
            let p = [centre[0] + r * theta.cos(), centre[1] + r * theta.sin()];
            if p[0].abs() > half[0] || p[1].abs() > half[1] {
                continue;
            }
            let (ci, cj) = cell_of(p);
            let far_enough = (cj.saturating_sub(2)..(cj + 3).min(ny)).all(|gj| {
                (ci.saturating_sub(2)..(ci + 3).min(nx)).all(|gi| {
                    grid[gj * nx + gi].is_none_or(|k| {
                        let q = points[k];
                        (q[0] - p[0]).hypot(q[1] - p[1]) >= spacing
                    })
                })
            });
            if far_enough {
                grid[cj * nx + ci] = Some(points.len());
                active.push(points.len());
                points.push(p);
                placed = true;
                break;
            }
        }
        if !placed {
            active.swap_remove(a);
        }
    }
    points
}

/// `count` grid points over the seabed (`size_m`, centred on the origin) at `pitch`: the grid of
/// [`nekton_scenario::grid_shape`] (so its capacity is the one `validate` states), filled as a
/// centred block of the seabed's aspect (every point when `count` is the capacity), row by row.
// Grid counts over the validated seabed and tag count, far inside usize: rounding up is the
// intent.
#[allow(clippy::cast_possible_truncation)]
fn grid(size_m: [f64; 2], pitch: f64, count: usize) -> Vec<[f64; 2]> {
    let (nx, ny) = nekton_scenario::grid_shape(size_m, pitch);
    let (nx, ny) = (nx as usize, ny as usize);
    if count == 0 || nx == 0 || ny == 0 {
        return Vec::new();
    }
    let aspect = nx as f64 / ny as f64;
    let mut cols = ((count as f64 * aspect).sqrt().ceil() as usize).clamp(1, nx);
    let mut rows = count.div_ceil(cols);
    if rows > ny {
        rows = ny;
        cols = count.div_ceil(rows).min(nx);
    }
    let x0 = -(cols as f64 - 1.0) * pitch / 2.0;
    let y0 = -(rows as f64 - 1.0) * pitch / 2.0;
    (0..rows)
        .flat_map(|r| (0..cols).map(move |c| [x0 + c as f64 * pitch, y0 + r as f64 * pitch]))
        .take(count)
        .collect()
}

/// T_W_T for a tag of side `size_m` lying on the seabed at (x, y) with yaw `yaw` about the
/// normal: tangent to the local slope, raised until its outer square clears the seabed.
fn lying_pose(terrain: &Terrain, x: f64, y: f64, yaw: f64, size_m: f64) -> Pose {
    let half = nekton_geom::tag::tag_outer_size(size_m) / 2.0;
    let n = terrain.normal_over(x, y, half);
    let z_t = -n;
    // x_T starts east (rotated by yaw in the horizontal plane), projected onto the tag plane.
    let heading = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let x_t = (heading - z_t * z_t.dot(&heading)).normalize();
    let y_t = z_t.cross(&x_t);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x_t, y_t, z_t]));
    let base = Vector3::new(x, y, terrain.height(x, y));
    // Highest seabed point above the tag plane (measured along the normal) under the tag.
    let n_s = FOOTPRINT_SAMPLES;
    let mut lift: f64 = 0.0;
    for i in 0..n_s * n_s {
        let u = ((i % n_s) as f64 / (n_s - 1) as f64 * 2.0 - 1.0) * half;
        let v = ((i / n_s) as f64 / (n_s - 1) as f64 * 2.0 - 1.0) * half;
        let p = base + x_t * u + y_t * v;
        let ground = Vector3::new(p.x, p.y, terrain.height(p.x, p.y));
        lift = lift.max((ground - base).dot(&n));
    }
    let centre = base + n * (lift + TAG_CLEARANCE_M);
    Pose::new(UnitQuaternion::from_rotation_matrix(&r), centre)
}

/// Lays out the scenario's tags on `terrain`.
pub fn layout(scenario: &Scenario, terrain: &Terrain) -> Result<Vec<Tag>, SimError> {
    let t = &scenario.tags;
    let count = t.count as usize;
    let mut rng = scenario.rng("tags.layout");
    let margin = t.min_spacing_m / 2.0;
    let [hx, hy] = terrain.half_size();
    let half = [hx - margin, hy - margin];
    if count > 0 && (half[0] <= 0.0 || half[1] <= 0.0) {
        return Err(SimError::Scenario(format!(
            "tags.min_spacing_m = {}: wider than the seabed",
            t.min_spacing_m
        )));
    }
    let positions = match t.layout {
        Layout::Random if count > 0 => {
            let mut all = bridson(&mut rng, half, t.min_spacing_m);
            all.shuffle(&mut rng);
            all
        }
        Layout::Random => Vec::new(),
        Layout::Grid => grid(scenario.seabed.size_m, t.min_spacing_m, count),
    };
    if positions.len() < count {
        return Err(SimError::Scenario(format!(
            "tags.count = {count}: only {} tags fit at tags.min_spacing_m = {} ({:?} layout)",
            positions.len(),
            t.min_spacing_m,
            t.layout
        )));
    }
    let mut ids: Vec<u32> = if t.count <= t.id_pool {
        let mut pool: Vec<u32> = (0..t.id_pool).collect();
        pool.shuffle(&mut rng);
        pool.truncate(count);
        pool
    } else {
        let mut ids: Vec<u32> = (0..t.count).map(|i| i % t.id_pool).collect();
        ids.shuffle(&mut rng);
        ids
    };
    ids.truncate(count);
    let mut yaw_rng = scenario.rng("tags.yaw");
    let jitter = t.yaw_jitter_deg.to_radians();
    Ok(positions
        .into_iter()
        .take(count)
        .zip(ids)
        .zip(0..t.count)
        .map(|(([x, y], tag_id), landmark)| {
            let yaw = jitter * nekton_scenario::rng::gaussian(&mut yaw_rng);
            Tag {
                landmark,
                tag_id,
                size_m: t.size_m,
                world_from_tag: lying_pose(terrain, x, y, yaw, t.size_m),
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(tags: &str) -> Scenario {
        Scenario::from_toml_str(&format!(
            "seed = 5\n[tags]\n{tags}\n[[robot]]\nname = \"a\"\nstart = [0.0, 0.0, -5.0, 0.0]\n"
        ))
        .unwrap()
    }

    fn lay(s: &Scenario) -> Vec<Tag> {
        layout(s, &Terrain::new(s)).unwrap()
    }

    #[test]
    fn random_layout_keeps_spacing_and_stays_on_the_seabed() {
        let s = scenario("count = 300\nmin_spacing_m = 1.5\nid_pool = 300");
        let tags = lay(&s);
        assert_eq!(tags.len(), 300);
        let terrain = Terrain::new(&s);
        for (i, a) in tags.iter().enumerate() {
            let p = a.world_from_tag.translation;
            assert!(p.x.abs() <= 20.0 - 0.75 && p.y.abs() <= 20.0 - 0.75);
            let lift = p.z - terrain.height(p.x, p.y);
            // Resting on ripple crests: a few centimetres at most above the seabed.
            assert!(
                lift > TAG_CLEARANCE_M - 1e-9 && lift < 0.06,
                "tag {i} lies on the seabed: {lift}"
            );
            for b in &tags[..i] {
                let q = b.world_from_tag.translation;
                // Centres were sampled ≥ 1.5 apart; raising along the normal moves them < 1 cm.
                assert!((p.xy() - q.xy()).norm() >= 1.5 - 0.01);
            }
        }
    }

    #[test]
    fn tags_face_up_along_the_local_normal() {
        let s = scenario("count = 20");
        let terrain = Terrain::new(&s);
        for tag in lay(&s) {
            let p = tag.world_from_tag.translation;
            let z_t = tag.world_from_tag.rotation * Vector3::z();
            // The slope at the tag's scale, taken where the centre was sampled (a few mm away).
            let n = terrain.normal_over(p.x, p.y, nekton_geom::tag::tag_outer_size(0.25) / 2.0);
            assert!(
                (z_t + n).norm() < 2e-2,
                "z_T points into the seabed: {}",
                (z_t + n).norm()
            );
            assert!(z_t.z < -0.9);
            let corner_ground = tag
                .world_from_tag
                .transform_point(&Vector3::new(0.15, 0.15, 0.0));
            assert!(
                corner_ground.z > terrain.height(corner_ground.x, corner_ground.y),
                "above the seabed"
            );
        }
    }

    #[test]
    fn ids_are_distinct_or_reused_evenly() {
        let tags = lay(&scenario("count = 20\nid_pool = 100"));
        let mut ids: Vec<u32> = tags.iter().map(|t| t.tag_id).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), 20, "distinct");
        assert!(ids.iter().all(|&i| i < 100));
        let tags = lay(&scenario("count = 90\nid_pool = 30"));
        let mut uses = [0u32; 30];
        for t in &tags {
            uses[t.tag_id as usize] += 1;
        }
        assert!(
            uses.iter().all(|&u| u == 3),
            "every id exactly 3 times: {uses:?}"
        );
    }

    #[test]
    fn grid_layout_is_a_centred_grid() {
        let tags = lay(&scenario(
            "count = 9\nlayout = \"grid\"\nmin_spacing_m = 2.0",
        ));
        let mut xs: Vec<f64> = tags
            .iter()
            .map(|t| t.world_from_tag.translation.x)
            .collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup_by(|a, b| (*a - *b).abs() < 0.05);
        // Raising each tag along its normal moves its centre by millimetres.
        assert_eq!(xs.len(), 3);
        for (x, want) in xs.iter().zip([-2.0, 0.0, 2.0]) {
            assert!((x - want).abs() < 0.02, "{xs:?}");
        }
    }

    /// The grid covers a rectangular seabed at its pitch: its capacity is the one `validate`
    /// counts (80 × 30 m at 2 m: 40 × 15), whatever the count, and a full grid fills the seabed.
    #[test]
    fn grid_capacity_is_the_seabeds_and_validate_agrees() {
        let on_80_by_30 = |count: u32| {
            Scenario::from_toml_str(&format!(
                "seed = 5\n[seabed]\nsize_m = [80.0, 30.0]\n[tags]\ncount = {count}\n\
                 layout = \"grid\"\nmin_spacing_m = 2.0\n[[robot]]\nname = \"a\"\n\
                 start = [0.0, 0.0, -5.0, 0.0]\n"
            ))
        };
        for count in [600, 470, 400] {
            let s = on_80_by_30(count).unwrap();
            assert_eq!(nekton_scenario::tag_capacity(&s), 600);
            assert_eq!(lay(&s).len(), count as usize);
        }
        let tags = lay(&on_80_by_30(600).unwrap());
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for t in &tags {
            let p = t.world_from_tag.translation;
            for (k, v) in [p.x, p.y].into_iter().enumerate() {
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
        }
        // 40 columns from −39 to 39 m, 15 rows from −14 to 14 m (within mm: tags are raised
        // along their normals).
        assert!(
            (lo[0] + 39.0).abs() < 0.05 && (hi[0] - 39.0).abs() < 0.05,
            "{lo:?} {hi:?}"
        );
        assert!(
            (lo[1] + 14.0).abs() < 0.05 && (hi[1] - 14.0).abs() < 0.05,
            "{lo:?} {hi:?}"
        );
        // One more is refused by validate, stating the capacity.
        let e = on_80_by_30(601).unwrap_err().to_string();
        assert!(e.contains("at most 600 for layout Grid"), "{e}");
    }

    #[test]
    fn more_tags_than_fit_is_an_error() {
        // Passes the scenario's conservative capacity check only when the area allows; force
        // the sampler's own limit with a tiny seabed.
        let mut s = scenario("count = 10\nmin_spacing_m = 1.0");
        s.seabed.size_m = [3.0, 3.0];
        let e = layout(&s, &Terrain::new(&s)).unwrap_err().to_string();
        assert!(e.contains("tags.count = 10: only"), "{e}");
    }

    #[test]
    fn layout_is_deterministic() {
        let s = scenario("count = 50");
        assert_eq!(lay(&s), lay(&s));
    }
}
