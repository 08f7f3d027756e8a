//! The seabed: a seeded fractal heightfield with ripples, queried as `z(x, y)` and as a mesh.
//!
//! Relief is fractal value noise (five octaves, quintic interpolation so the surface is C²) scaled
//! to `relief_m`; sand adds ripples of 0.7 m wavelength whose phase wanders with a coarse noise
//! field. The total excursion from `−depth_m` never exceeds `relief_m`, which is what scenario
//! validation assumes when it checks that robots start above the seabed.

use nalgebra::Vector3;
use nekton_scenario::{Scenario, Texture};
use rand::RngCore;

/// Wavelength of the coarsest relief octave, metres.
const BASE_WAVELENGTH_M: f64 = 8.0;
/// Sand ripple wavelength, metres.
const RIPPLE_WAVELENGTH_M: f64 = 0.7;
/// Sand ripple amplitude: at most this, and at most 10% of the relief.
const RIPPLE_AMPLITUDE_M: f64 = 0.025;

/// Most cells of a [`Ceiling`] along a side.
pub const CEILING_MAX_CELLS: usize = 1024;
/// Most lattice lines crossing a side of a ceiling cell whose octave is bounded by its values
/// there (beyond, the octave is bounded by its amplitude).
const CEILING_MAX_LATTICE: i64 = 16;

/// Heights the seabed stays below, cell by cell ([`Terrain::ceiling`]).
#[derive(Debug, Clone)]
pub struct Ceiling {
    origin: [f64; 2],
    cell: f64,
    nx: usize,
    ny: usize,
    tops: Vec<f64>,
    /// [`Terrain::max_height`], for points off the grid.
    global: f64,
}

impl Ceiling {
    /// A height the seabed does not reach at (x, y).
    pub fn top(&self, x: f64, y: f64) -> f64 {
        let fx = (x - self.origin[0]) / self.cell;
        let fy = (y - self.origin[1]) / self.cell;
        if !(fx >= 0.0 && fy >= 0.0) {
            return self.global;
        }
        // Cell indices of non-negative coordinates: flooring is the intent, and one past the
        // grid (saturating included) is caught below.
        #[allow(clippy::cast_possible_truncation)]
        let (i, j) = (fx as usize, fy as usize);
        if i >= self.nx || j >= self.ny {
            return self.global;
        }
        self.tops[j * self.nx + i]
    }
}

/// The seabed heightfield of a scenario.
#[derive(Debug, Clone)]
pub struct Terrain {
    depth_m: f64,
    half_size: [f64; 2],
    relief_m: f64,
    ripple_m: f64,
    ripple_dir: [f64; 2],
    octaves: u32,
    gain: f64,
    lattice_seed: u64,
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A value in [−1, 1] for lattice point (i, j) of layer `layer`.
fn lattice(seed: u64, layer: u32, i: i64, j: i64) -> f64 {
    let h = mix(seed
        ^ mix((i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ mix(j as u64 ^ (u64::from(layer) << 40))));
    (h >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// The ends of [a, b] (lattice units) and the lattice lines between them: inside one lattice
/// square value noise is bilinear in the faded coordinates, which grow with the position, so
/// over a rectangle cut at the lattice lines it is largest at a corner of a piece. `None` when
/// more than [`CEILING_MAX_LATTICE`] lines cross it.
fn lattice_stops(a: f64, b: f64) -> Option<Vec<f64>> {
    // Lattice lines of the ends of a ceiling cell, on the validated seabed: far inside i64.
    #[allow(clippy::cast_possible_truncation)]
    let (first, last) = (a.floor() as i64 + 1, b.ceil() as i64 - 1);
    if last - first >= CEILING_MAX_LATTICE {
        return None;
    }
    let mut stops = vec![a];
    stops.extend((first..=last).map(|k| k as f64).filter(|&k| k > a && k < b));
    stops.push(b);
    Some(stops)
}

/// Value noise in [−1, 1], C² thanks to the quintic fade.
fn value_noise(seed: u64, layer: u32, x: f64, y: f64) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    // The lattice point of floored positions near the seabed, far inside i64: the cast only
    // drops the (zero) fraction.
    #[allow(clippy::cast_possible_truncation)]
    let (i, j) = (fx as i64, fy as i64);
    let (u, v) = (fade(x - fx), fade(y - fy));
    let a = lattice(seed, layer, i, j);
    let b = lattice(seed, layer, i + 1, j);
    let c = lattice(seed, layer, i, j + 1);
    let d = lattice(seed, layer, i + 1, j + 1);
    let top = a + (b - a) * u;
    let bottom = c + (d - c) * u;
    top + (bottom - top) * v
}

impl Terrain {
    /// The seabed of `scenario`, drawn from its `seabed.relief` random stream.
    pub fn new(scenario: &Scenario) -> Self {
        let b = &scenario.seabed;
        let mut rng = scenario.rng("seabed.relief");
        let lattice_seed = rng.next_u64();
        let angle = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * std::f64::consts::TAU;
        let (octaves, gain, ripple_m) = match b.texture {
            Texture::Sand => (5, 0.5, RIPPLE_AMPLITUDE_M.min(0.1 * b.relief_m)),
            Texture::Rock => (6, 0.6, 0.0),
            Texture::Mud => (3, 0.4, 0.0),
        };
        Self {
            depth_m: b.depth_m,
            half_size: [b.size_m[0] / 2.0, b.size_m[1] / 2.0],
            relief_m: b.relief_m - ripple_m,
            ripple_m,
            ripple_dir: [angle.cos(), angle.sin()],
            octaves,
            gain,
            lattice_seed,
        }
    }

    /// Half the seabed's extent `[x, y]`: it spans ±half_size around the origin.
    pub fn half_size(&self) -> [f64; 2] {
        self.half_size
    }

    /// Whether (x, y) lies over the seabed.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x.abs() <= self.half_size[0] && y.abs() <= self.half_size[1]
    }

    /// Fractal relief in [−1, 1].
    fn fbm(&self, x: f64, y: f64) -> f64 {
        let (mut sum, mut norm, mut amp, mut freq) = (0.0, 0.0, 1.0, 1.0 / BASE_WAVELENGTH_M);
        for layer in 0..self.octaves {
            sum += amp * value_noise(self.lattice_seed, layer, x * freq, y * freq);
            norm += amp;
            amp *= self.gain;
            freq *= 2.0;
        }
        sum / norm
    }

    /// Seabed height z (negative, metres) at (x, y) in W.
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let mut z = -self.depth_m + self.relief_m * self.fbm(x, y);
        if self.ripple_m > 0.0 {
            let along = x * self.ripple_dir[0] + y * self.ripple_dir[1];
            let wander = 1.5 * value_noise(self.lattice_seed, 99, x / 3.0, y / 3.0);
            z += self.ripple_m
                * (std::f64::consts::TAU * along / RIPPLE_WAVELENGTH_M + wander).sin();
        }
        z
    }

    /// A height no point of the seabed reaches: −depth_m plus the relief's and the ripples'
    /// amplitudes (the fractal and the ripple are each within ±1 of their amplitude), plus a
    /// margin over the rounding of [`Terrain::height`].
    pub fn max_height(&self) -> f64 {
        const ROUNDING_MARGIN_M: f64 = 1e-9;
        -self.depth_m + (self.relief_m + self.ripple_m) * (1.0 + 1e-12) + ROUNDING_MARGIN_M
    }

    /// [`Terrain::max_height`] cell by cell: a grid of cells at least `cell_m` a side (coarser
    /// on seabeds wider than [`CEILING_MAX_CELLS`] cells) with, for each, a height the seabed
    /// does not reach anywhere in it.
    ///
    /// Each octave of the relief is value noise, bilinear in its faded coordinates inside a
    /// lattice square, so over a cell it is largest at a corner of the cell or where a lattice
    /// line cuts the cell's edge ([`lattice_stops`]); a cell's octave is bounded by its largest
    /// value there (by 1 where more than [`CEILING_MAX_LATTICE`] lattice lines cross the cell),
    /// the relief by the sum of its octaves' bounds, the ripples by their amplitude. Where
    /// rounding puts a point in the next cell, the noise is continuous across the edge: the
    /// slack of 1e-9 m covers it.
    pub fn ceiling(&self, cell_m: f64) -> Ceiling {
        let cell = cell_m
            .max(2.0 * self.half_size[0] / CEILING_MAX_CELLS as f64)
            .max(2.0 * self.half_size[1] / CEILING_MAX_CELLS as f64);
        // A cell count, saturating, then clamped to 1..=CEILING_MAX_CELLS: nothing is lost.
        #[allow(clippy::cast_possible_truncation)]
        let n = |half: f64| ((2.0 * half / cell).ceil() as usize).clamp(1, CEILING_MAX_CELLS);
        let (nx, ny) = (n(self.half_size[0]), n(self.half_size[1]));
        let origin = [-self.half_size[0], -self.half_size[1]];
        let mut tops = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let x0 = origin[0] + i as f64 * cell;
                let y0 = origin[1] + j as f64 * cell;
                let top = self.relief_top(x0, y0, x0 + cell, y0 + cell);
                tops.push(top.min(self.max_height()));
            }
        }
        Ceiling {
            origin,
            cell,
            nx,
            ny,
            tops,
            global: self.max_height(),
        }
    }

    /// A height the seabed does not reach over [x0, x1] × [y0, y1] (see [`Terrain::ceiling`]).
    fn relief_top(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
        let (mut sum, mut norm, mut amp, mut freq) = (0.0, 0.0, 1.0, 1.0 / BASE_WAVELENGTH_M);
        for layer in 0..self.octaves {
            let top = match (
                lattice_stops(x0 * freq, x1 * freq),
                lattice_stops(y0 * freq, y1 * freq),
            ) {
                (Some(us), Some(vs)) => vs
                    .iter()
                    .flat_map(|&v| us.iter().map(move |&u| (u, v)))
                    .map(|(u, v)| value_noise(self.lattice_seed, layer, u, v))
                    .fold(f64::NEG_INFINITY, f64::max),
                _ => 1.0,
            };
            sum += amp * top;
            norm += amp;
            amp *= self.gain;
            freq *= 2.0;
        }
        // The same rounding allowance as max_height, relative to the relief and absolute.
        -self.depth_m
            + self.relief_m * (sum / norm) * (1.0 + 1e-12)
            + self.relief_m * 1e-12
            + self.ripple_m * (1.0 + 1e-12)
            + 1e-9
    }

    /// Upward unit normal at (x, y), from central differences of the height.
    pub fn normal(&self, x: f64, y: f64) -> Vector3<f64> {
        self.normal_over(x, y, 1e-3)
    }

    /// Upward unit normal of the seabed seen at the scale of an object `half_width` across
    /// (central differences that far apart): what a plate resting on the seabed follows.
    pub fn normal_over(&self, x: f64, y: f64, half_width: f64) -> Vector3<f64> {
        let h = half_width;
        let dzdx = (self.height(x + h, y) - self.height(x - h, y)) / (2.0 * h);
        let dzdy = (self.height(x, y + h) - self.height(x, y - h)) / (2.0 * h);
        Vector3::new(-dzdx, -dzdy, 1.0).normalize()
    }

    /// A regular triangle mesh of the seabed with vertices at most `resolution_m` apart:
    /// vertices (x, y, z) row by row from (−x, −y), two counter-clockwise (seen from above)
    /// triangles per cell.
    pub fn mesh(&self, resolution_m: f64) -> Mesh {
        // A cell count of the validated seabed and mesh resolution, far below u32::MAX.
        #[allow(clippy::cast_possible_truncation)]
        let n = |half: f64| ((2.0 * half / resolution_m.max(1e-3)).ceil() as u32).max(1);
        let (nx, ny) = (n(self.half_size[0]), n(self.half_size[1]));
        let mut vertices = Vec::with_capacity(((nx + 1) * (ny + 1)) as usize);
        for j in 0..=ny {
            let y = -self.half_size[1] + 2.0 * self.half_size[1] * f64::from(j) / f64::from(ny);
            for i in 0..=nx {
                let x = -self.half_size[0] + 2.0 * self.half_size[0] * f64::from(i) / f64::from(nx);
                vertices.push([x, y, self.height(x, y)]);
            }
        }
        let mut triangles = Vec::with_capacity((2 * nx * ny) as usize);
        let at = |i: u32, j: u32| j * (nx + 1) + i;
        for j in 0..ny {
            for i in 0..nx {
                triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
        Mesh {
            vertices,
            triangles,
        }
    }
}

/// A triangle mesh in W.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Vertex positions (x, y, z).
    pub vertices: Vec<[f64; 3]>,
    /// Vertex indices, counter-clockwise seen from above (normals point up).
    pub triangles: Vec<[u32; 3]>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(texture: &str) -> Scenario {
        Scenario::from_toml_str(&format!(
            "seed = 3\n[seabed]\ntexture = \"{texture}\"\nrelief_m = 0.5\n[[robot]]\nname = \"a\"\nstart = [0.0, 0.0, -5.0, 0.0]\n"
        ))
        .unwrap()
    }

    #[test]
    fn relief_stays_within_its_amplitude() {
        for texture in ["sand", "rock", "mud"] {
            let t = Terrain::new(&scenario(texture));
            let (mut lo, mut hi) = (f64::MAX, f64::MIN);
            for i in 0..200 {
                for j in 0..200 {
                    let z = t.height(-20.0 + 0.2 * f64::from(i), -20.0 + 0.2 * f64::from(j));
                    lo = lo.min(z);
                    hi = hi.max(z);
                }
            }
            assert!(lo >= -10.5 && hi <= -9.5, "{texture}: z in [{lo}, {hi}]");
            assert!(
                hi - lo > 0.3,
                "{texture}: the relief is visible ({lo}..{hi})"
            );
        }
    }

    /// The ceiling holds everywhere (densely sampled, cell edges included) and is much lower
    /// than the global top, which is what makes it worth having.
    #[test]
    fn the_seabed_stays_below_its_ceiling() {
        for texture in ["sand", "rock", "mud"] {
            let t = Terrain::new(&scenario(texture));
            let ceiling = t.ceiling(0.5);
            let (mut gap, mut n) = (0.0, 0.0);
            for i in 0..=800 {
                for j in 0..=800 {
                    // Steps of 0.05 m land on every cell edge and between them.
                    let (x, y) = (-20.0 + 0.05 * f64::from(i), -20.0 + 0.05 * f64::from(j));
                    let (z, top) = (t.height(x, y), ceiling.top(x, y));
                    assert!(z < top && top <= t.max_height(), "{texture} at ({x}, {y})");
                    gap += top - z;
                    n += 1.0;
                }
            }
            // Measured mean gaps 0.072 (sand), 0.072 (rock), 0.031 (mud) m with 0.5 m of
            // relief; under the global top the mean gap is about the relief itself.
            let mean = gap / n;
            assert!(mean < 0.1, "{texture}: mean gap to the ceiling {mean} m");
            assert!(
                ceiling.top(-30.0, 0.0) == t.max_height(),
                "off the grid: the global top"
            );
        }
    }

    #[test]
    fn same_seed_same_seabed_other_seed_other_seabed() {
        let a = Terrain::new(&scenario("sand"));
        let b = Terrain::new(&scenario("sand"));
        assert_eq!(a.height(1.3, -2.7), b.height(1.3, -2.7));
        let mut s = scenario("sand");
        s.seed = 4;
        assert_ne!(a.height(1.3, -2.7), Terrain::new(&s).height(1.3, -2.7));
    }

    #[test]
    fn surface_is_smooth() {
        // C¹ across lattice lines: the slope from the left and from the right agree.
        let t = Terrain::new(&scenario("mud"));
        let h = 1e-5;
        let x = BASE_WAVELENGTH_M * 2.0; // on a lattice line of the coarsest octave
        let left = (t.height(x, 0.3) - t.height(x - h, 0.3)) / h;
        let right = (t.height(x + h, 0.3) - t.height(x, 0.3)) / h;
        assert!((left - right).abs() < 1e-3, "{left} vs {right}");
    }

    #[test]
    fn normal_points_up_and_matches_the_slope() {
        let t = Terrain::new(&scenario("rock"));
        let n = t.normal(2.0, 3.0);
        assert!((n.norm() - 1.0).abs() < 1e-12 && n.z > 0.5);
        let h = 1e-3;
        let dzdx = (t.height(2.0 + h, 3.0) - t.height(2.0 - h, 3.0)) / (2.0 * h);
        assert!((-n.x / n.z - dzdx).abs() < 1e-9);
    }

    #[test]
    fn mesh_covers_the_seabed_with_upward_triangles() {
        let t = Terrain::new(&scenario("sand"));
        let m = t.mesh(1.0);
        assert_eq!(m.vertices.len(), 41 * 41);
        assert_eq!(m.triangles.len(), 2 * 40 * 40);
        for tri in &m.triangles {
            let [a, b, c] = tri.map(|i| Vector3::from(m.vertices[i as usize]));
            assert!(
                (b - a).cross(&(c - a)).z > 0.0,
                "counter-clockwise from above"
            );
        }
        let v = m.vertices[41 * 20 + 20];
        assert_eq!(v[2], t.height(v[0], v[1]));
    }
}
