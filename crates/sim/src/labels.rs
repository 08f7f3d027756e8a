//! Geometric tag visibility labels (no renderer): which tags each camera frame sees and where
//! their corners fall in the distorted image.
//!
//! A tag is labelled when all four corners are in front of the camera, inside the region where
//! the radtan model is valid (normalised radius ≤ 1.2 × the image corner's, the same margin the
//! scenario validation checks monotonicity over), some of its black square projects into the
//! image (corners may fall outside it: a detector still finds many tags cut by the image edge),
//! the camera is on the tag's printed side, and at least `camera.min_visible_fraction` of a
//! 5 × 5 grid of points on the tag is not hidden by the seabed (rays marched through the
//! heightfield).
//!
//! `in_image_fraction` is 1 exactly when all four corners project inside the image (the tag is
//! whole in the image); otherwise it is the share of the projected outline's area (the border
//! sampled through the distortion, [`OUTLINE_SAMPLES_PER_EDGE`] points a side) that the image
//! rectangle clips out of it, kept below 1.
//!
//! Cost: a frame tests only the tags a grid over their centres ([`Labeller`]) cannot rule out
//! (a tag whose centre is farther from the camera, horizontally, than the valid cone reaches
//! down to the lowest tag has a corner outside it, so it never had a label), and a ray's march
//! samples the seabed only below a ceiling it cannot reach there ([`Terrain::ceiling`]). Both
//! skip only work whose outcome is known, so the labels are the same as testing every tag and
//! every step (`labeller_equals_testing_every_tag`). With `--no-images` on 2 cores they took
//! generation of long-survey (3 600 s, 4 000 tags) from 44 s to 6.6 s and of team-8 (8 robots,
//! 1 800 s, 8 000 tags) from 109 s to 34 s, byte-identical; the labels had been 94% of the CPU
//! time (83% marching rays, 11% testing every tag in every frame), and writing the CSVs is now
//! about 40% of it.

use nalgebra::{Vector2, Vector3};
use nekton_geom::camera::PinholeRadtan;
use nekton_geom::{Pose, tag};

use crate::tags::Tag;
use crate::terrain::{Ceiling, Terrain};

/// Ray-marching step, metres.
const MARCH_STEP_M: f64 = 0.05;
/// The last stretch of a ray before the tag is not tested (the tag rests on the seabed).
const MARCH_END_CLEARANCE_M: f64 = 0.03;
/// Occlusion samples per tag side.
const OCCLUSION_GRID: usize = 5;
/// Points per side of the projected outline whose clipped area gives `in_image_fraction`: the
/// distortion bends the sides by at most a few pixels, and 16 points a side follow that to well
/// under a pixel.
pub const OUTLINE_SAMPLES_PER_EDGE: usize = 16;
/// The largest `in_image_fraction` of a tag with a corner outside the image (1 is kept for
/// tags whose four corners are all inside).
const CUT_FRACTION_MAX: f64 = 1.0 - 1e-9;

/// One visible tag in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// Physical tag index.
    pub landmark: u32,
    /// The code it carries.
    pub tag_id: u32,
    /// Distorted pixel coordinates of the four corners, library order.
    pub corners: [Vector2<f64>; 4],
    /// Distance from the camera centre to the tag centre, metres.
    pub distance_m: f64,
    /// Fraction of the tag not hidden by the seabed and inside the image: the unoccluded share
    /// of the occlusion grid times `in_image_fraction`.
    pub visible_fraction: f64,
    /// Fraction of the tag's projected area inside the image (see the module doc).
    pub in_image_fraction: f64,
}

/// Normalised radius beyond which projections are not trusted.
pub fn valid_radius(camera: &PinholeRadtan) -> f64 {
    let w = f64::from(camera.width);
    let h = f64::from(camera.height);
    1.2 * (w.hypot(h) / 2.0) / camera.fx.min(camera.fy)
}

/// Whether the seabed hides `to` from `from`: the ray is sampled every [`MARCH_STEP_M`], and
/// the seabed's height is asked only at samples below the `ceiling` (the seabed does not reach
/// it there, so a sample above it is not hidden).
fn occluded(terrain: &Terrain, ceiling: &Ceiling, from: Vector3<f64>, to: Vector3<f64>) -> bool {
    let d = to - from;
    let len = d.norm();
    let dir = d / len;
    let mut s = MARCH_STEP_M;
    while s < len - MARCH_END_CLEARANCE_M {
        let p = from + dir * s;
        if p.z < ceiling.top(p.x, p.y) && p.z < terrain.height(p.x, p.y) {
            return true;
        }
        s += MARCH_STEP_M;
    }
    false
}

/// Side of a cell of the seabed's ceiling the rays are marched against, metres: a tenth of the
/// coarsest relief octave, twice the finest lattice square of sand.
const CEILING_CELL_M: f64 = 0.5;
/// Side of a cell of the tag grid, metres (at least; coarser on seabeds wider than
/// `GRID_MAX_CELLS` cells a side).
const GRID_CELL_M: f64 = 2.0;
/// Most cells of the tag grid along a side.
const GRID_MAX_CELLS: usize = 512;
/// The largest angle between the camera's optical axis tilted by the vehicle and the rays of
/// its valid cone, from straight down, up to which the cone's reach on the seabed is bounded
/// by a radius; beyond it every tag is tested.
const CULL_MAX_ANGLE_RAD: f64 = 85.0 * std::f64::consts::PI / 180.0;
/// Slack on the culling radius, metres: far above the rounding of the computations whose
/// outcome it predicts.
const BOUND_SLACK_M: f64 = 1e-6;

/// The labels of a scene's frames: the tags, the seabed, and a grid over the tag centres.
#[derive(Debug, Clone)]
pub struct Labeller<'a> {
    camera: PinholeRadtan,
    tags: &'a [Tag],
    terrain: &'a Terrain,
    /// Tan of the valid cone's half-angle (the largest normalised radius projected).
    r_valid: f64,
    ceiling: Ceiling,
    /// The lowest z of any tag corner, metres.
    lowest_corner_z: f64,
    /// Half the diagonal of the largest tag's black square, metres.
    max_half_diagonal: f64,
    grid: TagGrid,
}

/// Tag indices bucketed by the cell of their centre (compressed rows, cells row by row).
#[derive(Debug, Clone)]
struct TagGrid {
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    /// `starts[c]..starts[c + 1]` indexes `items` for cell `c`.
    starts: Vec<usize>,
    items: Vec<u32>,
}

/// Index `k` of a tag as the `u32` the grid stores. Cannot overflow: the tags come from
/// [`crate::tags::layout`], at most `tags.count` of them (validated ≤ 10 000); debug builds check.
// In range, above: the cast never truncates.
#[allow(clippy::cast_possible_truncation)]
fn tag_index(k: usize) -> u32 {
    debug_assert!(u32::try_from(k).is_ok(), "tag {k} does not fit u32");
    k as u32
}

impl TagGrid {
    fn new(tags: &[Tag], half_size: [f64; 2]) -> Self {
        let cell = GRID_CELL_M
            .max(2.0 * half_size[0] / GRID_MAX_CELLS as f64)
            .max(2.0 * half_size[1] / GRID_MAX_CELLS as f64);
        // A cell count, saturating, then clamped to 1..=GRID_MAX_CELLS: nothing is lost.
        #[allow(clippy::cast_possible_truncation)]
        let n = |half: f64| ((2.0 * half / cell).ceil() as usize).clamp(1, GRID_MAX_CELLS);
        let (nx, ny) = (n(half_size[0]), n(half_size[1]));
        let mut grid = Self {
            origin: [-half_size[0], -half_size[1]],
            cell,
            nx,
            ny,
            starts: vec![0; nx * ny + 1],
            items: Vec::with_capacity(tags.len()),
        };
        let cells: Vec<usize> = tags
            .iter()
            .map(|t| {
                let p = t.world_from_tag.translation;
                grid.cell_of(grid.ix(p.x), grid.iy(p.y))
            })
            .collect();
        for &c in &cells {
            grid.starts[c + 1] += 1;
        }
        for c in 0..nx * ny {
            grid.starts[c + 1] += grid.starts[c];
        }
        let mut next = grid.starts.clone();
        grid.items.resize(tags.len(), 0);
        for (k, &c) in cells.iter().enumerate() {
            grid.items[next[c]] = tag_index(k);
            next[c] += 1;
        }
        grid
    }

    // A cell index: floored, saturating, then clamped to the grid; nothing is lost.
    #[allow(clippy::cast_possible_truncation)]
    fn ix(&self, x: f64) -> usize {
        (((x - self.origin[0]) / self.cell).floor().max(0.0) as usize).min(self.nx - 1)
    }

    // As `ix`.
    #[allow(clippy::cast_possible_truncation)]
    fn iy(&self, y: f64) -> usize {
        (((y - self.origin[1]) / self.cell).floor().max(0.0) as usize).min(self.ny - 1)
    }

    fn cell_of(&self, i: usize, j: usize) -> usize {
        j * self.nx + i
    }

    /// Indices of the tags in the cells that meet the square of half-side `r` around (x, y)
    /// (a superset of those whose centre is within `r`), ascending.
    fn near(&self, x: f64, y: f64, r: f64) -> Vec<u32> {
        let mut out = Vec::new();
        for j in self.iy(y - r)..=self.iy(y + r) {
            let row = self.cell_of(self.ix(x - r), j)..=self.cell_of(self.ix(x + r), j);
            out.extend_from_slice(
                &self.items[self.starts[*row.start()]..self.starts[row.end() + 1]],
            );
        }
        out.sort_unstable();
        out
    }
}

impl<'a> Labeller<'a> {
    /// The labeller of `tags` lying on `terrain`, seen through `camera`.
    pub fn new(camera: &PinholeRadtan, tags: &'a [Tag], terrain: &'a Terrain) -> Self {
        let lowest_corner_z = tags
            .iter()
            .flat_map(|t| {
                tag::tag_corners_in_tag(t.size_m).map(|c| t.world_from_tag.transform_point(&c).z)
            })
            .fold(f64::INFINITY, f64::min);
        let max_half_diagonal = tags
            .iter()
            .map(|t| t.size_m * std::f64::consts::FRAC_1_SQRT_2)
            .fold(0.0, f64::max);
        Self {
            camera: *camera,
            tags,
            terrain,
            r_valid: valid_radius(camera),
            ceiling: terrain.ceiling(CEILING_CELL_M),
            lowest_corner_z,
            max_half_diagonal,
            grid: TagGrid::new(tags, terrain.half_size()),
        }
    }

    /// The horizontal distance from the camera within which every labelled tag's centre lies
    /// (see [`Labeller::candidates`]), or `None` when the tilted valid cone reaches the horizon.
    fn reach(&self, world_from_camera: &Pose) -> Option<f64> {
        let axis = world_from_camera.rotation * Vector3::z();
        let tilt = (-axis.z).clamp(-1.0, 1.0).acos();
        let phi = self.r_valid.atan() + tilt;
        if phi >= CULL_MAX_ANGLE_RAD {
            return None;
        }
        let drop = (world_from_camera.translation.z - self.lowest_corner_z).max(0.0);
        Some(drop * phi.tan() + self.max_half_diagonal + BOUND_SLACK_M)
    }

    /// The tags that may have a label in a frame from `world_from_camera`, ascending.
    ///
    /// A labelled tag has all four corners in the valid cone: within `atan(r_valid)` of the
    /// optical axis, which the vehicle tilts by τ from straight down. With φ = atan(r_valid) + τ
    /// below 90°, a corner at height z is then below the camera and at most
    /// `(eye.z − z)·tan φ` from it horizontally, so the tag's centre is within that plus half
    /// its diagonal, with z the lowest corner of any tag.
    fn candidates(&self, world_from_camera: &Pose) -> Vec<u32> {
        let Some(reach) = self.reach(world_from_camera) else {
            return (0..tag_index(self.tags.len())).collect();
        };
        let eye = world_from_camera.translation;
        self.grid
            .near(eye.x, eye.y, reach)
            .into_iter()
            .filter(|&k| {
                let p = self.tags[k as usize].world_from_tag.translation;
                (p.x - eye.x).hypot(p.y - eye.y) <= reach
            })
            .collect()
    }

    /// The labels of one frame taken from `world_from_camera`, in tag order.
    pub fn frame(&self, world_from_camera: &Pose, min_visible_fraction: f64) -> Vec<Label> {
        let candidates = self.candidates(world_from_camera);
        self.labels_among(world_from_camera, min_visible_fraction, &candidates)
    }

    /// The labels of one frame, testing the tags `candidates` (ascending indices).
    fn labels_among(
        &self,
        world_from_camera: &Pose,
        min_visible_fraction: f64,
        candidates: &[u32],
    ) -> Vec<Label> {
        let camera = &self.camera;
        let terrain = self.terrain;
        let camera_from_world = world_from_camera.inverse();
        let r_valid = self.r_valid;
        let eye = world_from_camera.translation;
        let mut out = Vec::new();
        for t in candidates.iter().map(|&k| &self.tags[k as usize]) {
            let camera_from_tag = camera_from_world * t.world_from_tag;
            // The printed side faces −z_T: the camera must be there.
            if t.world_from_tag.inverse().transform_point(&eye).z >= 0.0 {
                continue;
            }
            let Some(corners) = project_corners(camera, &camera_from_tag, t.size_m, r_valid) else {
                continue;
            };
            let in_image_fraction = if corners.iter().all(|c| camera.in_image(c, 0.0)) {
                1.0
            } else {
                match cut_fraction(camera, &camera_from_tag, t.size_m, r_valid) {
                    Some(f) if f > 0.0 => f.min(CUT_FRACTION_MAX),
                    _ => continue,
                }
            };
            let n = OCCLUSION_GRID;
            let half = t.size_m / 2.0;
            let visible = (0..n * n)
                .filter(|i| {
                    let u = ((i % n) as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                    let v = ((i / n) as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                    let p =
                        t.world_from_tag
                            .transform_point(&Vector3::new(u * half, v * half, 0.0));
                    !occluded(terrain, &self.ceiling, eye, p)
                })
                .count();
            let unoccluded = visible as f64 / (n * n) as f64;
            if unoccluded < min_visible_fraction || visible == 0 {
                continue;
            }
            out.push(Label {
                landmark: t.landmark,
                tag_id: t.tag_id,
                corners,
                distance_m: camera_from_tag.translation.norm(),
                visible_fraction: unoccluded * in_image_fraction,
                in_image_fraction,
            });
        }
        out
    }
}

/// A point of the tag plane in pixels, if it is in front of the camera and where the
/// distortion model is valid.
fn project_valid(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    point_in_tag: &Vector3<f64>,
    r_valid: f64,
) -> Option<Vector2<f64>> {
    let pc = camera_from_tag.transform_point(point_in_tag);
    if pc.z <= 1e-3 || (pc.xy() / pc.z).norm() > r_valid {
        return None;
    }
    camera.project(&pc)
}

/// The four corners in pixels (library order), inside the image or not.
fn project_corners(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    size_m: f64,
    r_valid: f64,
) -> Option<[Vector2<f64>; 4]> {
    let mut corners = [Vector2::zeros(); 4];
    for (c, p) in corners.iter_mut().zip(tag::tag_corners_in_tag(size_m)) {
        *c = project_valid(camera, camera_from_tag, &p, r_valid)?;
    }
    Some(corners)
}

/// Share of the projected outline's area inside the image rectangle; `None` when a point of
/// the outline does not project.
fn cut_fraction(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    size_m: f64,
    r_valid: f64,
) -> Option<f64> {
    let corners = tag::tag_corners_in_tag(size_m);
    let mut outline = Vec::with_capacity(4 * OUTLINE_SAMPLES_PER_EDGE);
    for i in 0..4 {
        let (a, b) = (corners[i], corners[(i + 1) % 4]);
        for s in 0..OUTLINE_SAMPLES_PER_EDGE {
            let u = s as f64 / OUTLINE_SAMPLES_PER_EDGE as f64;
            outline.push(project_valid(
                camera,
                camera_from_tag,
                &(a + (b - a) * u),
                r_valid,
            )?);
        }
    }
    let whole = polygon_area(&outline);
    if whole <= 0.0 {
        return None;
    }
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    Some(polygon_area(&clip_to_rect(&outline, w, h)) / whole)
}

/// Unsigned area of a simple polygon (shoelace).
fn polygon_area(points: &[Vector2<f64>]) -> f64 {
    let twice: f64 = (0..points.len())
        .map(|i| {
            let (p, q) = (points[i], points[(i + 1) % points.len()]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    twice.abs() / 2.0
}

/// The part of `polygon` inside [0, w] × [0, h] (Sutherland–Hodgman, one image side at a time;
/// exact for any polygon against a convex window).
fn clip_to_rect(polygon: &[Vector2<f64>], w: f64, h: f64) -> Vec<Vector2<f64>> {
    // Each side as (axis, bound, keep-below): x ≥ 0, x ≤ w, y ≥ 0, y ≤ h.
    let sides = [(0, 0.0, false), (0, w, true), (1, 0.0, false), (1, h, true)];
    let mut poly = polygon.to_vec();
    for (axis, bound, below) in sides {
        let inside = |p: &Vector2<f64>| {
            if below {
                p[axis] <= bound
            } else {
                p[axis] >= bound
            }
        };
        let mut out = Vec::with_capacity(poly.len() + 4);
        for i in 0..poly.len() {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            let crossing = || p + (q - p) * ((bound - p[axis]) / (q[axis] - p[axis]));
            match (inside(&p), inside(&q)) {
                (true, true) => out.push(q),
                (true, false) => out.push(crossing()),
                (false, true) => {
                    out.push(crossing());
                    out.push(q);
                }
                (false, false) => {}
            }
        }
        poly = out;
        if poly.is_empty() {
            break;
        }
    }
    poly
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use nekton_scenario::Scenario;
    use rand::Rng as _;

    /// A dense random field with relief, and a wide-angle distorted camera.
    fn scene() -> (Scenario, Terrain, Vec<Tag>, PinholeRadtan) {
        let s = Scenario::from_toml_str(
            "seed = 3\n[seabed]\nsize_m = [30.0, 20.0]\nrelief_m = 1.5\ntexture = \"rock\"\n\
             [tags]\ncount = 400\nmin_spacing_m = 0.6\n\
             [[robot]]\nname = \"a\"\nstart = [0.0, 0.0, -7.0, 0.0]\nlane_length_m = 5.0\n",
        )
        .unwrap();
        let terrain = Terrain::new(&s);
        let tags = crate::tags::layout(&s, &terrain).unwrap();
        let camera = PinholeRadtan::from_hfov(640, 480, 100.0, [-0.1, 0.03, 0.0, 0.0]);
        (s, terrain, tags, camera)
    }

    /// The grid and the seabed's top only skip work whose outcome is known: the labels equal
    /// those of testing every tag, from cameras low and high, level and tilted (past the
    /// angle where the cull gives up, too), over the seabed and beyond its edge.
    #[test]
    fn labeller_equals_testing_every_tag() {
        let (s, terrain, tags, camera) = scene();
        let labeller = Labeller::new(&camera, &tags, &terrain);
        let all: Vec<u32> = (0..u32::try_from(tags.len()).unwrap()).collect();
        let mut rng = s.rng("test.poses");
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let (mut labels, mut culled, mut frames, mut tightest) = (0, 0, 0, 0.0_f64);
        for k in 0..200 {
            let tilt_deg = [0.0, 5.0, 20.0, 45.0][k % 4];
            let x = rng.random_range(-18.0..18.0);
            let y = rng.random_range(-12.0..12.0);
            let altitude = rng.random_range(0.5..6.0);
            let z = terrain.height(x, y) + altitude;
            let tilt = UnitQuaternion::from_euler_angles(
                rng.random_range(-1.0..1.0_f64) * f64::to_radians(tilt_deg),
                rng.random_range(-1.0..1.0_f64) * f64::to_radians(tilt_deg),
                rng.random_range(-3.2..3.2),
            );
            let world_from_camera = Pose::new(tilt * down, Vector3::new(x, y, z));
            let got = labeller.frame(&world_from_camera, 0.2);
            let want = labeller.labels_among(&world_from_camera, 0.2, &all);
            assert_eq!(
                got, want,
                "camera {k} at ({x}, {y}, {z}), tilt up to {tilt_deg} deg"
            );
            // How close the labelled tags come to the culling radius (how tight the bound is).
            let reach = labeller.reach(&world_from_camera);
            for l in &got {
                let p = tags[l.landmark as usize].world_from_tag.translation;
                let d = (p.xy() - world_from_camera.translation.xy()).norm();
                tightest = tightest.max(reach.map_or(0.0, |r| d / r));
            }
            labels += got.len();
            culled += tags.len() - labeller.candidates(&world_from_camera).len();
            frames += 1;
        }
        // Not vacuous: tags were seen, and most were ruled out without being tested.
        assert!(labels > 500, "{labels} labels in {frames} frames");
        assert!(culled > frames * tags.len() / 2, "{culled} tags culled");
        // Labelled tags come to 0.78 of the radius (measured; the slack is the relief between
        // a frame's tags and the lowest one, and tilts away from the worst direction), so the
        // bound is not so loose that the grid saves nothing.
        assert!(tightest > 0.6 && tightest <= 1.0, "tightest {tightest}");
    }

    fn square(x0: f64, y0: f64, side: f64) -> Vec<Vector2<f64>> {
        vec![
            Vector2::new(x0, y0),
            Vector2::new(x0 + side, y0),
            Vector2::new(x0 + side, y0 + side),
            Vector2::new(x0, y0 + side),
        ]
    }

    #[test]
    fn clipping_keeps_what_is_inside_the_image() {
        let (w, h) = (640.0, 480.0);
        let inside = square(100.0, 100.0, 50.0);
        assert_eq!(polygon_area(&clip_to_rect(&inside, w, h)), 2500.0);
        // A quarter over the left edge, half over the top-right corner, none inside.
        let left = square(-12.5, 100.0, 50.0);
        assert!((polygon_area(&clip_to_rect(&left, w, h)) - 1875.0).abs() < 1e-9);
        let corner = square(620.0, -30.0, 40.0);
        assert!((polygon_area(&clip_to_rect(&corner, w, h)) - 20.0 * 10.0).abs() < 1e-9);
        assert!(clip_to_rect(&square(700.0, 10.0, 20.0), w, h).is_empty());
        // Orientation does not matter.
        let mut reversed = left;
        reversed.reverse();
        assert!((polygon_area(&clip_to_rect(&reversed, w, h)) - 1875.0).abs() < 1e-9);
    }
}
