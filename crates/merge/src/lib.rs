//! Multi-robot SLAM after Kroetsch & Clark (merge maps when in acoustic range) and Dong & Luo
//! (fusion follows the network topology A(t), D(t)).
//!
//! - [`robot`]: [`RobotIndex`], a robot's index in the team (one byte on the wire).
//! - [`topology`]: `comm/links.csv` as adjacency A(t) and link strength D(t) per slot.
//! - [`wire`]: map summaries as bytes on the wire: quantised, self-contained packets within the
//!   modem's byte budget, with a checksum.
//! - [`align`]: correspondence between two maps whose tag ids repeat (RANSAC over id-matched
//!   triples, 4-DOF Umeyama, Mahalanobis verification) and the alignment with its covariance.
//! - [`frame`]: a robot's team frame with the uncertainty of the alignments it is made of.
//! - [`team`]: the decentral team: who sends what on which slot, and how a receiver aligns,
//!   matches and fuses without counting any information twice.

pub mod align;
pub mod frame;
pub mod robot;
pub mod team;
pub mod topology;
pub mod wire;

pub use robot::RobotIndex;
