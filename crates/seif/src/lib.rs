//! The estimator of one robot: a sparse extended information filter after Kroetsch & Clark
//! (Algorithm 1: motion update, measurement update, sparsification) in 3-D with an IMU, its
//! exactly sparse variant ESEIF, and a dense EKF with the same models as the baseline.
//!
//! The derivation — state and error state, IMU preintegration in information form with the old
//! pose marginalised, additive corner and depth updates, SEIF sparsification and its
//! overconfidence, ESEIF relocalisation, mean recovery, and what is approximated — is in
//! `docs/seif.md`; names here follow it (Ω, ξ, μ). Estimators see no ground truth and no files:
//! the pipeline ([`pipeline`]) feeds them IMU readings, depth readings and associated tag
//! observations, all in time order.

pub mod backend;
mod dense;
pub mod ekf;
pub mod grid;
pub mod imu;
pub mod info;
pub mod measure;
pub mod model;
pub mod registry;
pub mod seif;
pub mod solve;
pub mod state;
pub mod stepper;

pub use backend::{Backend, MeasurementNoise, PositionFusion, TagObservation};
pub use ekf::Ekf;
pub use model::{LandmarkMeasurement, MotionModel};
pub use seif::{Recovery, Seif, SeifConfig, Sparsification};
pub use state::NavState;
