//! Geometry shared by every Nekton crate: the rotation group SO(3) ([`so3`]: hat/vee, exp/log,
//! left and right Jacobians), rigid transforms SE(3) ([`se3`]: the [`Pose`] type, exp/log, adjoint,
//! 6x6 Jacobians), the pinhole + radtan camera ([`camera`]: projection with analytic Jacobians,
//! undistortion, the downward camera mount), AprilTag geometry ([`tag`]: corner order and
//! bit-cell layout of the apriltag C library), the key that names a landmark in one filter's
//! map ([`key`]: what the back-end and the front-end's data association both speak of), and a
//! union–find over ordered names ([`union_find`]).
//! Conventions, as in `shared/DESIGN.md`: a pose `T_a_b`, in code `a_from_b`, maps points in
//! frame b to frame a (`p_a = a_from_b * p_b`), and compositions read right to left
//! (`world_from_camera = world_from_body * body_from_camera`); quaternions are Hamilton and unit;
//! tangent vectors of SE(3) are ordered `xi = [rho; phi]` (translation part first, rotation
//! second) and perturbations are on the right, `T ⊕ d = T * exp(d)`, so every Jacobian "with
//! respect to a pose" is with respect to `d`; the camera frame is OpenCV's (x right, y down, z
//! along the optical axis); pixel (i, j) covers [i, i+1) x [j, j+1), so a pixel centre is
//! (i + 0.5, j + 0.5) and the intrinsics use the same continuous convention (convert with
//! [`camera::to_opencv_pixel`] before calling OpenCV). Units are metres and radians unless a
//! name says otherwise (`hfov_deg`).

pub mod camera;
pub mod chi2;
pub mod key;
pub mod se3;
pub mod so3;
pub mod tag;
pub mod union_find;

#[cfg(test)]
mod numdiff;

pub use camera::{PinholeRadtan, body_from_camera_down, from_opencv_pixel, to_opencv_pixel};
pub use key::MapKey;
pub use se3::Pose;
pub use union_find::{UnionFind, standing};

use std::fmt;

/// Errors from constructing geometry out of untrusted numbers (files, user input).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum GeomError {
    /// An input contained NaN or infinity.
    NonFinite,
    /// The bottom row of a homogeneous 4x4 transform was not `[0, 0, 0, 1]`.
    NotHomogeneous {
        /// The bottom row as given.
        last_row: [f64; 4],
    },
    /// The rotation block was not orthonormal: `max |RᵀR - I|` exceeded the tolerance.
    NotOrthonormal {
        /// The largest entry of `|RᵀR - I|`.
        max_error: f64,
        /// The tolerance it was compared against.
        tolerance: f64,
    },
    /// The rotation block was orthonormal but a reflection (determinant -1).
    Reflection {
        /// The determinant of the rotation block.
        det: f64,
    },
}

impl fmt::Display for GeomError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite => write!(f, "transform contains NaN or infinity"),
            Self::NotHomogeneous { last_row } => {
                write!(
                    f,
                    "bottom row of the 4x4 transform is {last_row:?}, expected [0, 0, 0, 1]"
                )
            }
            Self::NotOrthonormal {
                max_error,
                tolerance,
            } => write!(
                f,
                "rotation block is not orthonormal: max |R^T R - I| = {max_error:.3e} > {tolerance:.1e}"
            ),
            Self::Reflection { det } => {
                write!(
                    f,
                    "rotation block is a reflection (det = {det:.6}), expected det = +1"
                )
            }
        }
    }
}

impl std::error::Error for GeomError {}
