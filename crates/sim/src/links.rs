//! The acoustic link model: the network topology A(t), D(t).
//!
//! Per comm slot and ordered robot pair (from, to): range r between the vehicles, strength
//! D = 1 / (1 + exp((r − range_m) / falloff_m)), and the packet is delivered with probability
//! (1 − packet_loss) · D, drawn from the `comm.links` stream in (slot, from, to) order.

use nekton_scenario::Scenario;
use rand::Rng;

/// One link slot between two robots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSample {
    /// Start of the slot, ns.
    pub t_ns: u64,
    /// Index of the sending robot.
    pub from: usize,
    /// Index of the receiving robot.
    pub to: usize,
    /// Distance between them, metres.
    pub range_m: f64,
    /// Link strength D ∈ [0, 1].
    pub strength: f64,
    /// Whether a packet sent in this slot arrives (A).
    pub delivered: bool,
}

/// Link strength D at range `range_m`.
pub fn strength(scenario: &Scenario, range_m: f64) -> f64 {
    let c = &scenario.comm;
    nekton_scenario::link_strength(range_m, c.range_m, c.falloff_m)
}

/// Draws every ordered pair's link for one slot from robot positions.
pub fn slot(
    scenario: &Scenario,
    rng: &mut impl Rng,
    t_ns: u64,
    positions: &[nalgebra::Vector3<f64>],
) -> Vec<LinkSample> {
    let mut out = Vec::with_capacity(positions.len() * positions.len().saturating_sub(1));
    for (from, pf) in positions.iter().enumerate() {
        for (to, pt) in positions.iter().enumerate() {
            if from == to {
                continue;
            }
            let range_m = (pf - pt).norm();
            let d = strength(scenario, range_m);
            let delivered = rng.random::<f64>() < (1.0 - scenario.comm.packet_loss) * d;
            out.push(LinkSample {
                t_ns,
                from,
                to,
                range_m,
                strength: d,
                delivered,
            });
        }
    }
    out
}
