//! Data association against the truth labels: which physical tag each detection saw, which
//! physical tag each landmark key stands for, and how often the estimator's association agreed.
//!
//! 1. A detection (`detections.csv`) is matched to a truth label (`labels/visible.csv`) of the
//!    same frame and tag id whose corners are nearest (RMS over the four corners), if within
//!    [`LABEL_MATCH_TOL_PX`]; each label is used once, nearest pairs first. Unmatched detections
//!    are false detections (no physical tag).
//! 2. Each detection's association (`associations.csv`, joined on (timestamp, detection)) names
//!    a landmark key: an existing key, or `new:<k>`, which in robot `r`'s file creates key `r:k`
//!    (the pipeline's convention), or `reject`.
//! 3. Each key is mapped to the physical tag that most of its detections' labels name (over all
//!    robots; a false detection votes for "none"; ties go to the smaller landmark id, with "none"
//!    last).
//! 4. A detection is *correct* when it was associated (not rejected) and its key's physical tag is
//!    its own label. Precision = correct / associated. Recall = correct / true detections, both
//!    counted over detections of tags *wholly visible*: the tag with its white ring inside the
//!    image (every corner of the black square at least one cell, a side over 8, from the
//!    border) and unoccluded (`visible_fraction` ≥ [`WHOLE_MIN_VISIBLE`]). A tag cut by the
//!    image edge that the detector finds is a true detection (precision counts it like any
//!    other), but one it misses, or the front-end rejects, is not a miss. F1 is the harmonic
//!    mean of the two.

use nalgebra::Vector2;
use std::collections::{BTreeMap, BTreeSet};

use nekton_dataset::{
    AssociationRow, AssociationTarget, DetectionRow, LandmarkId, LandmarkKey, MergeRecord, Nanos,
    VisibleRow,
};
use serde::{Deserialize, Serialize};

/// Largest RMS corner distance, pixels, at which a detection is taken to be a label's tag.
/// Refined corners of a real detection are within ~1 px of the exact ones; a different tag of
/// the same id in the same frame is at least a tag's width (tens of pixels) away.
pub const LABEL_MATCH_TOL_PX: f64 = 4.0;

/// The least `visible_fraction` of a whole-in-image label counted as unoccluded for recall. A
/// rendered label's fraction is the id buffer's pixel count over the projected area, which pixel
/// rounding moves by a few percent either way; the geometric labels' 5 × 5 occlusion grid moves
/// in steps of 4%. 0.95 keeps one hidden grid point and the rounding, and drops tags the seabed
/// really hides.
pub const WHOLE_MIN_VISIBLE: f64 = 0.95;

/// One detection with its truth label and association.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledDetection {
    /// The robot that made it.
    pub robot: String,
    /// Frame time.
    pub timestamp: Nanos,
    /// Index within the frame.
    pub detection: u32,
    /// The physical tag it saw; `None` for a false detection.
    pub label: Option<LandmarkId>,
    /// Its tag is wholly visible, [`wholly_visible`] (it counts for recall).
    pub whole: bool,
    /// The key it was associated with; `None` when rejected (or not associated at all).
    pub key: Option<LandmarkKey>,
    /// Whether the association created the key (`new:<k>`).
    pub is_new: bool,
    /// Whether associations.csv has a row for it.
    pub has_association: bool,
    /// The association method (`method` column; `""` without a row).
    pub method: String,
}

/// Whether a label's tag is wholly visible in a `width` × `height` image (see the module doc).
pub fn wholly_visible(label: &VisibleRow, (width, height): (u32, u32)) -> bool {
    let c = &label.corners;
    let side = (0..4)
        .map(|i| (c[(i + 1) % 4] - c[i]).norm())
        .fold(f64::INFINITY, f64::min);
    let cell = side / 8.0;
    let (w, h) = (f64::from(width), f64::from(height));
    label.is_whole_in_image()
        && label.visible_fraction >= WHOLE_MIN_VISIBLE
        && c.iter()
            .all(|p| p.x >= cell && p.y >= cell && p.x <= w - cell && p.y <= h - cell)
}

/// Detections matched to labels (of one frame and tag id) by their corners: the pairs whose
/// RMS corner distance is within [`LABEL_MATCH_TOL_PX`], nearest first (ties by detection, then
/// label index), each detection and label used once, as `(rms, detection, label)`.
pub fn nearest_pairs(
    detections: &[[Vector2<f64>; 4]],
    labels: &[[Vector2<f64>; 4]],
) -> Vec<(f64, usize, usize)> {
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, d) in detections.iter().enumerate() {
        for (j, l) in labels.iter().enumerate() {
            let rms = (d
                .iter()
                .zip(l)
                .map(|(a, b)| (a - b).norm_squared())
                .sum::<f64>()
                / 4.0)
                .sqrt();
            if rms <= LABEL_MATCH_TOL_PX {
                pairs.push((rms, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let (mut used_d, mut used_l) = (BTreeSet::new(), BTreeSet::new());
    pairs.retain(|&(_, i, j)| {
        let fresh = !used_d.contains(&i) && !used_l.contains(&j);
        if fresh {
            used_d.insert(i);
            used_l.insert(j);
        }
        fresh
    });
    pairs
}

/// The detections of one robot (whose images are `image` = width × height) joined with labels
/// and associations, in time order; also returns the number of association rows that name no
/// detection.
pub fn label_detections(
    robot: &str,
    image: (u32, u32),
    labels: &[VisibleRow],
    detections: &[DetectionRow],
    associations: &[AssociationRow],
) -> (Vec<LabelledDetection>, usize) {
    let mut labels_by_frame: BTreeMap<(Nanos, u32), Vec<&VisibleRow>> = BTreeMap::new();
    for l in labels {
        labels_by_frame
            .entry((l.timestamp, l.tag_id.0))
            .or_default()
            .push(l);
    }
    let mut detections_by_frame: BTreeMap<(Nanos, u32), Vec<&DetectionRow>> = BTreeMap::new();
    for d in detections {
        detections_by_frame
            .entry((d.timestamp, d.tag_id.0))
            .or_default()
            .push(d);
    }
    // Per (frame, tag id): nearest pairs first, each label once.
    let mut label_of: BTreeMap<(Nanos, u32), &VisibleRow> = BTreeMap::new();
    for (frame_tag, dets) in &detections_by_frame {
        let Some(cands) = labels_by_frame.get(frame_tag) else {
            continue;
        };
        let det_corners: Vec<_> = dets.iter().map(|d| d.corners).collect();
        let label_corners: Vec<_> = cands.iter().map(|l| l.corners).collect();
        for (_, i, j) in nearest_pairs(&det_corners, &label_corners) {
            label_of.insert((dets[i].timestamp, dets[i].detection), cands[j]);
        }
    }
    let mut assoc_of: BTreeMap<(Nanos, u32), &AssociationRow> = BTreeMap::new();
    for a in associations {
        assoc_of.insert((a.timestamp, a.detection), a);
    }
    let mut out = Vec::with_capacity(detections.len());
    let mut joined = 0;
    for d in detections {
        let id = (d.timestamp, d.detection);
        let assoc = assoc_of.get(&id);
        joined += usize::from(assoc.is_some());
        let (key, is_new) = match assoc.map(|a| &a.landmark_key) {
            Some(AssociationTarget::Existing(key)) => (Some(key.clone()), false),
            Some(AssociationTarget::New(k)) => (
                Some(LandmarkKey {
                    robot: robot.to_string(),
                    index: *k,
                }),
                true,
            ),
            Some(AssociationTarget::Reject) | None => (None, false),
        };
        out.push(LabelledDetection {
            robot: robot.to_string(),
            timestamp: d.timestamp,
            detection: d.detection,
            label: label_of.get(&id).map(|l| l.landmark),
            whole: label_of.get(&id).is_some_and(|l| wholly_visible(l, image)),
            key,
            is_new,
            has_association: assoc.is_some(),
            method: assoc.map(|a| a.method.clone()).unwrap_or_default(),
        });
    }
    out.sort_by_key(|d| (d.timestamp, d.detection));
    (out, associations.len() - joined.min(associations.len()))
}

/// Each key's physical tag by majority vote of its detections' labels (see the module doc).
pub fn map_keys(detections: &[LabelledDetection]) -> BTreeMap<LandmarkKey, Option<LandmarkId>> {
    let mut votes: BTreeMap<&LandmarkKey, BTreeMap<Option<LandmarkId>, usize>> = BTreeMap::new();
    for d in detections {
        if let Some(key) = &d.key {
            *votes.entry(key).or_default().entry(d.label).or_default() += 1;
        }
    }
    votes
        .into_iter()
        .map(|(key, counts)| {
            // Max count; among equal counts the smallest Some id, then None.
            let best = counts
                .iter()
                .max_by(|a, b| {
                    a.1.cmp(b.1).then_with(|| match (a.0, b.0) {
                        (Some(x), Some(y)) => y.cmp(x),
                        (Some(_), None) => std::cmp::Ordering::Greater,
                        (None, Some(_)) => std::cmp::Ordering::Less,
                        (None, None) => std::cmp::Ordering::Equal,
                    })
                })
                .and_then(|(label, _)| *label);
            (key.clone(), best)
        })
        .collect()
}

/// What went wrong with one detection's association, for the errors-over-time plot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DaErrorKind {
    /// Associated with a key that stands for another physical tag (or for none), or a false
    /// detection accepted.
    Wrong,
    /// A `new:` key for a physical tag the robot already had a key for.
    FalseNew,
    /// A true detection of a tag the robot already had a key for, rejected.
    MissedReobservation,
}

/// One association error at one time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaEvent {
    /// Frame time, seconds.
    pub t_s: f64,
    /// The association method.
    pub method: String,
    /// What went wrong.
    pub kind: DaErrorKind,
}

/// Data-association counts and scores of one robot and one method.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DaMetrics {
    /// Detections (rows of detections.csv with this method).
    pub detections: usize,
    /// Detections that match a truth label (real tags, whole in the image or cut by its edge).
    pub true_detections: usize,
    /// True detections of wholly visible tags (recall's denominator).
    #[serde(default)]
    pub whole_detections: usize,
    /// Correct associations among `whole_detections` (recall's numerator).
    #[serde(default)]
    pub whole_correct: usize,
    /// Detections that match no truth label.
    pub false_detections: usize,
    /// Detections associated with a key (existing or new).
    pub associated: usize,
    /// Detections rejected (or without an association row).
    pub rejects: usize,
    /// Associated detections whose key stands for their own physical tag.
    pub correct: usize,
    /// Associated detections that are not correct (`associated − correct`).
    pub wrong_associations: usize,
    /// `new:` keys created.
    pub new_landmarks: usize,
    /// `new:` keys for a physical tag this robot already had a key for (these may still count
    /// as correct: the duplicate key stands for the right tag).
    pub false_new_landmarks: usize,
    /// Rejected true detections of a tag this robot already had a key for.
    pub missed_reobservations: usize,
    /// `correct / associated`; `null` when nothing was associated.
    pub precision: Option<f64>,
    /// `whole_correct / whole_detections`; `null` when there were none.
    pub recall: Option<f64>,
    /// Harmonic mean of precision and recall; `null` when either is.
    pub f1: Option<f64>,
}

fn ratio(num: usize, den: usize) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

/// Per-method metrics of one robot's detections (in time order), and its error events.
pub fn score_robot(
    detections: &[LabelledDetection],
    key_map: &BTreeMap<LandmarkKey, Option<LandmarkId>>,
) -> (BTreeMap<String, DaMetrics>, Vec<DaEvent>) {
    let mut out: BTreeMap<String, DaMetrics> = BTreeMap::new();
    let mut events = Vec::new();
    // Physical tags this robot has had a key for (created or associated), so far in time.
    let mut known: BTreeSet<LandmarkId> = BTreeSet::new();
    let physical = |key: &LandmarkKey| key_map.get(key).copied().flatten();
    let mut i = 0;
    while i < detections.len() {
        // A frame's detections see the keys known before the frame.
        let t = detections[i].timestamp;
        let frame_end = detections[i..]
            .iter()
            .position(|d| d.timestamp != t)
            .map_or(detections.len(), |k| i + k);
        let mut learned = Vec::new();
        for d in &detections[i..frame_end] {
            let m = out.entry(d.method.clone()).or_default();
            let mut event = |kind| {
                events.push(DaEvent {
                    t_s: d.timestamp.as_secs_f64(),
                    method: d.method.clone(),
                    kind,
                });
            };
            m.detections += 1;
            match d.label {
                Some(_) => m.true_detections += 1,
                None => m.false_detections += 1,
            }
            m.whole_detections += usize::from(d.whole);
            match &d.key {
                Some(key) => {
                    m.associated += 1;
                    let phys = physical(key);
                    let correct = d.label.is_some() && phys == d.label;
                    if correct {
                        m.correct += 1;
                        m.whole_correct += usize::from(d.whole);
                    } else {
                        m.wrong_associations += 1;
                        event(DaErrorKind::Wrong);
                    }
                    if d.is_new {
                        m.new_landmarks += 1;
                        if phys.is_some_and(|p| known.contains(&p)) {
                            m.false_new_landmarks += 1;
                            event(DaErrorKind::FalseNew);
                        }
                    }
                    learned.extend(phys);
                }
                None => {
                    m.rejects += 1;
                    if d.label.is_some_and(|l| known.contains(&l)) {
                        m.missed_reobservations += 1;
                        event(DaErrorKind::MissedReobservation);
                    }
                }
            }
        }
        known.extend(learned);
        i = frame_end;
    }
    for m in out.values_mut() {
        m.finish();
    }
    (out, events)
}

impl DaMetrics {
    /// Adds `other`'s counts (the scores need [`DaMetrics::finish`] again).
    pub fn add_counts(&mut self, other: &Self) {
        self.detections += other.detections;
        self.true_detections += other.true_detections;
        self.whole_detections += other.whole_detections;
        self.whole_correct += other.whole_correct;
        self.false_detections += other.false_detections;
        self.associated += other.associated;
        self.rejects += other.rejects;
        self.correct += other.correct;
        self.wrong_associations += other.wrong_associations;
        self.new_landmarks += other.new_landmarks;
        self.false_new_landmarks += other.false_new_landmarks;
        self.missed_reobservations += other.missed_reobservations;
    }

    /// Computes precision, recall and F1 from the counts.
    pub fn finish(&mut self) {
        self.precision = ratio(self.correct, self.associated);
        self.recall = ratio(self.whole_correct, self.whole_detections);
        self.f1 = match (self.precision, self.recall) {
            (Some(p), Some(r)) if p + r > 0.0 => Some(2.0 * p * r / (p + r)),
            (Some(_), Some(_)) => Some(0.0),
            _ => None,
        };
    }
}

/// Cross-robot landmark correspondences at merges, scored against the key mapping.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MergeMetrics {
    /// Merges in merges.jsonl (revocations not counted).
    pub merges: usize,
    /// Revocations in merges.jsonl: alignments a robot withdrew when its grown map
    /// contradicted them. The pairs of the records they undo still count above: they were
    /// fused until then.
    #[serde(default)]
    pub revocations: usize,
    /// Matched pairs `[key_a, key_b]` over all merges.
    pub pairs: usize,
    /// Pairs whose two keys stand for the same physical tag.
    pub correct_pairs: usize,
    /// `correct_pairs / pairs`; `null` without pairs.
    pub precision: Option<f64>,
    /// Physical tags seen by both robots by the merge time (keys of each robot's associations
    /// up to then), summed over merges.
    pub shared_landmarks: usize,
    /// Shared tags that some correct pair of the merge matched, summed over merges.
    pub matched_shared_landmarks: usize,
    /// `matched_shared_landmarks / shared_landmarks`; `null` when no tag was shared.
    pub recall: Option<f64>,
    /// Shared tags whose summary the receiver had received by the merge time (merges.jsonl's
    /// `received`), summed over merges: the correspondences it could have found.
    pub received_shared_landmarks: usize,
    /// Received shared tags that some correct pair of the merge matched, summed over merges.
    pub matched_received_shared_landmarks: usize,
    /// `matched_received_shared_landmarks / received_shared_landmarks`; `null` when no shared tag
    /// had been received (or the file predates `received`).
    pub recall_received: Option<f64>,
    /// Bytes the merges report.
    pub bytes: u64,
    /// One entry per merge, in file order.
    pub per_merge: Vec<MergeEntry>,
}

/// One merge's correspondence counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MergeEntry {
    /// Merge time, seconds.
    pub t_s: f64,
    /// The two robots `[a, b]`.
    pub robots: [String; 2],
    /// Matched pairs.
    pub pairs: usize,
    /// Correct pairs.
    pub correct_pairs: usize,
    /// Physical tags both robots had keys for.
    pub shared_landmarks: usize,
    /// Of those, matched by a correct pair.
    pub matched_shared_landmarks: usize,
    /// Shared tags whose summary the receiver had received.
    pub received_shared_landmarks: usize,
    /// Of those, matched by a correct pair.
    pub matched_received_shared_landmarks: usize,
}

/// Scores merges.jsonl's correspondences; `detections` are every robot's, `key_map` from
/// [`map_keys`].
pub fn score_merges(
    merges: &[MergeRecord],
    detections: &[LabelledDetection],
    key_map: &BTreeMap<LandmarkKey, Option<LandmarkId>>,
) -> MergeMetrics {
    let physical = |key: &LandmarkKey| key_map.get(key).copied().flatten();
    let seen_by = |robot: &str, t: Nanos| -> BTreeSet<LandmarkId> {
        detections
            .iter()
            .filter(|d| d.robot == robot && d.timestamp <= t)
            .filter_map(|d| d.key.as_ref().and_then(physical))
            .collect()
    };
    let revocations = merges.iter().filter(|m| m.revoked).count();
    let mut m = MergeMetrics {
        merges: merges.len() - revocations,
        revocations,
        ..MergeMetrics::default()
    };
    for merge in merges.iter().filter(|m| !m.revoked) {
        let mut correct = 0;
        let mut matched = BTreeSet::new();
        for [a, b] in &merge.matched {
            let (pa, pb) = (physical(a), physical(b));
            if pa.is_some() && pa == pb {
                correct += 1;
                matched.extend(pa);
            }
        }
        let shared: BTreeSet<LandmarkId> = seen_by(&merge.robots[0], merge.timestamp)
            .intersection(&seen_by(&merge.robots[1], merge.timestamp))
            .copied()
            .collect();
        let recalled = shared.intersection(&matched).count();
        let received: BTreeSet<LandmarkId> = merge.received.iter().filter_map(physical).collect();
        let received_shared: BTreeSet<LandmarkId> =
            shared.intersection(&received).copied().collect();
        let received_recalled = received_shared.intersection(&matched).count();
        m.pairs += merge.matched.len();
        m.correct_pairs += correct;
        m.shared_landmarks += shared.len();
        m.matched_shared_landmarks += recalled;
        m.received_shared_landmarks += received_shared.len();
        m.matched_received_shared_landmarks += received_recalled;
        m.bytes += merge.bytes;
        m.per_merge.push(MergeEntry {
            t_s: merge.timestamp.as_secs_f64(),
            robots: merge.robots.clone(),
            pairs: merge.matched.len(),
            correct_pairs: correct,
            shared_landmarks: shared.len(),
            matched_shared_landmarks: recalled,
            received_shared_landmarks: received_shared.len(),
            matched_received_shared_landmarks: received_recalled,
        });
    }
    m.precision = ratio(m.correct_pairs, m.pairs);
    m.recall = ratio(m.matched_shared_landmarks, m.shared_landmarks);
    m.recall_received = ratio(
        m.matched_received_shared_landmarks,
        m.received_shared_landmarks,
    );
    m
}

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Vector2};
    use nekton_dataset::TagId;

    use super::*;

    const IMAGE: (u32, u32) = (640, 480);

    fn corners(x: f64) -> [Vector2<f64>; 4] {
        [
            Vector2::new(x, 10.0),
            Vector2::new(x + 20.0, 10.0),
            Vector2::new(x + 20.0, 30.0),
            Vector2::new(x, 30.0),
        ]
    }

    fn label(t: u64, landmark: u32, tag: u32, x: f64) -> VisibleRow {
        VisibleRow {
            timestamp: Nanos(t),
            landmark: LandmarkId(landmark),
            tag_id: TagId(tag),
            corners: corners(x),
            distance_m: 2.0,
            visible_fraction: 1.0,
            in_image_fraction: 1.0,
        }
    }

    fn det(t: u64, detection: u32, tag: u32, x: f64) -> DetectionRow {
        DetectionRow {
            timestamp: Nanos(t),
            detection,
            tag_id: TagId(tag),
            corners: corners(x),
            decision_margin: 50.0,
            hamming: 0,
        }
    }

    fn assoc(t: u64, detection: u32, target: &str) -> AssociationRow {
        AssociationRow {
            timestamp: Nanos(t),
            detection,
            landmark_key: target.parse().unwrap(),
            method: "id".into(),
            score: 1.0,
        }
    }

    /// Ten frames; each sees landmark 0 (tag 5, left) and landmark 1 (tag 5 too: a repeated
    /// id, right). Returns labels, detections and perfect associations.
    fn two_tags() -> (Vec<VisibleRow>, Vec<DetectionRow>, Vec<AssociationRow>) {
        let mut labels = Vec::new();
        let mut dets = Vec::new();
        let mut assocs = Vec::new();
        for f in 0..10u64 {
            let t = f * 100;
            labels.push(label(t, 0, 5, 100.0));
            labels.push(label(t, 1, 5, 300.0));
            // Detections a little off the exact corners, listed right tag first.
            dets.push(det(t, 0, 5, 300.6));
            dets.push(det(t, 1, 5, 99.5));
            let (k1, k0) = if f == 0 {
                ("new:0", "new:1")
            } else {
                ("auv0:0", "auv0:1")
            };
            assocs.push(assoc(t, 0, k1));
            assocs.push(assoc(t, 1, k0));
        }
        (labels, dets, assocs)
    }

    fn score(labels: &[VisibleRow], dets: &[DetectionRow], assocs: &[AssociationRow]) -> DaMetrics {
        let (ld, orphans) = label_detections("auv0", IMAGE, labels, dets, assocs);
        assert_eq!(orphans, 0);
        let keys = map_keys(&ld);
        let (m, _) = score_robot(&ld, &keys);
        m["id"].clone()
    }

    #[test]
    fn perfect_associations_score_one() {
        let (labels, dets, assocs) = two_tags();
        let (ld, _) = label_detections("auv0", IMAGE, &labels, &dets, &assocs);
        assert_eq!(ld[0].label, Some(LandmarkId(1)), "right tag is landmark 1");
        assert_eq!(ld[1].label, Some(LandmarkId(0)));
        let keys = map_keys(&ld);
        let k = |i| LandmarkKey {
            robot: "auv0".into(),
            index: i,
        };
        assert_eq!(keys[&k(0)], Some(LandmarkId(1)));
        assert_eq!(keys[&k(1)], Some(LandmarkId(0)));
        let m = score(&labels, &dets, &assocs);
        assert_eq!((m.detections, m.correct, m.new_landmarks), (20, 20, 2));
        assert_eq!(
            (m.precision, m.recall, m.f1),
            (Some(1.0), Some(1.0), Some(1.0))
        );
        assert_eq!(m.false_new_landmarks + m.missed_reobservations, 0);
    }

    #[test]
    fn a_swapped_association_lowers_precision_by_two_twentieths() {
        // In frame 4 the two detections' keys are swapped: both are wrong, the majority of
        // each key is unchanged, so precision = recall = 18/20.
        let (labels, dets, mut assocs) = two_tags();
        assocs[8] = assoc(400, 0, "auv0:1");
        assocs[9] = assoc(400, 1, "auv0:0");
        let m = score(&labels, &dets, &assocs);
        assert_eq!((m.correct, m.wrong_associations), (18, 2));
        assert!((m.precision.unwrap() - 0.9).abs() < 1e-12);
        assert!((m.recall.unwrap() - 0.9).abs() < 1e-12);
        assert!((m.f1.unwrap() - 0.9).abs() < 1e-12);
    }

    #[test]
    fn rejects_false_detections_and_false_new_keys() {
        let (labels, mut dets, mut assocs) = two_tags();
        // Frame 3: the right tag is rejected (a missed re-observation: recall drops, not
        // precision). Frame 6: the left tag gets a new key (a false new landmark).
        assocs[6] = assoc(300, 0, "reject");
        assocs[13] = assoc(600, 1, "new:2");
        // Frame 8: a false detection (no label near it) accepted as landmark auv0:0.
        dets.push(det(800, 2, 5, 500.0));
        assocs.push(assoc(800, 2, "auv0:0"));
        assocs.sort_by_key(|a| (a.timestamp, a.detection));
        dets.sort_by_key(|d| (d.timestamp, d.detection));
        let m = score(&labels, &dets, &assocs);
        assert_eq!(m.detections, 21);
        assert_eq!((m.true_detections, m.false_detections), (20, 1));
        assert_eq!((m.rejects, m.missed_reobservations), (1, 1));
        assert_eq!((m.new_landmarks, m.false_new_landmarks), (3, 1));
        // auv0:2 (the duplicate) stands for landmark 0: counted correct. The false detection
        // is the one wrong association.
        assert_eq!((m.associated, m.correct, m.wrong_associations), (20, 19, 1));
        assert!((m.precision.unwrap() - 19.0 / 20.0).abs() < 1e-12);
        assert!((m.recall.unwrap() - 19.0 / 20.0).abs() < 1e-12);
    }

    /// A tag cut by the image edge that the detector finds is a true detection (before version-2
    /// labels it was a false one); it counts for precision but not for recall, and neither does
    /// a whole tag the seabed half hides.
    #[test]
    fn edge_and_occluded_tags_are_true_detections_outside_recall() {
        let (mut labels, mut dets, mut assocs) = two_tags();
        // Frames 0..10: a third tag (landmark 2, id 7) cut by the left edge, found and mapped.
        for f in 0..10u64 {
            let t = f * 100;
            let mut l = label(t, 2, 7, -4.0);
            l.in_image_fraction = 0.8;
            l.visible_fraction = 0.8;
            labels.push(l);
            dets.push(det(t, 2, 7, -3.5));
            assocs.push(assoc(t, 2, if f == 0 { "new:2" } else { "auv0:2" }));
        }
        // Frame 5: the left tag is half hidden and rejected; frame 6: the edge tag rejected.
        // Frame 9: the right tag's white ring is cut by the top border (its black square is
        // whole, 2 px from the edge, less than a 2.5 px cell): detected, not counted for recall.
        for c in labels[19]
            .corners
            .iter_mut()
            .chain(dets[18].corners.iter_mut())
        {
            c.y -= 8.0;
        }
        labels[10].visible_fraction = 0.5;
        assocs[11] = assoc(500, 1, "reject");
        assocs[26] = assoc(600, 2, "reject");
        let m = score(&labels, &dets, &assocs);
        assert_eq!((m.true_detections, m.false_detections), (30, 0));
        assert_eq!((m.associated, m.correct), (28, 28));
        assert_eq!(m.precision, Some(1.0));
        // Recall over the 18 wholly visible detections, all correct.
        assert_eq!((m.whole_detections, m.whole_correct), (18, 18));
        assert_eq!(m.recall, Some(1.0));
        // Without the edge label the same detections are false detections.
        labels.retain(|l| l.landmark != LandmarkId(2));
        let m = score(&labels, &dets, &assocs);
        assert_eq!((m.true_detections, m.false_detections), (20, 10));
        assert!((m.precision.unwrap() - 19.0 / 28.0).abs() < 1e-12);
    }

    #[test]
    fn merges_score_pairs_and_shared_landmarks() {
        let (labels, dets, assocs) = two_tags();
        let (mut ld, _) = label_detections("auv0", IMAGE, &labels, &dets, &assocs);
        // auv1 sees both tags too, with its own keys: auv1:0 is landmark 0, auv1:1 landmark 1.
        let assocs1: Vec<_> = assocs
            .iter()
            .map(|a| {
                let text = match a.landmark_key.to_string().as_str() {
                    "new:0" => "new:1".to_string(),
                    "new:1" => "new:0".to_string(),
                    "auv0:0" => "auv1:1".to_string(),
                    _ => "auv1:0".to_string(),
                };
                assoc(a.timestamp.0, a.detection, &text)
            })
            .collect();
        let (ld1, _) = label_detections("auv1", IMAGE, &labels, &dets, &assocs1);
        ld.extend(ld1);
        let keys = map_keys(&ld);
        let key = |s: &str| s.parse::<LandmarkKey>().unwrap();
        let merge = |matched: Vec<[LandmarkKey; 2]>| MergeRecord {
            timestamp: Nanos(900),
            robots: ["auv0".into(), "auv1".into()],
            matched,
            a_from_b: Isometry3::identity(),
            bytes: 100,
            received: vec![key("auv1:0")],
            revoked: false,
        };
        // One right pair (auv0:0 is landmark 1 = auv1:1), one wrong pair.
        let merges = [merge(vec![
            [key("auv0:0"), key("auv1:1")],
            [key("auv0:1"), key("auv1:1")],
        ])];
        let m = score_merges(&merges, &ld, &keys);
        assert_eq!((m.pairs, m.correct_pairs), (2, 1));
        assert_eq!(m.precision, Some(0.5));
        assert_eq!((m.shared_landmarks, m.matched_shared_landmarks), (2, 1));
        assert_eq!(m.recall, Some(0.5));
        // The receiver had received auv1:0 (landmark 0) only, which no pair matched.
        assert_eq!(
            (
                m.received_shared_landmarks,
                m.matched_received_shared_landmarks
            ),
            (1, 0)
        );
        assert_eq!(m.recall_received, Some(0.0));
        assert_eq!(m.bytes, 100);
        let none = score_merges(&[], &ld, &keys);
        assert_eq!((none.precision, none.recall), (None, None));
        assert_eq!(none.recall_received, None);
    }
}
