//! `comm/links.csv` for a recording that has no links: drawn from the robots' true distances
//! with the generator's model (logistic strength in range, seeded loss), so that merging runs
//! on recorded data as it does over an acoustic link.

use rand::Rng as _;

use crate::manifest::LinkModel;
use crate::rows::LinkRow;
use crate::types::Nanos;

/// The name of the random stream the loss draws come from (the generator's too).
const LINK_STREAM: &str = "comm.links";

/// One robot as the link model sees it.
pub(crate) struct Track<'a> {
    /// The robot's name.
    pub(crate) name: &'a str,
    /// Its time span, dataset ns (inclusive): it takes part in the slots inside it.
    pub(crate) span: (u64, u64),
    /// Its true planar positions `(t, x, y)`, strictly increasing in t, covering `span`.
    pub(crate) truth: &'a [(u64, f64, f64)],
}

impl Track<'_> {
    /// The true position at `t`, linearly interpolated; `None` outside the truth's span.
    fn position_at(&self, t: u64) -> Option<(f64, f64)> {
        let i = self.truth.partition_point(|&(tt, _, _)| tt < t);
        let &(t1, x1, y1) = self.truth.get(i)?;
        if t1 == t {
            return Some((x1, y1));
        }
        let &(t0, x0, y0) = self.truth.get(i.checked_sub(1)?)?;
        let a = (t - t0) as f64 / (t1 - t0) as f64;
        Some((x0 + a * (x1 - x0), y0 + a * (y1 - y0)))
    }
}

/// Link strength D at `range_m`.
pub(crate) fn strength(model: &LinkModel, range_m: f64) -> f64 {
    nekton_scenario::link_strength(range_m, model.range_m, model.falloff_m)
}

/// Slot length in ns (the model's `slot_s` is checked to be at least a millisecond).
fn slot_ns(model: &LinkModel) -> u64 {
    let ns = (model.slot_s * 1e9).round();
    // Checked by the options: slot_s ∈ [1e-3, 3600], so this is a small positive integer.
    #[allow(clippy::cast_possible_truncation)]
    let ns = ns as u64;
    ns.max(1)
}

/// Every slot from t = 0 to the end of the last robot's span, one row per ordered pair of
/// robots that are both inside their spans, in (slot, from, to) order with `from` and `to` in
/// the order of `tracks`; the loss is drawn in that order from the `comm.links` stream of
/// `model.seed`.
pub(crate) fn draw(tracks: &[Track<'_>], model: &LinkModel) -> Vec<LinkRow> {
    let mut rng = nekton_scenario::rng::stream(model.seed, LINK_STREAM);
    let end = tracks.iter().map(|t| t.span.1).max().unwrap_or(0);
    let step = slot_ns(model);
    let mut rows = Vec::new();
    let mut t = 0u64;
    while t <= end {
        let here: Vec<(&str, (f64, f64))> = tracks
            .iter()
            .filter(|tr| tr.span.0 <= t && t <= tr.span.1)
            .filter_map(|tr| tr.position_at(t).map(|p| (tr.name, p)))
            .collect();
        for &(from, pf) in &here {
            for &(to, pt) in &here {
                if from == to {
                    continue;
                }
                let range_m = (pf.0 - pt.0).hypot(pf.1 - pt.1);
                let d = strength(model, range_m);
                let delivered = rng.random::<f64>() < (1.0 - model.packet_loss) * d;
                rows.push(LinkRow {
                    timestamp: Nanos(t),
                    from: from.to_string(),
                    to: to.to_string(),
                    range_m,
                    strength: d,
                    delivered,
                });
            }
        }
        let Some(next) = t.checked_add(step) else {
            break;
        };
        t = next;
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> LinkModel {
        LinkModel {
            range_m: 4.0,
            falloff_m: 0.5,
            packet_loss: 0.0,
            bandwidth_bps: 1200.0,
            max_message_bytes: 192,
            slot_s: 1.0,
            seed: 3,
        }
    }

    const S: u64 = 1_000_000_000;

    #[test]
    fn rows_cover_the_pairs_inside_their_spans_at_interpolated_ranges() {
        let a = [(0, 0.0, 0.0), (10 * S, 0.0, 0.0)];
        let b = [(0, 2.0, 0.0), (2 * S, 6.0, 0.0)];
        let tracks = [
            Track {
                name: "robot1",
                span: (0, 3 * S),
                truth: &a,
            },
            Track {
                name: "robot2",
                span: (S / 2, 2 * S),
                truth: &b,
            },
        ];
        let rows = draw(&tracks, &model());
        let got: Vec<(u64, &str, f64)> = rows
            .iter()
            .map(|r| (r.timestamp.0 / S, r.from.as_str(), r.range_m))
            .collect();
        assert_eq!(
            got,
            [
                (1, "robot1", 4.0),
                (1, "robot2", 4.0),
                (2, "robot1", 6.0),
                (2, "robot2", 6.0)
            ]
        );
        assert_eq!(rows[0].strength, 0.5);
        assert!(rows[2].strength < 0.02);
        // Same seed, same draws.
        assert_eq!(draw(&tracks, &model()), rows);
    }

    #[test]
    fn loss_is_drawn_at_the_stated_rate() {
        let a = [(0, 0.0, 0.0), (4000 * S, 0.0, 0.0)];
        let b = [(0, 0.1, 0.0), (4000 * S, 0.1, 0.0)];
        let tracks = [
            Track {
                name: "a",
                span: (0, 3999 * S),
                truth: &a,
            },
            Track {
                name: "b",
                span: (0, 3999 * S),
                truth: &b,
            },
        ];
        let mut m = model();
        m.packet_loss = 0.3;
        let rows = draw(&tracks, &m);
        assert_eq!(rows.len(), 8000);
        let delivered = rows.iter().filter(|r| r.delivered).count() as f64 / 8000.0;
        // D ≈ 1 at 0.1 m; binomial standard error √(0.21 / 8000) ≈ 0.005: 4σ bounds.
        assert!((delivered - 0.7).abs() < 0.02, "{delivered}");
    }
}
