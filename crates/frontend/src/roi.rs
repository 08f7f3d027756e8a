//! Prediction-guided detection: the filter predicts where each mapped tag appears (corners and
//! their covariance `H Σ Hᵀ`), and the detector searches only regions of interest (ROIs) around
//! those predictions, plus thin strips along the image edges where new tags enter; a
//! [`RoiPlanner`] falls back to a full-frame search every `full_frame_period` frames and
//! whenever the prediction looks poor.
//!
//! Why crops give the same corners as the full frame: the apriltag library's adaptive threshold
//! works on 4 × 4 pixel tiles counted from the image origin (of the decimated image), and every
//! later step (clustering, quad fit, decoding) is local. A crop whose origin is a multiple of
//! `4 · quad_decimate` therefore sees the same tiles, so a tag away from the crop's edge gives
//! the same quad; [`RoiConfig::align_px`] keeps origins on that grid and the margins keep tags
//! away from the crop edge. Pixels follow DESIGN.md, so shifting corners back is adding the
//! crop's integer origin.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::Vector2;
use nekton_geom::MapKey;
use serde::{Deserialize, Serialize};

use crate::detect::{Detection, Detector};
use crate::error::{FrontendError, Result};
use crate::image::GrayImage;
use crate::prediction::Candidate;

/// How ROIs are grown and when the planner searches the full frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RoiConfig {
    /// Each predicted corner's box is grown by this many standard deviations (default 3).
    pub sigma_k: f64,
    /// Margin around the grown box, as a fraction of the predicted tag's longest side
    /// (default 0.3): the white quiet zone (one cell of ten) and the threshold's tile
    /// neighbourhood must be in the crop for the quad to be found.
    pub margin_side_fraction: f64,
    /// Smallest margin, pixels (default 8: two threshold tiles).
    pub margin_min_px: f64,
    /// Smallest ROI side, pixels (default 32); smaller crops are grown around their centre.
    pub min_side_px: u32,
    /// ROI origins and ends are snapped outwards to multiples of this (default 8; must be a
    /// multiple of `4 · quad_decimate` for crop and full-frame corners to agree).
    pub align_px: u32,
    /// A full-frame search once every this many frames, to find new tags (default 10: once a
    /// second at 10 Hz); 1 searches every frame in full.
    pub full_frame_period: u32,
    /// When the ROIs cover more than this fraction of the image, the full frame is searched
    /// instead (default 0.5).
    pub max_area_fraction: f64,
    /// Search strips along the image edges where the image motion brings new tags in
    /// (default true).
    pub edge_strips: bool,
    /// Quad decimation of the edge strips (default 2: a quarter of the pixels for the quad
    /// search; what is found there is located again at full resolution).
    pub strip_decimate: u32,
    /// When a tag predicted inside its ROI is not found there, search the full frame again in
    /// the same frame (default true); otherwise the next frame is searched in full.
    pub retry_missing: bool,
}

impl Default for RoiConfig {
    fn default() -> Self {
        Self {
            sigma_k: 3.0,
            margin_side_fraction: 0.3,
            margin_min_px: 8.0,
            min_side_px: 32,
            align_px: 8,
            full_frame_period: 10,
            max_area_fraction: 0.5,
            edge_strips: true,
            strip_decimate: 2,
            retry_missing: true,
        }
    }
}

impl RoiConfig {
    /// Checks every value's range.
    ///
    /// # Errors
    /// [`FrontendError::InvalidConfig`] naming the first bad value.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(FrontendError::InvalidConfig(what));
        if !(self.sigma_k.is_finite() && self.sigma_k >= 0.0) {
            return bad(format!("roi.sigma_k = {} (>= 0)", self.sigma_k));
        }
        if !(self.margin_side_fraction.is_finite() && self.margin_side_fraction >= 0.0) {
            return bad(format!(
                "roi.margin_side_fraction = {} (>= 0)",
                self.margin_side_fraction
            ));
        }
        if !(self.margin_min_px.is_finite() && self.margin_min_px >= 0.0) {
            return bad(format!("roi.margin_min_px = {} (>= 0)", self.margin_min_px));
        }
        if self.align_px == 0 {
            return bad("roi.align_px = 0 (>= 1)".to_owned());
        }
        if !(1..=4).contains(&self.strip_decimate) {
            return bad(format!(
                "roi.strip_decimate = {} (1..=4)",
                self.strip_decimate
            ));
        }
        if self.full_frame_period == 0 {
            return bad("roi.full_frame_period = 0 (>= 1)".to_owned());
        }
        if !(self.max_area_fraction.is_finite() && self.max_area_fraction > 0.0) {
            return bad(format!(
                "roi.max_area_fraction = {} (> 0)",
                self.max_area_fraction
            ));
        }
        Ok(())
    }
}

/// An axis-aligned region of the image, whole pixels `[x, x + width) × [y, y + height)`, and
/// the tag ids predicted to lie entirely inside it (those the planner expects to find).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Roi {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Tag ids predicted entirely inside, sorted.
    pub expected: Vec<u32>,
    /// Quad decimation to search it at: 1 for regions around predicted tags; the edge strips
    /// are searched coarser ([`RoiConfig::strip_decimate`]) and what they find is located
    /// again at full resolution.
    pub decimate: u32,
}

impl Roi {
    /// Pixels covered.
    pub fn area(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }

    /// Whether the two regions share a pixel.
    pub fn overlaps(&self, other: &Roi) -> bool {
        self.x < other.x + other.width
            && other.x < self.x + self.width
            && self.y < other.y + other.height
            && other.y < self.y + self.height
    }

    /// Whether the point (pixels) lies inside.
    pub fn contains(&self, p: &Vector2<f64>) -> bool {
        p.x >= f64::from(self.x)
            && p.x < f64::from(self.x + self.width)
            && p.y >= f64::from(self.y)
            && p.y < f64::from(self.y + self.height)
    }

    /// The smallest region holding both; expected ids of both.
    fn union(&self, other: &Roi) -> Roi {
        let x = self.x.min(other.x);
        let y = self.y.min(other.y);
        let x1 = (self.x + self.width).max(other.x + other.width);
        let y1 = (self.y + self.height).max(other.y + other.height);
        let mut expected: Vec<u32> = self
            .expected
            .iter()
            .chain(&other.expected)
            .copied()
            .collect();
        expected.sort_unstable();
        expected.dedup();
        Roi {
            x,
            y,
            width: x1 - x,
            height: y1 - y,
            expected,
            decimate: self.decimate.min(other.decimate),
        }
    }
}

/// A box in continuous pixel coordinates, `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BoxF {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

/// The longest side of the predicted quadrilateral, pixels.
fn longest_side(corners: &[Vector2<f64>; 4]) -> f64 {
    (0..4)
        .map(|i| (corners[(i + 1) % 4] - corners[i]).norm())
        .fold(0.0, f64::max)
}

/// The box around a prediction: each corner grown by `sigma_k` of its own standard deviation
/// per axis (the diagonal of its 2 × 2 block of the covariance), then the margin.
fn grown_box(prediction: &Candidate, config: &RoiConfig) -> BoxF {
    let mut b = BoxF {
        x0: f64::INFINITY,
        y0: f64::INFINITY,
        x1: f64::NEG_INFINITY,
        y1: f64::NEG_INFINITY,
    };
    for (i, c) in prediction.predicted.iter().enumerate() {
        let sx = prediction.covariance[(2 * i, 2 * i)].max(0.0).sqrt();
        let sy = prediction.covariance[(2 * i + 1, 2 * i + 1)]
            .max(0.0)
            .sqrt();
        b.x0 = b.x0.min(c.x - config.sigma_k * sx);
        b.x1 = b.x1.max(c.x + config.sigma_k * sx);
        b.y0 = b.y0.min(c.y - config.sigma_k * sy);
        b.y1 = b.y1.max(c.y + config.sigma_k * sy);
    }
    let margin = (config.margin_side_fraction * longest_side(&prediction.predicted))
        .max(config.margin_min_px);
    BoxF {
        x0: b.x0 - margin,
        y0: b.y0 - margin,
        x1: b.x1 + margin,
        y1: b.y1 + margin,
    }
}

/// `b` as whole pixels: grown to `min_side` around its centre, snapped outwards to `align`,
/// clipped to the image; `None` when nothing of it is inside the image.
fn pixel_box(b: BoxF, width: u32, height: u32, config: &RoiConfig) -> Option<(u32, u32, u32, u32)> {
    if !(b.x0.is_finite() && b.y0.is_finite() && b.x1.is_finite() && b.y1.is_finite()) {
        return None;
    }
    let grow = |lo: f64, hi: f64| {
        let need = f64::from(config.min_side_px) - (hi - lo);
        if need > 0.0 {
            (lo - need / 2.0, hi + need / 2.0)
        } else {
            (lo, hi)
        }
    };
    let (x0, x1) = grow(b.x0, b.x1);
    let (y0, y1) = grow(b.y0, b.y1);
    let (w, h) = (f64::from(width), f64::from(height));
    if x1 <= 0.0 || y1 <= 0.0 || x0 >= w || y0 >= h {
        return None;
    }
    let a = config.align_px;
    // Pixel coordinates: `snap_down` gets v < width, `snap_up` clamps to `limit`, and flooring
    // a non-negative float to an integer is the intent.
    #[allow(clippy::cast_possible_truncation)]
    let snap_down = |v: f64| ((v.max(0.0) as u32) / a) * a;
    #[allow(clippy::cast_possible_truncation)]
    let snap_up = |v: f64, limit: u32| ((v.ceil().max(0.0) as u32).div_ceil(a) * a).min(limit);
    let (px0, py0) = (snap_down(x0), snap_down(y0));
    let (px1, py1) = (snap_up(x1, width), snap_up(y1, height));
    (px1 > px0 && py1 > py0).then_some((px0, py0, px1 - px0, py1 - py0))
}

/// Merges overlapping regions of the same decimation until none overlap, sorted by (y, x).
/// Regions of different decimations may overlap (a tag found in both is kept once).
pub fn merge_rois(rois: Vec<Roi>) -> Vec<Roi> {
    // Invariant: the regions in `out` do not overlap; each new one absorbs every region it
    // overlaps, repeatedly, since a union can reach regions that its parts did not.
    let mut out: Vec<Roi> = Vec::with_capacity(rois.len());
    for mut roi in rois {
        while let Some(k) = out
            .iter()
            .position(|o| o.decimate == roi.decimate && o.overlaps(&roi))
        {
            roi = out.swap_remove(k).union(&roi);
        }
        out.push(roi);
    }
    let mut rois = out;
    rois.sort_by_key(|r| (r.decimate, r.y, r.x, r.height, r.width));
    rois
}

/// ROIs around `predictions` in a `width × height` image: each tag's corners grown by
/// `sigma_k · σ` and the margin, whole pixels, clipped, overlapping ones merged. A tag whose
/// grown box lies entirely inside the image is listed in its ROI's `expected`.
pub fn rois_from_predictions(
    predictions: &[Candidate],
    width: u32,
    height: u32,
    config: &RoiConfig,
) -> Vec<Roi> {
    let rois = predictions
        .iter()
        .filter_map(|p| {
            let b = grown_box(p, config);
            let (x, y, w, h) = pixel_box(b, width, height, config)?;
            let inside =
                b.x0 >= 0.0 && b.y0 >= 0.0 && b.x1 <= f64::from(width) && b.y1 <= f64::from(height);
            Some(Roi {
                x,
                y,
                width: w,
                height: h,
                expected: if inside { vec![p.tag_id] } else { Vec::new() },
                decimate: 1,
            })
        })
        .collect();
    merge_rois(rois)
}

/// Strips along the edges through which the image motion `flow` (pixels per frame, content
/// moving by +flow) brings new tags in, each `thickness` plus one frame of motion deep. An
/// edge takes a strip when the motion into the image through it is above a fifth of the
/// motion's size; with no flow known, or a flow under half a pixel per frame (hovering,
/// turning on the spot), every edge does.
pub fn edge_strips(
    width: u32,
    height: u32,
    flow: Option<Vector2<f64>>,
    thickness: f64,
    decimate: u32,
) -> Vec<Roi> {
    // Inflow through left, right, top, bottom.
    let inflow = flow.map(|f| [f.x, -f.x, f.y, -f.y]);
    let speed = flow.map_or(0.0, |f| f.norm());
    let mut out = Vec::new();
    for (edge, &dim) in [width, width, height, height].iter().enumerate() {
        let (take, depth) = match inflow {
            Some(v) if speed >= 0.5 => (v[edge] > 0.2 * speed, thickness + v[edge].max(0.0)),
            _ => (true, thickness + speed),
        };
        if !take {
            continue;
        }
        // A pixel count, saturating, then clamped to the image side: nothing is lost.
        #[allow(clippy::cast_possible_truncation)]
        let d = (depth.ceil().max(1.0) as u32).min(dim);
        // Right and bottom strips start on the tile grid too (module doc).
        let grid = STRIP_ALIGN_PX * decimate.max(1);
        let start = |dim: u32| ((dim - d) / grid) * grid;
        let roi = match edge {
            0 => (0, 0, d, height),
            1 => (start(width), 0, width - start(width), height),
            2 => (0, 0, width, d),
            _ => (0, start(height), width, height - start(height)),
        };
        out.push(Roi {
            x: roi.0,
            y: roi.1,
            width: roi.2,
            height: roi.3,
            expected: Vec::new(),
            decimate,
        });
    }
    out
}

/// The threshold tile of the apriltag library, pixels of the decimated image.
const STRIP_ALIGN_PX: u32 = 4;

/// `image[x.., y..]` of `roi`'s size, as its own image (stride = width).
fn crop(image: &GrayImage, roi: &Roi) -> Result<GrayImage> {
    let (x0, w) = (roi.x as usize, roi.width as usize);
    let mut data = Vec::with_capacity(w * roi.height as usize);
    for y in roi.y..roi.y + roi.height {
        let row = image.row(y).ok_or(FrontendError::EmptyImage {
            width: roi.width,
            height: roi.height,
        })?;
        data.extend_from_slice(row.get(x0..x0 + w).ok_or(FrontendError::EmptyImage {
            width: roi.width,
            height: roi.height,
        })?);
    }
    GrayImage::new(roi.width, roi.height, w, data)
}

/// Detects tags in each ROI of `image` (clipped to it), with corners and centres shifted back
/// to the full image. Regions with `decimate = 1` are searched with `detector`; coarser ones
/// with `coarse` (built for their decimation), and each tag found there is located again at
/// full resolution in a small region around it (kept coarse only if that fails). A tag found
/// in two regions (same id, centres closer than half its shortest side) is kept once: the
/// full-resolution one, else the one with the larger decision margin. Sorted as
/// [`Detector::detect`] sorts.
///
/// # Errors
/// [`FrontendError::Apriltag`] when the library cannot allocate its image buffer,
/// [`FrontendError::InvalidConfig`] when a coarse region comes without a coarse detector of its
/// decimation.
pub fn detect_in_rois(
    detector: &mut Detector,
    mut coarse: Option<&mut Detector>,
    image: &GrayImage,
    rois: &[Roi],
) -> Result<Vec<Detection>> {
    let mut fine = Vec::new();
    let mut rough = Vec::new();
    for roi in rois {
        if roi.decimate <= 1 {
            fine.extend(detect_in(detector, image, roi)?);
            continue;
        }
        let det = match coarse.as_deref_mut() {
            Some(d) if d.config().quad_decimate == roi.decimate as f32 => d,
            _ => {
                return Err(FrontendError::InvalidConfig(format!(
                    "a region at quad_decimate {} needs a detector of that decimation",
                    roi.decimate
                )));
            }
        };
        rough.extend(detect_in(det, image, roi)?);
    }
    let mut fine = dedup(fine);
    let refine = RoiConfig::default();
    for d in dedup(rough) {
        if fine.iter().any(|f| same_tag(f, &d)) {
            continue;
        }
        let around = Candidate {
            key: MapKey(0),
            tag_id: d.id.0,
            predicted: d.corners,
            covariance: nalgebra::SMatrix::zeros(),
        };
        let again = pixel_box(
            grown_box(&around, &refine),
            image.width(),
            image.height(),
            &refine,
        )
        .map(|(x, y, width, height)| Roi {
            x,
            y,
            width,
            height,
            expected: Vec::new(),
            decimate: 1,
        });
        let located = match again {
            Some(r) => detect_in(detector, image, &r)?
                .into_iter()
                .find(|f| same_tag(f, &d)),
            None => None,
        };
        fine.push(located.unwrap_or(d));
    }
    Ok(dedup(fine))
}

/// Detections in one region, shifted back to the full image.
fn detect_in(detector: &mut Detector, image: &GrayImage, roi: &Roi) -> Result<Vec<Detection>> {
    let x1 = (roi.x + roi.width).min(image.width());
    let y1 = (roi.y + roi.height).min(image.height());
    if roi.x >= x1 || roi.y >= y1 {
        return Ok(Vec::new());
    }
    let clipped = Roi {
        width: x1 - roi.x,
        height: y1 - roi.y,
        ..roi.clone()
    };
    let offset = Vector2::new(f64::from(roi.x), f64::from(roi.y));
    let mut found = detector.detect(&crop(image, &clipped)?)?;
    for d in &mut found {
        d.corners = d.corners.map(|c| c + offset);
        d.centre += offset;
    }
    Ok(found)
}

/// Same id, centres closer than half the shorter of the two shortest sides.
fn same_tag(a: &Detection, b: &Detection) -> bool {
    a.id == b.id && (a.centre - b.centre).norm() < 0.5 * a.min_side_px().min(b.min_side_px())
}

/// One detection per (id, place): the one with the larger decision margin (the earlier on a
/// tie), sorted by id, then centre.
fn dedup(mut detections: Vec<Detection>) -> Vec<Detection> {
    detections.sort_by(|a, b| {
        a.id.cmp(&b.id)
            .then(b.decision_margin.total_cmp(&a.decision_margin))
    });
    let mut kept: Vec<Detection> = Vec::with_capacity(detections.len());
    for d in detections {
        if !kept.iter().any(|k| same_tag(k, &d)) {
            kept.push(d);
        }
    }
    kept.sort_by(|a, b| {
        a.id.cmp(&b.id)
            .then(a.centre.x.total_cmp(&b.centre.x))
            .then(a.centre.y.total_cmp(&b.centre.y))
    });
    kept
}

/// Why a frame is searched in full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FullFrameReason {
    /// The first frame, or `full_frame_period` frames since the last full search.
    Period,
    /// No mapped tag is predicted in the image.
    NoPredictions,
    /// The ROIs would cover more than `max_area_fraction` of the image.
    LargeArea,
    /// A tag predicted inside its ROI was not found there (this frame with `retry_missing`,
    /// else the previous one).
    MissedTag,
}

impl FullFrameReason {
    /// The name used in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Period => "period",
            Self::NoPredictions => "no_predictions",
            Self::LargeArea => "large_area",
            Self::MissedTag => "missed_tag",
        }
    }
}

/// What the planner decided for one frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Plan {
    /// Search the whole image.
    FullFrame(FullFrameReason),
    /// Search these regions only.
    Rois(Vec<Roi>),
}

/// Decides per frame between ROI and full-frame search, and remembers what it needs from the
/// frames before: frames since the last full search, whether an expected tag was missed, where
/// each tag was last found (for the image motion that places the edge strips), and which tags
/// a full search did not find though predicted in view (they are not expected in ROIs either,
/// so an undetectable tag does not force full searches).
#[derive(Debug, Clone)]
pub struct RoiPlanner {
    config: RoiConfig,
    since_full: Option<u32>,
    missed: bool,
    last_centres: BTreeMap<u32, Vector2<f64>>,
    unseen_in_full: BTreeSet<u32>,
}

impl RoiPlanner {
    /// A planner whose first frame is searched in full.
    ///
    /// # Errors
    /// [`FrontendError::InvalidConfig`] for an out-of-range value.
    pub fn new(config: RoiConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            since_full: None,
            missed: false,
            last_centres: BTreeMap::new(),
            unseen_in_full: BTreeSet::new(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &RoiConfig {
        &self.config
    }

    /// The plan for a `width × height` frame given the filter's `predictions` of the mapped
    /// tags (all of them, not only those seen: see the crate's caller, `predict_in_view`).
    pub fn plan(&self, predictions: &[Candidate], width: u32, height: u32) -> Plan {
        let due = self
            .since_full
            .is_none_or(|n| n + 1 >= self.config.full_frame_period);
        if due {
            return Plan::FullFrame(FullFrameReason::Period);
        }
        if self.missed {
            return Plan::FullFrame(FullFrameReason::MissedTag);
        }
        let mut rois = rois_from_predictions(predictions, width, height, &self.config);
        if rois.is_empty() {
            return Plan::FullFrame(FullFrameReason::NoPredictions);
        }
        if self.config.edge_strips {
            let sides: Vec<f64> = predictions
                .iter()
                .map(|p| longest_side(&p.predicted))
                .collect();
            let side = median(sides).unwrap_or(0.0);
            let margin = (self.config.margin_side_fraction * side).max(self.config.margin_min_px);
            let thickness = side + margin;
            rois.extend(edge_strips(
                width,
                height,
                self.flow(predictions),
                thickness,
                self.config.strip_decimate,
            ));
            rois = merge_rois(rois);
        }
        let image_area = f64::from(width) * f64::from(height);
        if search_cost(&rois) > self.config.max_area_fraction * image_area {
            return Plan::FullFrame(FullFrameReason::LargeArea);
        }
        for roi in &mut rois {
            roi.expected.retain(|id| !self.unseen_in_full.contains(id));
        }
        Plan::Rois(rois)
    }

    /// The image motion per frame: the median over tags found last frame and predicted now of
    /// (predicted centre − last found centre), per axis.
    fn flow(&self, predictions: &[Candidate]) -> Option<Vector2<f64>> {
        let moves: Vec<Vector2<f64>> = predictions
            .iter()
            .filter_map(|p| {
                let last = self.last_centres.get(&p.tag_id)?;
                Some(centre(&p.predicted) - last)
            })
            .collect();
        Some(Vector2::new(
            median(moves.iter().map(|m| m.x).collect())?,
            median(moves.iter().map(|m| m.y).collect())?,
        ))
    }

    /// Records what the search under `plan` found in a `width × height` frame; returns
    /// whether a tag expected in a ROI was missed (the caller then searches the full frame,
    /// with `retry_missing`, and records that search too).
    pub fn record(
        &mut self,
        plan: &Plan,
        predictions: &[Candidate],
        detections: &[Detection],
        width: u32,
        height: u32,
    ) -> bool {
        let found: BTreeSet<u32> = detections.iter().map(|d| d.id.0).collect();
        self.last_centres = detections.iter().map(|d| (d.id.0, d.centre)).collect();
        match plan {
            Plan::FullFrame(_) => {
                self.since_full = Some(0);
                self.missed = false;
                // Tags predicted well inside the image that a full search did not find.
                self.unseen_in_full =
                    rois_from_predictions(predictions, width, height, &self.config)
                        .iter()
                        .flat_map(|r| r.expected.iter().copied())
                        .filter(|id| !found.contains(id))
                        .collect();
                false
            }
            Plan::Rois(rois) => {
                self.since_full = Some(self.since_full.map_or(0, |n| n + 1));
                let missed = rois
                    .iter()
                    .flat_map(|r| r.expected.iter())
                    .any(|id| !found.contains(id));
                self.missed = missed && !self.config.retry_missing;
                missed
            }
        }
    }
}

/// Pixels the quad search visits: each region's area over its decimation squared.
pub fn search_cost(rois: &[Roi]) -> f64 {
    rois.iter()
        .map(|r| r.area() as f64 / f64::from(r.decimate.max(1).pow(2)))
        .sum()
}

fn centre(corners: &[Vector2<f64>; 4]) -> Vector2<f64> {
    corners.iter().sum::<Vector2<f64>>() / 4.0
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

#[cfg(test)]
mod tests;
