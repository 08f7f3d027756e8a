//! `nekton eval` (RESULTS/ against the dataset's truth: metrics and a report) and
//! `nekton demo` (generate, run, evaluate).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use nekton_dataset::{DatasetDir, ResultsDir};
use nekton_eval::Metrics;
use nekton_scenario::{Scenario, ScenarioError};
use serde_json::Value;

use crate::error::{Error, bad_input};
use crate::observer::Observer;

/// What [`evaluate`] produced.
#[derive(Debug, Clone)]
pub struct EvalOutput {
    /// `report.md`.
    pub report_md: PathBuf,
    /// Each RESULTS' label in the report and its metrics (`metrics.json` holds the same).
    pub runs: Vec<(String, Metrics)>,
    /// A few lines for the terminal, from the first RESULTS.
    pub summary: Vec<String>,
}

impl EvalOutput {
    /// What `nekton eval` and `nekton demo` print: the report's path, shown as `report_shown`,
    /// then the summary lines indented by two spaces, each ending in a newline.
    pub fn printed(&self, report_shown: &Path) -> String {
        let mut text = format!("report: {}\n", report_shown.display());
        for line in &self.summary {
            text.push_str("  ");
            text.push_str(line);
            text.push('\n');
        }
        text
    }
}

fn num(v: &Value) -> String {
    v.as_f64()
        .map_or_else(|| "n/a".to_owned(), |x| format!("{x:.4}"))
}

/// A few lines: ATE per robot, ANEES, joint ATE and merges (teams), DA, map, bytes.
fn summarise(metrics: &Value) -> Vec<String> {
    let mut lines = Vec::new();
    if let Some(robots) = metrics["robots"].as_object() {
        let ate: Vec<String> = robots
            .iter()
            .map(|(r, m)| format!("{r} {} m", num(&m["ate_known_start"]["rmse"])))
            .collect();
        lines.push(format!("ATE (known start, RMSE): {}", ate.join(", ")));
        let anees: Vec<String> = robots
            .iter()
            .map(|(r, m)| {
                let b = &m["pose_nees"]["anees_bounds_95"];
                format!(
                    "{r} {} (95% bounds [{}, {}])",
                    num(&m["pose_nees"]["anees"]),
                    num(&b[0]),
                    num(&b[1])
                )
            })
            .collect();
        lines.push(format!("pose ANEES: {}", anees.join(", ")));
    }
    let joint = &metrics["joint"];
    if joint["robots"].as_array().is_some_and(|r| r.len() > 1) {
        lines.push(format!(
            "joint ATE (all robots, one SE(3) fit): {} m; known starts: {} m",
            num(&joint["ate_se3"]["stats"]["rmse"]),
            num(&joint["ate_known_start"]["rmse"])
        ));
        let merges = &metrics["merges"];
        lines.push(format!(
            "merges: {} records, {} matched landmark pairs, precision {}, recall {} (of received {})",
            merges["merges"].as_u64().unwrap_or(0),
            merges["pairs"].as_u64().unwrap_or(0),
            num(&merges["precision"]),
            num(&merges["recall"]),
            num(&merges["recall_received"])
        ));
    }
    let da = &joint["data_association"];
    lines.push(format!(
        "data association: F1 {} (precision {}, recall {}; {} detections, {} false)",
        num(&da["f1"]),
        num(&da["precision"]),
        num(&da["recall"]),
        da["detections"].as_u64().unwrap_or(0),
        da["false_detections"].as_u64().unwrap_or(0)
    ));
    lines.push(format!(
        "map: landmark RMSE {} m, OSPA {} m",
        num(&metrics["map"]["rmse_se3_m"]),
        num(&metrics["map"]["ospa"]["distance_m"])
    ));
    lines.push(format!(
        "bytes sent: {}",
        metrics["comm"]["bytes_sent"].as_u64().unwrap_or(0)
    ));
    lines
}

/// Evaluates each RESULTS/ against the truth of the DATASET/ at `dataset` and writes one report
/// (`metrics.json`, `report.md`, plots) to `out`; several RESULTS/ give one comparison.
pub fn evaluate(dataset: &Path, results: &[PathBuf], out: &Path) -> crate::Result<EvalOutput> {
    Ok(evaluate_checked(dataset, results, out)?)
}

fn evaluate_checked(dataset: &Path, results: &[PathBuf], out: &Path) -> anyhow::Result<EvalOutput> {
    let ds = DatasetDir::open(dataset).map_err(bad_input)?;
    let dirs: Vec<ResultsDir> = results
        .iter()
        .map(|r| ResultsDir::open(r).map_err(bad_input))
        .collect::<anyhow::Result<_>>()?;
    let labels = nekton_eval::default_labels(&dirs);
    let mut runs = Vec::new();
    for (label, dir) in labels.into_iter().zip(&dirs) {
        let m = nekton_eval::evaluate(&ds, dir).map_err(bad_input)?;
        runs.push((label, m));
    }
    let files = nekton_eval::write_report(&runs, &ds, &dirs, out)
        .with_context(|| format!("writing the report to {}", out.display()))?;
    let first = runs
        .first()
        .map(|(_, m)| serde_json::to_value(m))
        .transpose()?
        .unwrap_or(Value::Null);
    Ok(EvalOutput {
        report_md: files.report_md,
        runs,
        summary: summarise(&first),
    })
}

/// `nekton demo`: generates the scenario file at `scenario` with images into `out/dataset`,
/// runs the pipeline with [`RunOptions::default`](crate::RunOptions) (`nekton run`'s defaults)
/// into `out/results`, with each robot's `predictions.csv` (for the recording), evaluates into `out/report`; each step replaces what an earlier demo
/// left. The dataset summary and the run's lines go to `observer` as notes.
pub fn demo(out: &Path, scenario: &Path, observer: &dyn Observer) -> crate::Result<EvalOutput> {
    let s = load_scenario(scenario)?;
    let dataset = out.join("dataset");
    let results = out.join("results");
    let report = out.join("report");
    let summary = crate::generate::generate(&s, &dataset, true, true, observer)?;
    observer.note(&format!("dataset: {} ({summary})", dataset.display()));
    // The defaults, and the associator's predictions kept for the demo's recording.
    let opts = crate::RunOptions {
        predictions: true,
        ..crate::RunOptions::default()
    };
    let run = crate::run::run(&dataset, &results, &opts, true, observer)?;
    for line in &run.lines {
        observer.note(line);
    }
    evaluate(&dataset, &[results], &report)
}

/// Loads a scenario file, reporting any problem as bad input that names the file (a parse
/// error as `file:line:column: message`, like a compiler).
pub fn load_scenario(path: &Path) -> crate::Result<Scenario> {
    Scenario::load(path).map_err(|e| {
        Error::BadInput(match &e {
            // The I/O error already names the path.
            ScenarioError::Io { .. } => e.to_string(),
            ScenarioError::Parse { .. } => format!("{}:{e}", path.display()),
            _ => format!("{}: {e}", path.display()),
        })
    })
}
