//! What the back-end predicts of its map for a frame: the landmarks that may be in view, their
//! predicted corners and covariances. A leaf module: association gates against it, and
//! region-of-interest detection searches around it.

use nalgebra::{SMatrix, Vector2};
use nekton_geom::MapKey;

/// A landmark that may be in view, as the back-end predicts it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The landmark's key in the map.
    pub key: MapKey,
    /// The tag id it carries.
    pub tag_id: u32,
    /// Predicted corners, distorted pixels, library order.
    pub predicted: [Vector2<f64>; 4],
    /// Their covariance `H Σ Hᵀ` (corners stacked x₀ y₀ … x₃ y₃, as association stacks
    /// them), without measurement noise.
    pub covariance: SMatrix<f64, 8, 8>,
}

/// What the back-end tells the front-end about its map before a frame is associated.
pub trait MapPredictor {
    /// Landmarks that may be in view. Hand every landmark the pose uncertainty does not rule
    /// out (for the `id` baseline to be the naive global id lookup, every landmark with a
    /// prediction): `nn` and `jcbb` gate far ones out themselves.
    fn candidates(&self) -> Vec<Candidate>;

    /// `Cov(ẑ_a, ẑ_b)` (8x8, rows for `a`) of the predicted corners of two distinct
    /// candidates, e.g. `H_a Σ H_bᵀ` through the shared robot pose; `None` (the default) means
    /// uncorrelated. Must satisfy `cross(b, a) = cross(a, b)ᵀ`. Only `jcbb` uses it, for the
    /// joint test; `nn` and the individual gate use each candidate's own covariance.
    fn cross_covariance(&self, _a: MapKey, _b: MapKey) -> Option<SMatrix<f64, 8, 8>> {
        None
    }
}
