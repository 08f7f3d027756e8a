//! `nekton eval` and `nekton demo`.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use nekton_dataset::{DatasetDir, ResultsDir};
use serde_json::Value;

use crate::cli::bad_input;

/// What `eval` produced.
pub(crate) struct EvalOutput {
    /// `report.md`.
    pub report_md: PathBuf,
    /// A few lines for the terminal, from the first RESULTS.
    pub summary: Vec<String>,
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

/// Evaluates each RESULTS against `dataset` and writes one report to `out`.
pub(crate) fn eval(dataset: &Path, results: &[PathBuf], out: &Path) -> anyhow::Result<EvalOutput> {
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
        summary: summarise(&first),
    })
}

/// `nekton demo`: generate the scenario (`datasets/demo.toml` by default) with images, run the
/// pipeline with `nekton run`'s defaults, evaluate.
pub(crate) fn demo(out: &Path, scenario: &Path) -> anyhow::Result<EvalOutput> {
    let s = crate::cli::load_scenario(scenario)?;
    let dataset = out.join("dataset");
    let results = out.join("results");
    let report = out.join("report");
    let summary = crate::generate::generate(&s, &dataset, true, true)?;
    crate::cli::note(&format!("dataset: {} ({summary})", dataset.display()));
    let opts = crate::run::RunOptions::default();
    let run = crate::run::run(&dataset, &results, &opts, true)?;
    for line in &run.lines {
        crate::cli::note(line);
    }
    eval(&dataset, &[results], &report)
}
