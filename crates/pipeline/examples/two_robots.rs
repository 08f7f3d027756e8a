//! Two AUVs: generate `datasets/two-auvs.toml` (without images, so no graphics adapter is
//! needed), run the decentral team on the labels front-end, evaluate. Usage:
//! `cargo run --release -p nekton-pipeline --example two_robots [OUT_DIR]`.
#![allow(clippy::print_stdout)]

use std::path::{Path, PathBuf};

use nekton_pipeline::{FrontendKind, Quiet, RunOptions};

fn main() -> nekton_pipeline::Result<()> {
    let out = std::env::args_os().nth(1).map_or_else(
        || std::env::temp_dir().join("nekton-two-robots"),
        PathBuf::from,
    );
    let scenario_file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/two-auvs.toml");
    let scenario = nekton_pipeline::load_scenario(&scenario_file)?;
    let (dataset, results) = (out.join("dataset"), out.join("results"));
    let generated = nekton_pipeline::generate(&scenario, &dataset, true, false, &Quiet)?;
    println!("dataset: {generated}");
    // `nekton run`'s defaults (JCBB, SEIF, decentral, geometric merging) on the labels.
    let options = RunOptions {
        frontend: FrontendKind::Labels,
        ..RunOptions::default()
    };
    let run = nekton_pipeline::run(&dataset, &results, &options, true, &Quiet)?;
    run.lines.iter().for_each(|line| println!("{line}"));
    let report = nekton_pipeline::evaluate(&dataset, &[results], &out.join("report"))?;
    let (_, m) = &report.runs[0];
    let ate = m.joint.ate_se3.as_ref().map_or(f64::NAN, |a| a.stats.rmse);
    println!(
        "joint ATE {ate:.3} m, data association F1 {:.3}, {} merges ({} of {} pairs right)",
        m.joint.data_association.f1.unwrap_or(f64::NAN),
        m.merges.merges,
        m.merges.correct_pairs,
        m.merges.pairs
    );
    println!("report: {}", report.report_md.display());
    Ok(())
}
