//! IMU propagation of the mean and of the error-state transition (docs/seif.md, "Motion").

use nalgebra::{Matrix3, SMatrix, Vector3};
use nekton_geom::so3;

use crate::state::{NavState, ROBOT_DIM, idx};

/// Gravity in the map frame, m/s².
pub const GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// 15 × 15 matrix.
pub type Matrix15 = SMatrix<f64, ROBOT_DIM, ROBOT_DIM>;

/// Continuous-time IMU noise densities (Kalibr convention).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuNoise {
    /// Gyro white noise, rad/s/√Hz.
    pub gyro: f64,
    /// Accel white noise, m/s²/√Hz.
    pub accel: f64,
    /// Gyro bias random walk, rad/s²/√Hz.
    pub gyro_walk: f64,
    /// Accel bias random walk, m/s³/√Hz.
    pub accel_walk: f64,
}

/// One IMU reading, held over the interval that starts at its timestamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// Timestamp, ns.
    pub t_ns: u64,
    /// Angular rate in B, rad/s.
    pub gyro: Vector3<f64>,
    /// Specific force in B, m/s².
    pub accel: Vector3<f64>,
}

/// The preintegrated motion over an interval: transition Φ and noise Q of the error state.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Error-state transition over the interval.
    pub phi: Matrix15,
    /// Process noise over the interval.
    pub q: Matrix15,
}

impl Motion {
    /// No motion.
    pub fn identity() -> Self {
        Self {
            phi: Matrix15::identity(),
            q: Matrix15::zeros(),
        }
    }
}

/// Integrates one reading over `dt` seconds: updates the mean and composes Φ, Q.
/// `noise_scale` multiplies Q (> 1 bridges gaps).
pub fn integrate(
    nav: &mut NavState,
    motion: &mut Motion,
    reading: &ImuReading,
    dt: f64,
    noise: &ImuNoise,
    noise_scale: f64,
) {
    if dt <= 0.0 {
        return;
    }
    let w = reading.gyro - nav.bg;
    let f = reading.accel - nav.ba;
    let r = nav.q.to_rotation_matrix().into_inner();
    let a = r * f + GRAVITY;
    let rf = r * so3::hat(&f);
    let mut fk = Matrix15::identity();
    let i3 = Matrix3::identity();
    fk.fixed_view_mut::<3, 3>(idx::P, idx::V)
        .copy_from(&(i3 * dt));
    fk.fixed_view_mut::<3, 3>(idx::P, idx::TH)
        .copy_from(&(-0.5 * rf * dt * dt));
    fk.fixed_view_mut::<3, 3>(idx::P, idx::BA)
        .copy_from(&(-0.5 * r * dt * dt));
    fk.fixed_view_mut::<3, 3>(idx::V, idx::TH)
        .copy_from(&(-rf * dt));
    fk.fixed_view_mut::<3, 3>(idx::V, idx::BA)
        .copy_from(&(-r * dt));
    let wdt = w * dt;
    fk.fixed_view_mut::<3, 3>(idx::TH, idx::TH)
        .copy_from(&so3::exp_matrix(&(-wdt)).into_inner());
    fk.fixed_view_mut::<3, 3>(idx::TH, idx::BG)
        .copy_from(&(-so3::right_jacobian(&wdt) * dt));

    let mut qk = Matrix15::zeros();
    let (sa2, sg2) = (noise.accel.powi(2), noise.gyro.powi(2));
    qk.fixed_view_mut::<3, 3>(idx::P, idx::P)
        .copy_from(&(i3 * sa2 * dt.powi(3) / 3.0));
    qk.fixed_view_mut::<3, 3>(idx::P, idx::V)
        .copy_from(&(i3 * sa2 * dt * dt / 2.0));
    qk.fixed_view_mut::<3, 3>(idx::V, idx::P)
        .copy_from(&(i3 * sa2 * dt * dt / 2.0));
    qk.fixed_view_mut::<3, 3>(idx::V, idx::V)
        .copy_from(&(i3 * sa2 * dt));
    qk.fixed_view_mut::<3, 3>(idx::TH, idx::TH)
        .copy_from(&(i3 * sg2 * dt));
    qk.fixed_view_mut::<3, 3>(idx::BG, idx::BG)
        .copy_from(&(i3 * noise.gyro_walk.powi(2) * dt));
    qk.fixed_view_mut::<3, 3>(idx::BA, idx::BA)
        .copy_from(&(i3 * noise.accel_walk.powi(2) * dt));

    let f = SparseF::of(&fk);
    motion.phi = f.times(&motion.phi);
    motion.q = f.times_transposed(&f.times(&motion.q)) + qk * noise_scale;

    nav.p += nav.v * dt + a * (0.5 * dt * dt);
    nav.v += a * dt;
    nav.q *= so3::exp(&wdt);
}

/// An interval's F (15 × 15, two thirds of it zero: its non-zero entries are the identity,
/// the velocity and the attitude blocks) with the non-zero columns of each row, for its
/// products with Φ and Q.
///
/// nalgebra forms a fixed-size product entry by entry as y = a₀ b₀, then y = aₖ bₖ + y for
/// each later k in order. These products run the same sums over F's non-zero entries only: a
/// skipped term is an exact zero, so the result is the same to the bit (`it_equals_nalgebras_
/// products_to_the_bit` below), at a third of the multiplications.
struct SparseF<'a> {
    f: &'a Matrix15,
    cols: [[usize; ROBOT_DIM]; ROBOT_DIM],
    len: [usize; ROBOT_DIM],
}

impl<'a> SparseF<'a> {
    fn of(f: &'a Matrix15) -> Self {
        let mut p = Self {
            f,
            cols: [[0; ROBOT_DIM]; ROBOT_DIM],
            len: [0; ROBOT_DIM],
        };
        for i in 0..ROBOT_DIM {
            for k in 0..ROBOT_DIM {
                if f[(i, k)] != 0.0 {
                    p.cols[i][p.len[i]] = k;
                    p.len[i] += 1;
                }
            }
        }
        p
    }

    /// Σ over row `i`'s non-zero columns k of `term(k)`, in nalgebra's order.
    fn row_sum(&self, i: usize, term: impl Fn(usize) -> f64) -> f64 {
        let mut terms = self.cols[i][..self.len[i]].iter().map(|&k| term(k));
        let first = terms.next().unwrap_or(0.0);
        terms.fold(first, |acc, t| t + acc)
    }

    /// F X.
    fn times(&self, x: &Matrix15) -> Matrix15 {
        Matrix15::from_fn(|i, j| self.row_sum(i, |k| self.f[(i, k)] * x[(k, j)]))
    }

    /// A Fᵀ.
    fn times_transposed(&self, a: &Matrix15) -> Matrix15 {
        Matrix15::from_fn(|i, j| self.row_sum(j, |k| a[(i, k)] * self.f[(j, k)]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DVector, UnitQuaternion};

    fn nav() -> NavState {
        NavState {
            p: Vector3::new(1.0, -2.0, -5.0),
            v: Vector3::new(0.4, 0.1, -0.02),
            q: UnitQuaternion::from_euler_angles(0.05, -0.03, 0.7),
            bg: Vector3::new(1e-3, -2e-3, 5e-4),
            ba: Vector3::new(0.02, -0.01, 0.03),
        }
    }

    fn noise() -> ImuNoise {
        ImuNoise {
            gyro: 1e-3,
            accel: 1e-2,
            gyro_walk: 1e-4,
            accel_walk: 1e-3,
        }
    }

    fn run(mut n: NavState, steps: usize) -> (NavState, Motion) {
        let noise = noise();
        let mut m = Motion::identity();
        for k in 0..steps {
            let t = k as f64 * 0.005;
            let r = ImuReading {
                t_ns: 0,
                gyro: Vector3::new(0.1 * t.sin(), 0.05, 0.2),
                accel: Vector3::new(0.05, 0.1 * t.cos(), 9.81),
            };
            integrate(&mut n, &mut m, &r, 0.005, &noise, 1.0);
        }
        (n, m)
    }

    /// Φ is the Jacobian of the propagated error with respect to the initial error.
    #[test]
    fn transition_matches_numerical_differentiation() {
        let base = nav();
        let steps = 40;
        let (end, m) = run(base, steps);
        let h = 1e-6;
        for j in 0..ROBOT_DIM {
            let mut plus = base;
            let mut d = DVector::zeros(ROBOT_DIM);
            d[j] = h;
            plus.retract(d.as_view());
            let mut minus = base;
            d[j] = -h;
            minus.retract(d.as_view());
            let (ep, _) = run(plus, steps);
            let (em, _) = run(minus, steps);
            let err = |e: &NavState| {
                let mut v = DVector::zeros(ROBOT_DIM);
                v.fixed_rows_mut::<3>(idx::P).copy_from(&(e.p - end.p));
                v.fixed_rows_mut::<3>(idx::V).copy_from(&(e.v - end.v));
                v.fixed_rows_mut::<3>(idx::TH)
                    .copy_from(&so3::log(&(end.q.inverse() * e.q)));
                v.fixed_rows_mut::<3>(idx::BG).copy_from(&(e.bg - end.bg));
                v.fixed_rows_mut::<3>(idx::BA).copy_from(&(e.ba - end.ba));
                v
            };
            let col = (err(&ep) - err(&em)) / (2.0 * h);
            for i in 0..ROBOT_DIM {
                // First-order discretisation: Φ agrees with the exact derivative to O(Δt²).
                let tol = 2e-4 * (1.0 + col[i].abs());
                assert!(
                    (m.phi[(i, j)] - col[i]).abs() < tol,
                    "Φ[{i},{j}] {} vs {}",
                    m.phi[(i, j)],
                    col[i]
                );
            }
        }
    }

    #[test]
    fn it_equals_nalgebras_products_to_the_bit() {
        let noise = noise();
        // An interval's F: integrating one reading from Φ = I gives F I = F exactly.
        let mut unit = Motion::identity();
        let r = ImuReading {
            t_ns: 0,
            gyro: Vector3::new(0.3, 0.05, 0.2),
            accel: Vector3::new(0.05, 0.1, 9.81),
        };
        integrate(&mut nav(), &mut unit, &r, 0.005, &noise, 1.0);
        let fk = unit.phi;
        assert!(SparseF::of(&fk).len.iter().sum::<usize>() < 80);
        // A dense F (every entry non-zero) and one with a zero block and a lone zero.
        let dense = Matrix15::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.13 - 0.61);
        let mut holes = dense;
        holes.fixed_view_mut::<3, 6>(0, 9).fill(0.0);
        holes[(4, 2)] = 0.0;
        let x = Matrix15::from_fn(|i, j| ((i * 5 + j * 11) % 13) as f64 * 0.07 - 0.4);
        let (_, m) = run(nav(), 30);
        for f in [fk, dense, holes] {
            let p = SparseF::of(&f);
            for y in [x, m.phi, m.q] {
                assert_eq!(p.times(&y), f * y);
                assert_eq!(p.times_transposed(&y), y * f.transpose());
            }
            assert_eq!(p.times_transposed(&p.times(&m.q)), f * m.q * f.transpose());
        }
    }

    #[test]
    fn process_noise_is_symmetric_positive() {
        let (_, m) = run(nav(), 20);
        assert!((m.q - m.q.transpose()).abs().max() < 1e-18);
        let eig = m.q.symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "{eig}");
    }
}
