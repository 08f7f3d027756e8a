//! `nekton envelope`: where the front-end sees the tags. For every cell of a grid over what a
//! survey planner chooses (altitude, tag size, water type, speed with exposure, marine-snow
//! density) it renders a short straight pass over a tag field made from the base scenario,
//! runs the AprilTag front-end on it and scores it against the exact labels
//! ([`crate::score`]): recall, false detections, corner error, pixels on the tag and the
//! tag-pose uncertainty the corner error implies. Cells run in parallel on the rayon pool;
//! every cell uses the base scenario's seed, so neighbouring cells differ only by their
//! parameters.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use nekton_dataset::DatasetDir;
use nekton_scenario::schema::{MarineSnow, MotionBlur};
use nekton_scenario::{Jerlov, Layout, PathKind, Robot, Scenario, Water};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::bad_input;
use crate::observer::{Observer, Quiet};
use crate::options::{FrontendKind, RunOptions, Setting, check_cleaning};
use crate::score::{DetectionScore, DetectionTally};

/// Frame rate of a cell's pass, Hz: frames a second apart see different tags.
const CELL_RATE_HZ: f64 = 1.0;
/// Poses a cell's motion blur samples its exposure at.
const CELL_BLUR_SAMPLES: u32 = 7;
/// Recall a survey needs: the contour the plots draw.
pub const RECALL_GOAL: f64 = 0.95;

/// The grid (`--grid FILE`, TOML; every key optional, each a list of values to sweep).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Grid {
    /// Altitudes above the seabed, metres. Default `[1.5, 2.5, 3.5, 5.0]`.
    pub altitude_m: Vec<f64>,
    /// Sides of the tags' black square, metres. Default `[0.15, 0.25]`.
    pub tag_size_m: Vec<f64>,
    /// Jerlov water types. Default `["IB", "1C", "3C", "5C", "7C"]`.
    pub jerlov: Vec<Jerlov>,
    /// Vehicle speeds, m/s. Default `[0.5]`.
    pub speed_mps: Vec<f64>,
    /// Exposure times, milliseconds; 0 = an instantaneous exposure (no motion blur). Default
    /// `[0.0]`.
    pub exposure_ms: Vec<f64>,
    /// Marine-snow densities, particles per litre (0 = none). Default `[0.0]`.
    pub marine_snow_per_litre: Vec<f64>,
    /// Frames per cell, one a second along the pass, in [1, 600]. Default `10`.
    pub frames: u32,
    /// The front-end's `--despeckle-px` (0 = off, as `nekton run`'s default), in 0..=4.
    pub despeckle_px: u32,
    /// The front-end's `--flatten-px` (0 = off), in 0..=16.
    pub flatten_px: u32,
}

impl Default for Grid {
    fn default() -> Self {
        Self {
            altitude_m: vec![1.5, 2.5, 3.5, 5.0],
            tag_size_m: vec![0.15, 0.25],
            jerlov: vec![Jerlov::IB, Jerlov::C1, Jerlov::C3, Jerlov::C5, Jerlov::C7],
            speed_mps: vec![0.5],
            exposure_ms: vec![0.0],
            marine_snow_per_litre: vec![0.0],
            frames: 10,
            despeckle_px: 0,
            flatten_px: 0,
        }
    }
}

/// One cell's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Altitude, metres.
    pub altitude_m: f64,
    /// Tag size, metres.
    pub tag_size_m: f64,
    /// Water type.
    pub jerlov: Jerlov,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Exposure, milliseconds (0: none).
    pub exposure_ms: f64,
    /// Marine snow, per litre.
    pub marine_snow_per_litre: f64,
}

/// One cell's parameters and what the front-end did there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellResult {
    /// The parameters.
    #[serde(flatten)]
    pub cell: Cell,
    /// The front-end against the labels.
    #[serde(flatten)]
    pub score: DetectionScore,
}

/// `envelope.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// The base scenario's name.
    pub scenario: String,
    /// The grid swept.
    pub grid: Grid,
    /// The recall the plots' contour marks.
    pub recall_goal: f64,
    /// Every cell, in grid order (altitude fastest, then water, tag size, speed, exposure,
    /// snow).
    pub cells: Vec<CellResult>,
}

impl Grid {
    /// Reads a grid file; the error names the file.
    pub fn load(path: &Path) -> crate::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading {}", path.display()))
            .map_err(bad_input)?;
        let grid: Self = toml::from_str(&text)
            .map_err(|e| bad_input(anyhow::anyhow!("{}: {}", path.display(), e.message())))?;
        grid.validate()
            .map_err(|e| bad_input(anyhow::anyhow!("{}: {e}", path.display())))?;
        Ok(grid)
    }

    /// Checks each list is non-empty and each value in range; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        let lists: [(&str, &[f64], f64, f64); 5] = [
            ("altitude_m", &self.altitude_m, 0.3, 100.0),
            ("tag_size_m", &self.tag_size_m, 0.02, 5.0),
            ("speed_mps", &self.speed_mps, 0.0, 5.0),
            ("exposure_ms", &self.exposure_ms, 0.0, 500.0),
            (
                "marine_snow_per_litre",
                &self.marine_snow_per_litre,
                0.0,
                1000.0,
            ),
        ];
        for (name, values, lo, hi) in lists {
            if values.is_empty() {
                return Err(format!("{name}: an empty list"));
            }
            if let Some(v) = values
                .iter()
                .find(|v| !(v.is_finite() && **v >= lo && **v <= hi))
            {
                return Err(format!("{name}: {v} is not in [{lo}, {hi}]"));
            }
        }
        if self.speed_mps.contains(&0.0) {
            return Err("speed_mps: 0 leaves nothing to pass over".to_owned());
        }
        if self.jerlov.is_empty() {
            return Err("jerlov: an empty list".to_owned());
        }
        check_cleaning(Setting::field, self.despeckle_px, self.flatten_px)
            .map_err(|e| e.to_string())?;
        if !(1..=600).contains(&self.frames) {
            return Err(format!("frames = {}: must be in [1, 600]", self.frames));
        }
        Ok(())
    }

    /// Every cell, altitude fastest.
    pub fn cells(&self) -> Vec<Cell> {
        let mut out = Vec::new();
        for &marine_snow_per_litre in &self.marine_snow_per_litre {
            for &exposure_ms in &self.exposure_ms {
                for &speed_mps in &self.speed_mps {
                    for &tag_size_m in &self.tag_size_m {
                        for &jerlov in &self.jerlov {
                            for &altitude_m in &self.altitude_m {
                                out.push(Cell {
                                    altitude_m,
                                    tag_size_m,
                                    jerlov,
                                    speed_mps,
                                    exposure_ms,
                                    marine_snow_per_litre,
                                });
                            }
                        }
                    }
                }
            }
        }
        out
    }
}

/// The scenario of one cell: the base's seabed, camera, lamp, sensors and effects, one robot
/// flying a straight pass at the cell's altitude and speed over a grid of the cell's tags, in
/// the cell's water, with its exposure and snow; one frame a second.
pub fn cell_scenario(base: &Scenario, grid: &Grid, cell: &Cell) -> Scenario {
    let mut s = base.clone();
    s.name = format!("{}-envelope", base.name);
    s.camera.rate_hz = CELL_RATE_HZ;
    s.imu.rate_hz = s.imu.rate_hz.max(CELL_RATE_HZ);
    s.depth.rate_hz = s.depth.rate_hz.max(CELL_RATE_HZ);
    // Frames at 0, 1, … frames − 1 seconds (the last half a period before the end).
    s.duration_s = (f64::from(grid.frames) - 0.5) / CELL_RATE_HZ;
    let pass = cell.speed_mps * (s.duration_s + 1.0);
    // The footprint at the highest altitude of the grid, so every cell has the same seabed.
    let highest = grid.altitude_m.iter().copied().fold(0.0, f64::max);
    let half_fov = (0.5 * s.camera.hfov_deg).to_radians().tan();
    let footprint = 2.0 * highest * half_fov;
    s.seabed.size_m = [pass + footprint + 4.0, footprint + 4.0];
    s.water = Water {
        jerlov: Some(cell.jerlov),
        ..Water::default()
    };
    s.tags.size_m = cell.tag_size_m;
    s.tags.layout = Layout::Grid;
    // Four tag sides apart (at least the scenario's minimum for a tag and its ring), so that
    // a frame holds several.
    let spacing =
        (4.0 * cell.tag_size_m).max(1.25 * std::f64::consts::SQRT_2 * cell.tag_size_m + 0.01);
    s.tags.min_spacing_m = spacing;
    // A grid count: the whole seabed at its pitch, capped at the family's codes.
    let (nx, ny) = nekton_scenario::grid_shape(s.seabed.size_m, spacing);
    let count = u32::try_from((nx * ny).min(10_000)).unwrap_or(10_000);
    s.tags.count = count;
    s.tags.id_pool = count.min(s.tags.family.code_count());
    s.effects.motion_blur = (cell.exposure_ms > 0.0).then(|| MotionBlur {
        exposure_ms: cell.exposure_ms.min(1000.0 / CELL_RATE_HZ),
        samples: CELL_BLUR_SAMPLES,
    });
    s.effects.marine_snow = (cell.marine_snow_per_litre > 0.0).then(|| MarineSnow {
        per_litre: cell.marine_snow_per_litre,
        ..base.effects.marine_snow.clone().unwrap_or_default()
    });
    s.comm.slot_s = s.comm.slot_s.min(s.duration_s);
    s.robots = vec![Robot {
        name: "probe".to_owned(),
        start: [-0.5 * pass, 0.0, -(s.seabed.depth_m - cell.altitude_m), 0.0],
        path: PathKind::Lawnmower,
        speed_mps: cell.speed_mps,
        altitude_m: cell.altitude_m,
        lane_length_m: pass,
        lane_spacing_m: 1.0,
        lanes: 1,
        radius_m: 1.0,
        waypoints: None,
        formation_offset_m: None,
    }];
    s
}

/// Renders, detects and scores one cell, whose validated scenario is `s`, in `dir` (removed
/// afterwards unless `keep`).
fn run_cell(
    s: &Scenario,
    grid: &Grid,
    cell: &Cell,
    dir: &Path,
    keep: bool,
) -> anyhow::Result<DetectionScore> {
    crate::generate::generate(s, dir, true, true, &Quiet)
        .map_err(|e| anyhow::anyhow!("cell {cell:?}: {e}"))?;
    let ds = DatasetDir::open(dir).map_err(bad_input)?;
    let mut tally = DetectionTally::default();
    for robot in ds.robots() {
        let rig = crate::input::camera_rig(&ds, robot)?;
        let frames = ds.read_camera_frames(robot).map_err(bad_input)?;
        let opts = RunOptions {
            tag_size_m: Some(cell.tag_size_m),
            despeckle_px: grid.despeckle_px,
            flatten_px: grid.flatten_px,
            ..RunOptions::default()
        };
        let f = crate::detection::run_frontend(
            &ds,
            robot,
            FrontendKind::Apriltag,
            &opts,
            &rig,
            cell.tag_size_m,
            &frames,
            &Quiet,
        )?;
        let labels = ds.read_visible_labels(robot).map_err(bad_input)?;
        tally.add_robot(&labels, &f.per_frame, (rig.camera.width, rig.camera.height));
    }
    if !keep {
        std::fs::remove_dir_all(dir).with_context(|| format!("removing {}", dir.display()))?;
    }
    Ok(tally.finish())
}

/// What [`envelope`] wrote.
#[derive(Debug, Clone)]
pub struct EnvelopeSummary {
    /// The envelope.
    pub envelope: Envelope,
    /// The plots written (one per tag size, speed, exposure and snow).
    pub plots: Vec<PathBuf>,
    /// One line per tag size and water type: the highest altitude that keeps the goal.
    pub lines: Vec<String>,
}

/// Sweeps `grid` over `base` into `out` (which must not exist unless `force`; written under a
/// temporary name and renamed when complete): `envelope.json`, a recall heat map per tag size
/// (altitude × water type, with the [`RECALL_GOAL`] contour) and, with `keep_cells`, each
/// cell's dataset under `cells/`.
pub fn envelope(
    base: &Scenario,
    grid: &Grid,
    out: &Path,
    force: bool,
    keep_cells: bool,
    observer: &dyn Observer,
) -> crate::Result<EnvelopeSummary> {
    grid.validate()
        .map_err(|e| bad_input(anyhow::anyhow!("grid: {e}")))?;
    Ok(envelope_checked(
        base, grid, out, force, keep_cells, observer,
    )?)
}

fn envelope_checked(
    base: &Scenario,
    grid: &Grid,
    out: &Path,
    force: bool,
    keep_cells: bool,
    observer: &dyn Observer,
) -> anyhow::Result<EnvelopeSummary> {
    if out.exists() && !force {
        return Err(bad_input(anyhow::anyhow!(
            "{} exists (use --force to replace it)",
            out.display()
        )));
    }
    // Every cell's scenario must be valid before anything renders (parsed back, so that the
    // defaults that depend on other fields are filled in as for a scenario file).
    let cells = grid.cells();
    let scenarios = cells
        .iter()
        .map(|cell| {
            let s = cell_scenario(base, grid, cell);
            Scenario::from_toml_str(&s.to_toml_string()?)
                .map_err(|e| bad_input(anyhow::anyhow!("grid cell {cell:?}: {e}")))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let name = out
        .file_name()
        .map_or_else(|| "envelope".into(), |n| n.to_string_lossy().into_owned());
    let staging = out.with_file_name(format!(".{name}.partial"));
    if staging.exists() {
        std::fs::remove_dir_all(&staging)
            .with_context(|| format!("removing {}", staging.display()))?;
    }
    std::fs::create_dir_all(staging.join("cells"))
        .with_context(|| format!("creating {}", staging.display()))?;
    let result = sweep(
        base, grid, &cells, &scenarios, &staging, keep_cells, observer,
    )
    .and_then(|e| Ok((write_heat_maps(&e, &staging)?, e)));
    if result.is_err() {
        // Nothing half-written stays behind.
        let _ = std::fs::remove_dir_all(&staging);
    }
    let (plots, envelope) = result?;
    let lines = goal_lines(&envelope);
    if out.exists() {
        std::fs::remove_dir_all(out).with_context(|| format!("removing {}", out.display()))?;
    }
    std::fs::rename(&staging, out)
        .with_context(|| format!("renaming {} to {}", staging.display(), out.display()))?;
    Ok(EnvelopeSummary {
        envelope,
        plots: plots.into_iter().map(|p| out.join(p)).collect(),
        lines,
    })
}

/// Runs every cell (with its scenario) into `staging` and writes `envelope.json` there.
fn sweep(
    base: &Scenario,
    grid: &Grid,
    cells: &[Cell],
    scenarios: &[Scenario],
    staging: &Path,
    keep_cells: bool,
    observer: &dyn Observer,
) -> anyhow::Result<Envelope> {
    let done = std::sync::atomic::AtomicUsize::new(0);
    let scores: Vec<anyhow::Result<DetectionScore>> = cells
        .par_iter()
        .zip(scenarios)
        .enumerate()
        .map(|(k, (cell, s))| {
            let r = run_cell(
                s,
                grid,
                cell,
                &staging.join("cells").join(format!("{k:04}")),
                keep_cells,
            );
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            observer.progress("envelope", n as f64 / cells.len() as f64);
            r
        })
        .collect();
    observer.done("envelope");
    let mut results = Vec::with_capacity(cells.len());
    for (cell, score) in cells.iter().zip(scores) {
        results.push(CellResult {
            cell: *cell,
            score: score?,
        });
    }
    if !keep_cells {
        std::fs::remove_dir_all(staging.join("cells"))
            .with_context(|| format!("removing {}", staging.display()))?;
    }
    let envelope = Envelope {
        scenario: base.name.clone(),
        grid: grid.clone(),
        recall_goal: RECALL_GOAL,
        cells: results,
    };
    std::fs::write(
        staging.join("envelope.json"),
        serde_json::to_string_pretty(&envelope)? + "\n",
    )
    .context("writing envelope.json")?;
    Ok(envelope)
}

/// The water types' names as scenarios spell them.
pub fn jerlov_name(j: Jerlov) -> &'static str {
    match j {
        Jerlov::I => "I",
        Jerlov::IA => "IA",
        Jerlov::IB => "IB",
        Jerlov::II => "II",
        Jerlov::III => "III",
        Jerlov::C1 => "1C",
        Jerlov::C3 => "3C",
        Jerlov::C5 => "5C",
        Jerlov::C7 => "7C",
        Jerlov::C9 => "9C",
    }
}

/// The cells of one heat map: a tag size, speed, exposure and snow.
fn panels(e: &Envelope) -> Vec<(Cell, Vec<&CellResult>)> {
    let mut out: Vec<(Cell, Vec<&CellResult>)> = Vec::new();
    for r in &e.cells {
        let c = r.cell;
        let same = |p: &Cell| {
            p.tag_size_m == c.tag_size_m
                && p.speed_mps == c.speed_mps
                && p.exposure_ms == c.exposure_ms
                && p.marine_snow_per_litre == c.marine_snow_per_litre
        };
        match out.iter_mut().find(|(p, _)| same(p)) {
            Some((_, v)) => v.push(r),
            None => out.push((c, vec![r])),
        }
    }
    out
}

/// The highest altitude at which recall still reaches the goal, from the altitudes in order:
/// linear between the last cell that reaches it and the next, `None` when the lowest does not.
pub fn goal_altitude(points: &[(f64, f64)]) -> Option<f64> {
    let mut sorted = points.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let first_miss = sorted.iter().position(|&(_, r)| r < RECALL_GOAL);
    match first_miss {
        Some(0) => None,
        None => sorted.last().map(|p| p.0),
        Some(k) => {
            let ((a0, r0), (a1, r1)) = (sorted[k - 1], sorted[k]);
            Some(a0 + (a1 - a0) * (r0 - RECALL_GOAL) / (r0 - r1))
        }
    }
}

fn goal_lines(e: &Envelope) -> Vec<String> {
    let mut lines = Vec::new();
    for (c, rows) in panels(e) {
        for &j in &e.grid.jerlov {
            let points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.cell.jerlov == j)
                .map(|r| (r.cell.altitude_m, r.score.recall.unwrap_or(0.0)))
                .collect();
            let what = goal_altitude(&points).map_or_else(
                || format!("recall below {RECALL_GOAL} at every altitude"),
                |a| format!("recall >= {RECALL_GOAL} up to {a:.1} m"),
            );
            lines.push(format!(
                "tag {} m, water {}, {} m/s, exposure {} ms, snow {}/L: {what}",
                c.tag_size_m,
                jerlov_name(j),
                c.speed_mps,
                c.exposure_ms,
                c.marine_snow_per_litre
            ));
        }
    }
    lines
}

fn write_heat_maps(e: &Envelope, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let altitudes = {
        let mut a = e.grid.altitude_m.clone();
        a.sort_by(f64::total_cmp);
        a.dedup();
        a
    };
    for (k, (c, rows)) in panels(e).into_iter().enumerate() {
        let values: Vec<Vec<Option<f64>>> = e
            .grid
            .jerlov
            .iter()
            .map(|&j| {
                altitudes
                    .iter()
                    .map(|&a| {
                        rows.iter()
                            .find(|r| r.cell.jerlov == j && r.cell.altitude_m == a)
                            .and_then(|r| r.score.recall)
                    })
                    .collect()
            })
            .collect();
        let goal: Vec<Option<f64>> = e
            .grid
            .jerlov
            .iter()
            .map(|&j| {
                let points: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|r| r.cell.jerlov == j)
                    .map(|r| (r.cell.altitude_m, r.score.recall.unwrap_or(0.0)))
                    .collect();
                goal_altitude(&points)
            })
            .collect();
        let file = PathBuf::from(format!("recall_{k:02}_tag{}m.png", c.tag_size_m));
        let title = format!(
            "recall: tag {} m, {} m/s, exposure {} ms, snow {}/L",
            c.tag_size_m, c.speed_mps, c.exposure_ms, c.marine_snow_per_litre
        );
        nekton_eval::heat_map(
            &dir.join(&file),
            &nekton_eval::HeatMap {
                title: &title,
                x_label: "altitude [m]",
                xs: &altitudes,
                y_label: "Jerlov water type",
                ys: &e
                    .grid
                    .jerlov
                    .iter()
                    .map(|&j| jerlov_name(j).to_owned())
                    .collect::<Vec<_>>(),
                values: &values,
                contour: &goal,
                contour_label: &format!("recall = {RECALL_GOAL}"),
            },
        )?;
        files.push(file);
    }
    Ok(files)
}
