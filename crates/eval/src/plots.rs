//! The report's PNG plots (plotters, bitmap backend). Text uses DejaVu Sans, compiled in
//! (`assets/DejaVuSans.ttf`, licence beside it), so plots look the same on every machine and
//! need no system fonts.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::OnceLock;

use nalgebra::Vector3;
use nekton_dataset::{DatasetDir, ResultsDir};
use plotters::chart::MeshStyle;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::EvalError;
use crate::consistency::POSE_FRAME_BOUNDS_95;
use crate::data_association::DaErrorKind;
use crate::metrics::Metrics;

/// One written plot, for report.md.
#[derive(Debug, Clone)]
pub(crate) struct Plot {
    /// File name inside the report directory.
    pub file: String,
    /// Heading.
    pub title: String,
    /// What it shows and how to read it.
    pub caption: String,
}

const FONT: &str = "sans-serif";
const DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Line colours, in order (colour-blind-friendly "tableau" set).
const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
const GREY: RGBColor = RGBColor(120, 120, 120);

fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("the compiled-in DejaVu Sans font does not parse".into())
    }
}

fn pe<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// A file-name-safe version of a label.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Writes every plot into `dir` and describes them.
pub(crate) fn write_plots(
    runs: &[(String, Metrics)],
    dataset: &DatasetDir,
    results: &[ResultsDir],
    dir: &Path,
) -> Result<Vec<Plot>, EvalError> {
    let fail = |file: &str, message: String| EvalError::Report {
        path: dir.join(file),
        message: format!("cannot draw: {message}"),
    };
    register_font().map_err(|m| fail("*.png", m))?;
    let truth_tags: Vec<(nekton_dataset::LandmarkId, Vector3<f64>)> =
        crate::evaluate::true_landmark_positions(dataset)?;
    // Each robot's true path and the tags it saw whole, read once for the team and own plots.
    let mut truths = Vec::new();
    let mut seen_by = Vec::new();
    for robot in dataset.robots() {
        truths.push(true_path(dataset, robot)?);
        seen_by.push(seen_whole(dataset, robot)?);
    }
    let mut plots = Vec::new();
    if dataset.robots().len() > 1 {
        let seen: BTreeSet<_> = seen_by.iter().flatten().copied().collect();
        let seen_tags = tags_xy(&truth_tags, &seen);
        team_maps(runs, dataset, results, &truths, &seen_tags, dir, &mut plots)?;
    }
    for ((robot, truth), seen) in dataset.robots().iter().zip(&truths).zip(&seen_by) {
        let seen_tags = tags_xy(&truth_tags, seen);
        for ((label, m), res) in runs.iter().zip(results) {
            let Some(rm) = m.robots.get(robot) else {
                continue;
            };
            // The known start, not the SE(3) fit: a fit to a nearly straight path leaves the roll
            // about it free, which would swing the landmarks (metres below the path) sideways.
            let to_world = rm.world_from_map.to_pose();
            let how = "known start";
            let estimate: Vec<(f64, f64)> = res
                .read_trajectory(robot)?
                .iter()
                .map(|r| {
                    let p = to_world.transform_point(&r.world_from_body.translation.vector);
                    (p.x, p.y)
                })
                .collect();
            let landmarks: Vec<(f64, f64)> = res
                .read_map_landmarks()?
                .iter()
                .filter(|l| &l.landmark_key.robot == robot)
                .map(|l| {
                    let p = to_world.transform_point(&l.world_from_tag.translation.vector);
                    (p.x, p.y)
                })
                .collect();
            let file = format!("trajectory_{}_{}.png", slug(label), slug(robot));
            let title = format!("{robot}, {label}: paths and tags seen from above");
            top_down(
                &dir.join(&file),
                &title,
                &TopDown {
                    layers: vec![Layer {
                        robot,
                        truth,
                        estimate,
                        landmarks,
                    }],
                    seen_tags: &seen_tags,
                    how,
                },
            )
            .map_err(|e| fail(&file, e))?;
            plots.push(Plot {
                file,
                title,
                caption: "Top-down view in world coordinates (x east, y north, metres; equal scale). Black: the \
                          true path, starting at the green dot; blue: the estimated path, placed in the world by the \
                          robot's true start pose (no fitting: this is where the robot believed it was). Black \
                          circles: true tags this robot saw; blue crosses: the landmarks it created, placed the same \
                          way. A blue cross on a black circle is a well-placed landmark; a cross far from every \
                          circle is a spurious or misplaced one."
                    .into(),
            });
        }

        let file = format!("ate_{}.png", slug(robot));
        let title = format!("{robot}: position error over time");
        if ate_over_time(&dir.join(&file), &title, robot, runs).map_err(|e| fail(&file, e))? {
            plots.push(Plot {
                file,
                title,
                caption: "Distance between the estimated and the true position at every camera frame, in metres. \
                          Solid: with the start pose known (no alignment, what the robot itself would believe); \
                          dashed: after the best SE(3) fit of the whole path (drift shape only). Growing solid \
                          lines are drift; the legend gives each RMSE."
                    .into(),
            });
        }

        let file = format!("nees_{}.png", slug(robot));
        let title = format!("{robot}: pose consistency (NEES) over time");
        if nees_over_time(&dir.join(&file), &title, robot, runs).map_err(|e| fail(&file, e))? {
            let (dof, [b0, b1]) = pose_nees_dof(robot, runs);
            let what = if dof == 6 {
                "the 6-DOF pose".to_owned()
            } else {
                format!("the planar pose (x, y, yaw: {dof} DOF)")
            };
            plots.push(Plot {
                file,
                title,
                caption: format!(
                    "Normalised estimation error squared of {what} at every frame (log scale): the \
                     squared error weighted by the inverse of the covariance the filter reported. A consistent \
                     filter stays mostly inside the grey band (95% per-frame χ² bounds, {b0:.2} to {b1:.2}) \
                     around {dof}; values far above mean the filter is overconfident (its covariance is too small). \
                     The legend gives the mean (ANEES) and the share of frames inside the band.",
                ),
            });
        }

        let file = format!("da_errors_{}.png", slug(robot));
        let title = format!("{robot}: data-association errors over time");
        if da_over_time(&dir.join(&file), &title, robot, runs).map_err(|e| fail(&file, e))? {
            plots.push(Plot {
                file,
                title,
                caption: "Association errors counted up over the run (a step up is one detection). Wrong: a \
                          detection given the key of another tag (or a false detection accepted); false new: a new \
                          landmark for a tag the robot already had; missed re-observation: a detection of a known \
                          tag rejected. A flat line at 0 is a perfect run."
                    .into(),
            });
        }
    }
    let file = "bytes.png".to_string();
    let title = "Communication: bytes sent over time".to_string();
    if bytes_over_time(&dir.join(&file), &title, runs).map_err(|e| fail(&file, e))? {
        plots.push(Plot {
            file,
            title,
            caption: "Bytes each robot has sent so far (all message kinds, delivered or not), from comm.jsonl. The \
                      slope is the data rate; compare it with the acoustic link's bandwidth."
                .into(),
        });
    }
    Ok(plots)
}

/// One robot's layer of a top-down plot, world x/y.
struct Layer<'a> {
    robot: &'a str,
    truth: &'a [(f64, f64)],
    estimate: Vec<(f64, f64)>,
    landmarks: Vec<(f64, f64)>,
}

/// A robot's true path, world x/y.
fn true_path(dataset: &DatasetDir, robot: &str) -> Result<Vec<(f64, f64)>, EvalError> {
    Ok(dataset
        .read_groundtruth_tum(robot)?
        .iter()
        .map(|r| {
            (
                r.world_from_body.translation.x,
                r.world_from_body.translation.y,
            )
        })
        .collect())
}

/// The tags a robot saw whole in some frame (the ones it could map); a recorded robot's, the
/// landmarks it read.
fn seen_whole(
    dataset: &DatasetDir,
    robot: &str,
) -> Result<BTreeSet<nekton_dataset::LandmarkId>, EvalError> {
    if dataset.is_recorded() {
        return Ok(dataset
            .read_range_bearing(robot)?
            .into_iter()
            .filter_map(|r| match r.subject {
                nekton_dataset::Subject::Landmark(id) => Some(id),
                nekton_dataset::Subject::Robot(_) => None,
            })
            .collect());
    }
    Ok(dataset
        .read_visible_labels(robot)?
        .iter()
        .filter(|l| l.is_whole_in_image())
        .map(|l| l.landmark)
        .collect())
}

/// World x/y of the true tags in `seen`.
fn tags_xy(
    truth_tags: &[(nekton_dataset::LandmarkId, Vector3<f64>)],
    seen: &BTreeSet<nekton_dataset::LandmarkId>,
) -> Vec<(f64, f64)> {
    truth_tags
        .iter()
        .filter(|(id, _)| seen.contains(id))
        .map(|(_, p)| (p.x, p.y))
        .collect()
}

/// The first plots of a multi-robot report: per run, every robot's path and landmarks from
/// map/landmarks.csv (the merged map) over the truth, each placed by its robot's known start
/// (robots that merged share their team's frame, so this is the team map as one robot holds it).
fn team_maps(
    runs: &[(String, Metrics)],
    dataset: &DatasetDir,
    results: &[ResultsDir],
    truths: &[Vec<(f64, f64)>],
    seen_tags: &[(f64, f64)],
    dir: &Path,
    plots: &mut Vec<Plot>,
) -> Result<(), EvalError> {
    for ((label, m), res) in runs.iter().zip(results) {
        let map = res.read_map_landmarks()?;
        let mut layers = Vec::new();
        for (robot, truth) in dataset.robots().iter().zip(truths) {
            let Some(rm) = m.robots.get(robot) else {
                continue;
            };
            let to_world = rm.world_from_map.to_pose();
            let xy = |p: &Vector3<f64>| {
                let w = to_world.transform_point(p);
                (w.x, w.y)
            };
            layers.push(Layer {
                robot,
                truth,
                estimate: res
                    .read_trajectory(robot)?
                    .iter()
                    .map(|r| xy(&r.world_from_body.translation.vector))
                    .collect(),
                landmarks: map
                    .iter()
                    .filter(|l| &l.landmark_key.robot == robot)
                    .map(|l| xy(&l.world_from_tag.translation.vector))
                    .collect(),
            });
        }
        let file = format!("team_map_{}.png", slug(label));
        let title = format!("{label}: team map and paths from above");
        top_down(
            &dir.join(&file),
            &title,
            &TopDown {
                layers,
                seen_tags,
                how: "known start",
            },
        )
        .map_err(|e| EvalError::Report {
            path: dir.join(&file),
            message: format!("cannot draw: {e}"),
        })?;
        plots.push(Plot {
            file,
            title,
            caption: "The merged map (map/landmarks.csv) and every robot's path, top-down in world \
                      coordinates (x east, y north, metres; equal scale). Black: true paths from the green \
                      starts, and circles for the true tags any robot saw whole; colours: each robot's \
                      estimated path and the landmarks it created (a landmark merged from another robot \
                      keeps its creator's colour), placed by the first robot of its team's true start pose (no \
                      fitting). Robots that merged share one frame, so a team whose crosses sit on the \
                      circles has a consistent joint map; a robot that never merged is placed by its own start."
                .into(),
        });
    }
    Ok(())
}

struct TopDown<'a> {
    layers: Vec<Layer<'a>>,
    seen_tags: &'a [(f64, f64)],
    how: &'a str,
}

/// A robot's colour in top-down plots: the palette without green, which marks starts.
fn robot_colour(i: usize) -> RGBColor {
    colour(if i >= 2 { i + 1 } else { i })
}

const W: u32 = 1000;
const H: u32 = 650;

fn root(path: &Path, size: (u32, u32)) -> Result<DrawingArea<BitMapBackend<'_>, Shift>, String> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(pe)?;
    Ok(root)
}

/// The charts' common frame: title, margins and label areas (`y_label_area` pixels for the
/// y tick labels).
fn chart_builder<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
    y_label_area: u32,
) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(title, (FONT, 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(y_label_area);
    builder
}

/// The charts' common grid and axis style, with the axes' descriptions.
fn styled_mesh<'m, 'a, 'b, X, Y, DB>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
    x_desc: &str,
    y_desc: &str,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB>
where
    X: Ranged<ValueType: std::fmt::Debug>,
    Y: Ranged<ValueType: std::fmt::Debug>,
    DB: DrawingBackend,
{
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(RGBColor(235, 235, 235))
}

/// The charts' common legend: the series labels in the upper left, on a translucent white box.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), String> {
    draw_legend_at(chart, SeriesLabelPosition::UpperLeft)
}

/// [`draw_legend`] at `position`.
fn draw_legend_at<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .draw()
        .map_err(pe)
}

fn legend_line(c: RGBColor, dashed: bool) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| {
        if dashed {
            PathElement::new(vec![(x, y), (x + 8, y)], c.stroke_width(3))
        } else {
            PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
        }
    }
}

fn top_down(path: &Path, title: &str, d: &TopDown<'_>) -> Result<(), String> {
    let size = (900, 900);
    let all: Vec<&(f64, f64)> = d
        .layers
        .iter()
        .flat_map(|l| l.truth.iter().chain(&l.estimate).chain(&l.landmarks))
        .chain(d.seen_tags)
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = all.iter().fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, e), p| (a.min(p.0), b.max(p.0), c.min(p.1), e.max(p.1)),
    );
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    // Equal scale on both axes: the plotting area is about 790 × 730 px (after caption, labels
    // and margins), so widen the shorter span to that aspect ratio.
    let (area_w, area_h) = (790.0, 730.0);
    let pad = 1.0;
    let (mut sx, mut sy) = (x1 - x0 + 2.0 * pad, y1 - y0 + 2.0 * pad);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    if sx / sy < area_w / area_h {
        sx = sy * area_w / area_h;
    } else {
        sy = sx * area_h / area_w;
    }
    let root = root(path, size)?;
    let mut chart = chart_builder(&root, title, 60)
        .build_cartesian_2d(cx - 0.5 * sx..cx + 0.5 * sx, cy - 0.5 * sy..cy + 0.5 * sy)
        .map_err(pe)?;
    styled_mesh(&mut chart.configure_mesh(), "x (east) [m]", "y (north) [m]")
        .draw()
        .map_err(pe)?;
    chart
        .draw_series(
            d.seen_tags
                .iter()
                .map(|&p| Circle::new(p, 6, BLACK.stroke_width(1))),
        )
        .map_err(pe)?
        .label("true tags seen")
        .legend(|(x, y)| Circle::new((x + 10, y), 6, BLACK.stroke_width(1)));
    let team = d.layers.len() > 1;
    for (i, l) in d.layers.iter().enumerate() {
        let c = robot_colour(i);
        chart
            .draw_series(
                l.landmarks
                    .iter()
                    .map(|&p| Cross::new(p, 5, c.stroke_width(2))),
            )
            .map_err(pe)?
            .label(if team {
                format!("{}'s landmarks", l.robot)
            } else {
                format!("estimated tags ({})", d.how)
            })
            .legend(move |(x, y)| Cross::new((x + 10, y), 5, c.stroke_width(2)));
    }
    for (i, l) in d.layers.iter().enumerate() {
        let series = chart
            .draw_series(LineSeries::new(
                l.truth.iter().copied(),
                BLACK.stroke_width(2),
            ))
            .map_err(pe)?;
        if i == 0 {
            series
                .label(if team { "true paths" } else { "true path" })
                .legend(legend_line(BLACK, false));
        }
    }
    for (i, l) in d.layers.iter().enumerate() {
        let c = robot_colour(i);
        chart
            .draw_series(LineSeries::new(
                l.estimate.iter().copied(),
                c.stroke_width(2),
            ))
            .map_err(pe)?
            .label(if team {
                format!("{} estimated path", l.robot)
            } else {
                format!("estimated path ({})", d.how)
            })
            .legend(legend_line(c, false));
    }
    let green = colour(2);
    chart
        .draw_series(
            d.layers
                .iter()
                .filter_map(|l| l.truth.first().map(|&p| Circle::new(p, 7, green.filled()))),
        )
        .map_err(pe)?
        .label("start")
        .legend(move |(x, y)| Circle::new((x + 10, y), 7, green.filled()));
    draw_legend(&mut chart)?;
    root.present().map_err(pe)
}

/// `[lo, hi]` of the values, with a floor at 0 and some headroom; (0, 1) for nothing.
fn value_range<'a>(values: impl Iterator<Item = &'a f64>) -> (f64, f64) {
    let max = values.copied().fold(0.0f64, f64::max);
    (0.0, if max > 0.0 { max * 1.1 } else { 1.0 })
}

fn time_range<'a>(values: impl Iterator<Item = &'a f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| {
        (a.min(t), b.max(t))
    });
    if lo.is_finite() && hi > lo {
        (lo, hi)
    } else if lo.is_finite() {
        (lo - 0.5, lo + 0.5)
    } else {
        (0.0, 1.0)
    }
}

fn ate_over_time(
    path: &Path,
    title: &str,
    robot: &str,
    runs: &[(String, Metrics)],
) -> Result<bool, String> {
    let series: Vec<(usize, &str, &Metrics)> = runs
        .iter()
        .enumerate()
        .filter(|(_, (_, m))| m.series.contains_key(robot))
        .map(|(i, (l, m))| (i, l.as_str(), m))
        .collect();
    if series.is_empty() {
        return Ok(false);
    }
    let ts = series
        .iter()
        .flat_map(|(_, _, m)| m.series[robot].t_s.iter());
    let (t0, t1) = time_range(ts);
    let (_, ymax) = value_range(series.iter().flat_map(|(_, _, m)| {
        let s = &m.series[robot];
        s.ate_known_start_m.iter().chain(&s.ate_se3_m)
    }));
    let root = root(path, (W, H))?;
    let mut chart = chart_builder(&root, title, 70)
        .build_cartesian_2d(t0..t1, 0.0..ymax)
        .map_err(pe)?;
    styled_mesh(
        &mut chart.configure_mesh(),
        "time [s]",
        "position error [m]",
    )
    .draw()
    .map_err(pe)?;
    for (i, label, m) in &series {
        let s = &m.series[robot];
        let r = &m.robots[robot];
        let c = colour(*i);
        chart
            .draw_series(LineSeries::new(
                s.t_s
                    .iter()
                    .copied()
                    .zip(s.ate_known_start_m.iter().copied()),
                c.stroke_width(2),
            ))
            .map_err(pe)?
            .label(format!(
                "{label}: known start (RMSE {:.3} m)",
                r.ate_known_start.rmse
            ))
            .legend(legend_line(c, false));
        if let Some(a) = &r.ate_se3 {
            chart
                .draw_series(DashedLineSeries::new(
                    s.t_s.iter().copied().zip(s.ate_se3_m.iter().copied()),
                    8,
                    5,
                    c.stroke_width(2),
                ))
                .map_err(pe)?
                .label(format!(
                    "{label}: SE(3)-aligned (RMSE {:.3} m)",
                    a.stats.rmse
                ))
                .legend(legend_line(c, true));
        }
    }
    draw_legend(&mut chart)?;
    root.present().map_err(pe)?;
    Ok(true)
}

/// The degrees of freedom of `robot`'s pose NEES and their per-frame 95 % bounds, as its
/// metrics state them (6 for a pose in 3-D, 3 for a planar one), 6 when no run has them.
fn pose_nees_dof(robot: &str, runs: &[(String, Metrics)]) -> (usize, [f64; 2]) {
    runs.iter()
        .find_map(|(_, m)| m.robots.get(robot)?.pose_nees.as_ref())
        .map_or((6, POSE_FRAME_BOUNDS_95), |n| (n.dof, n.single_bounds_95))
}

fn nees_over_time(
    path: &Path,
    title: &str,
    robot: &str,
    runs: &[(String, Metrics)],
) -> Result<bool, String> {
    let series: Vec<(usize, &str, &Metrics)> = runs
        .iter()
        .enumerate()
        .filter(|(_, (_, m))| m.series.get(robot).is_some_and(|s| !s.nees.is_empty()))
        .map(|(i, (l, m))| (i, l.as_str(), m))
        .collect();
    if series.is_empty() {
        return Ok(false);
    }
    let (t0, t1) = time_range(
        series
            .iter()
            .flat_map(|(_, _, m)| m.series[robot].nees_t_s.iter()),
    );
    let values = || {
        series
            .iter()
            .flat_map(|(_, _, m)| m.series[robot].nees.iter().copied())
    };
    let lo = values()
        .filter(|v| *v > 0.0)
        .fold(0.5f64, f64::min)
        .max(1e-3)
        * 0.8;
    let hi = values().fold(50.0f64, f64::max) * 1.5;
    let root = root(path, (W, H))?;
    let mut chart = chart_builder(&root, title, 70)
        .build_cartesian_2d(t0..t1, (lo..hi).log_scale())
        .map_err(pe)?;
    styled_mesh(&mut chart.configure_mesh(), "time [s]", "NEES (log scale)")
        .y_labels(10)
        .y_label_formatter(&|v| format!("{v}"))
        .draw()
        .map_err(pe)?;
    let (dof, [b0, b1]) = pose_nees_dof(robot, runs);
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(t0, b0), (t1, b1)],
            RGBColor(200, 200, 200).mix(0.35).filled(),
        )))
        .map_err(pe)?
        .label(format!(
            "95% per-frame bounds ({b0:.2} to {b1:.2}, χ², {dof} DOF)"
        ))
        .legend(|(x, y)| {
            Rectangle::new(
                [(x, y - 6), (x + 20, y + 6)],
                RGBColor(200, 200, 200).filled(),
            )
        });
    chart
        .draw_series(DashedLineSeries::new(
            [(t0, dof as f64), (t1, dof as f64)],
            8,
            5,
            GREY.stroke_width(2),
        ))
        .map_err(pe)?
        .label(format!("expected mean ({dof})"))
        .legend(legend_line(GREY, true));
    for (i, label, m) in &series {
        let s = &m.series[robot];
        let c = colour(*i);
        let summary = m.robots[robot].pose_nees.as_ref();
        let text = summary.map_or_else(String::new, |n| {
            format!(
                " (ANEES {:.2}, {:.0}% in bounds)",
                n.anees,
                100.0 * n.fraction_in_single_bounds
            )
        });
        chart
            .draw_series(LineSeries::new(
                s.nees_t_s
                    .iter()
                    .copied()
                    .zip(s.nees.iter().map(|v| v.max(lo))),
                c.stroke_width(2),
            ))
            .map_err(pe)?
            .label(format!("{label}{text}"))
            .legend(legend_line(c, false));
    }
    draw_legend(&mut chart)?;
    root.present().map_err(pe)?;
    Ok(true)
}

/// A legend text, a colour and the points of one line.
type Line = (String, RGBColor, Vec<(f64, f64)>);

/// A cumulative count as a step line from `t0` to `t1`.
fn steps(times: &[f64], t0: f64, t1: f64) -> Vec<(f64, f64)> {
    let mut out = vec![(t0, 0.0)];
    for (k, &t) in times.iter().enumerate() {
        out.push((t, k as f64));
        out.push((t, (k + 1) as f64));
    }
    out.push((
        t1.max(times.last().copied().unwrap_or(t1)),
        times.len() as f64,
    ));
    out
}

fn da_over_time(
    path: &Path,
    title: &str,
    robot: &str,
    runs: &[(String, Metrics)],
) -> Result<bool, String> {
    let series: Vec<(usize, &str, &Metrics)> = runs
        .iter()
        .enumerate()
        .filter(|(_, (_, m))| {
            m.robots
                .get(robot)
                .is_some_and(|r| !r.data_association.is_empty())
        })
        .map(|(i, (l, m))| (i, l.as_str(), m))
        .collect();
    if series.is_empty() {
        return Ok(false);
    }
    let (t0, t1) = time_range(
        series
            .iter()
            .flat_map(|(_, _, m)| m.series[robot].t_s.iter()),
    );
    // Lines: per kind for one run; the total per run when comparing runs.
    let kinds = [
        (DaErrorKind::Wrong, "wrong association"),
        (DaErrorKind::FalseNew, "false new landmark"),
        (DaErrorKind::MissedReobservation, "missed re-observation"),
    ];
    let mut lines: Vec<Line> = Vec::new();
    for (i, label, m) in &series {
        let events = &m.series[robot].da_errors;
        let f1: Vec<String> = m.robots[robot]
            .data_association
            .iter()
            .map(|(method, d)| {
                format!(
                    "F1 {} (method {method})",
                    d.f1.map_or_else(|| "–".into(), |f| format!("{f:.3}"))
                )
            })
            .collect();
        if series.len() == 1 {
            for (k, (kind, name)) in kinds.iter().enumerate() {
                let times: Vec<f64> = events
                    .iter()
                    .filter(|e| e.kind == *kind)
                    .map(|e| e.t_s)
                    .collect();
                lines.push((
                    format!("{name} ({})", times.len()),
                    colour(k + 3),
                    steps(&times, t0, t1),
                ));
            }
            let total: Vec<f64> = events.iter().map(|e| e.t_s).collect();
            lines.push((
                format!("all errors ({}); {label}: {}", total.len(), f1.join(", ")),
                BLACK,
                steps(&total, t0, t1),
            ));
        } else {
            let total: Vec<f64> = events.iter().map(|e| e.t_s).collect();
            lines.push((
                format!("{label}: {} errors; {}", total.len(), f1.join(", ")),
                colour(*i),
                steps(&total, t0, t1),
            ));
        }
    }
    let ymax = lines
        .iter()
        .flat_map(|(_, _, p)| p.iter().map(|q| q.1))
        .fold(0.0f64, f64::max);
    // Room above the highest line for the legend.
    let ymax = (ymax * 1.4).max(4.0);
    let root = root(path, (W, H))?;
    let mut chart = chart_builder(&root, title, 70)
        .build_cartesian_2d(t0..t1, 0.0..ymax)
        .map_err(pe)?;
    styled_mesh(
        &mut chart.configure_mesh(),
        "time [s]",
        "errors so far [count]",
    )
    .y_label_formatter(&|v| format!("{v:.0}"))
    .draw()
    .map_err(pe)?;
    for (name, c, points) in lines {
        chart
            .draw_series(LineSeries::new(points, c.stroke_width(2)))
            .map_err(pe)?
            .label(name)
            .legend(legend_line(c, false));
    }
    draw_legend(&mut chart)?;
    root.present().map_err(pe)?;
    Ok(true)
}

fn bytes_over_time(path: &Path, title: &str, runs: &[(String, Metrics)]) -> Result<bool, String> {
    let mut lines: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut t_all: Vec<f64> = Vec::new();
    for (label, m) in runs {
        for (robot, s) in &m.series {
            t_all.extend(s.t_s.first().copied());
            t_all.extend(s.t_s.last().copied());
            if s.comm_t_s.is_empty() {
                continue;
            }
            let mut points = vec![(s.comm_t_s[0], 0.0)];
            let mut prev = 0.0;
            for (&t, &b) in s.comm_t_s.iter().zip(&s.comm_cumulative_bytes) {
                points.push((t, prev));
                points.push((t, b as f64));
                prev = b as f64;
            }
            let name = if runs.len() == 1 {
                format!("{robot} ({} B)", prev)
            } else {
                format!("{label}: {robot} ({} B)", prev)
            };
            lines.push((name, points));
        }
    }
    if lines.is_empty() {
        return Ok(false);
    }
    t_all.extend(lines.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)));
    let (t0, t1) = time_range(t_all.iter());
    for (_, p) in &mut lines {
        if let Some(&(_, last)) = p.last() {
            p.push((t1, last));
        }
    }
    let ymax = lines
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.1))
        .fold(0.0f64, f64::max)
        * 1.3;
    let root = root(path, (W, H))?;
    let mut chart = chart_builder(&root, title, 80)
        .build_cartesian_2d(t0..t1, 0.0..ymax.max(1.0))
        .map_err(pe)?;
    styled_mesh(
        &mut chart.configure_mesh(),
        "time [s]",
        "bytes sent so far [B]",
    )
    .y_label_formatter(&|v| format!("{v:.0}"))
    .draw()
    .map_err(pe)?;
    let n = lines.len();
    for (i, (name, points)) in lines.into_iter().enumerate() {
        let c = colour(i);
        // Earlier lines wider, so that lines on top of each other stay visible.
        let rank = u32::try_from(n - 1 - i).map_err(|_| format!("{n} lines: too many to draw"))?;
        let width = 2 + 2 * rank;
        chart
            .draw_series(LineSeries::new(points, c.stroke_width(width)))
            .map_err(pe)?
            .label(name)
            .legend(legend_line(c, false));
    }
    draw_legend(&mut chart)?;
    root.present().map_err(pe)?;
    Ok(true)
}

/// A heat map of values in [0, 1] over a grid (columns `xs`, rows `ys`), with a contour line
/// through each row's crossing of a level ([`heat_map`]).
#[derive(Debug, Clone, Copy)]
pub struct HeatMap<'a> {
    /// Title.
    pub title: &'a str,
    /// What the columns are.
    pub x_label: &'a str,
    /// Column values, ascending (drawn evenly spaced).
    pub xs: &'a [f64],
    /// What the rows are.
    pub y_label: &'a str,
    /// Row names, top to bottom.
    pub ys: &'a [String],
    /// `values[row][column]`; `None` is drawn grey.
    pub values: &'a [Vec<Option<f64>>],
    /// Per row, the x (in `xs`' units, between them linearly) where the level is crossed;
    /// `None`: not reached in that row.
    pub contour: &'a [Option<f64>],
    /// The contour's legend.
    pub contour_label: &'a str,
}

/// Colour of `v` in [0, 1]: dark purple through teal to yellow (viridis's anchors).
fn viridis(v: f64) -> RGBColor {
    const ANCHORS: [(f64, [f64; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let v = v.clamp(0.0, 1.0);
    let k = ANCHORS.iter().position(|a| a.0 >= v).unwrap_or(4).max(1);
    let ((a, ca), (b, cb)) = (ANCHORS[k - 1], ANCHORS[k]);
    let t = (v - a) / (b - a);
    // Channel values in [0, 255]: rounding to a byte is the intent.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let c = |i: usize| (ca[i] + t * (cb[i] - ca[i])).round() as u8;
    RGBColor(c(0), c(1), c(2))
}

/// Draws `h` into the PNG at `path`: one cell per value with the value written in it, and the
/// contour as a white line through the rows' crossings (at column positions interpolated
/// between the `xs`).
pub fn heat_map(path: &Path, h: &HeatMap<'_>) -> Result<(), EvalError> {
    let fail = |message: String| EvalError::Report {
        path: path.to_path_buf(),
        message: format!("cannot draw: {message}"),
    };
    register_font().map_err(fail)?;
    draw_heat_map(path, h).map_err(fail)
}

fn draw_heat_map(path: &Path, h: &HeatMap<'_>) -> Result<(), String> {
    let (nx, ny) = (h.xs.len(), h.ys.len());
    let side = |n: usize| u32::try_from(n.max(1)).unwrap_or(u32::MAX / 256);
    let root = root(path, (160 + 110 * side(nx), 150 + 70 * side(ny)))?;
    let xs = h.xs.to_vec();
    let ys = h.ys.to_vec();
    let mut chart = chart_builder(&root, h.title, 70)
        .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)
        .map_err(pe)?;
    let x_name = move |v: &f64| {
        let k = v.floor();
        // A column index of a small grid: the cast is exact.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let i = k as usize;
        if (v - k - 0.5).abs() < 1e-6 && i < xs.len() {
            format!("{}", xs[i])
        } else {
            String::new()
        }
    };
    let y_name = move |v: &f64| {
        let k = v.floor();
        // A row index of a small grid, counted from the top: the cast is exact.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let i = ys.len().saturating_sub(1 + k as usize);
        if (v - k - 0.5).abs() < 1e-6 && i < ys.len() {
            ys[i].clone()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(2 * nx + 1)
        .y_labels(2 * ny + 1)
        .x_label_formatter(&x_name)
        .y_label_formatter(&y_name)
        .x_desc(h.x_label)
        .y_desc(h.y_label)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(pe)?;
    for (row, values) in h.values.iter().enumerate() {
        let y = (ny - 1 - row) as f64;
        for (col, v) in values.iter().enumerate() {
            let x = col as f64;
            let fill = v.map_or(RGBColor(200, 200, 200), viridis);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x, y), (x + 1.0, y + 1.0)],
                    fill.filled(),
                )))
                .map_err(pe)?;
            let text = v.map_or_else(|| "-".to_owned(), |v| format!("{v:.2}"));
            let ink = if v.is_some_and(|v| v > 0.6) {
                BLACK
            } else {
                WHITE
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    text,
                    (x + 0.33, y + 0.62),
                    (FONT, 18).into_font().color(&ink),
                )))
                .map_err(pe)?;
        }
    }
    // Column position of an x value: linear between the columns' centres.
    let column = |a: f64| -> f64 {
        let k = h.xs.iter().rposition(|&x| x <= a).unwrap_or(0);
        match (h.xs.get(k), h.xs.get(k + 1)) {
            (Some(&x0), Some(&x1)) if x1 > x0 => k as f64 + 0.5 + (a - x0) / (x1 - x0),
            _ => k as f64 + 0.5,
        }
    };
    let points: Vec<(f64, f64)> = h
        .contour
        .iter()
        .enumerate()
        .filter_map(|(row, a)| a.map(|a| (column(a), (ny - 1 - row) as f64 + 0.5)))
        .collect();
    chart
        .draw_series(std::iter::once(PathElement::new(
            points.clone(),
            WHITE.stroke_width(4),
        )))
        .map_err(pe)?
        .label(h.contour_label)
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(4)));
    chart
        .draw_series(points.iter().map(|&p| Circle::new(p, 5, WHITE.filled())))
        .map_err(pe)?;
    draw_legend_at(&mut chart, SeriesLabelPosition::LowerRight)?;
    root.present().map_err(pe)
}
