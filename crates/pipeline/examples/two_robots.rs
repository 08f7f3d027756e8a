//! Two AUVs: generate `datasets/two-auvs.toml` (no images: no graphics adapter needed), run
//! the team on the labels front-end, evaluate. `cargo run -p nekton-pipeline --example two_robots`
#![allow(clippy::print_stdout)]

use std::path::{Path, PathBuf};

use nekton_pipeline::{EvalOutput, FrontendKind, Quiet, RunOptions};

/// Generates, runs and evaluates into `out` (dataset/, results/, report/).
pub fn two_robots(out: &Path) -> nekton_pipeline::Result<EvalOutput> {
    let scenario_file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/two-auvs.toml");
    let scenario = nekton_pipeline::load_scenario(&scenario_file)?;
    let (dataset, results) = (out.join("dataset"), out.join("results"));
    nekton_pipeline::generate(&scenario, &dataset, true, false, &Quiet)?;
    // `nekton run`'s defaults (JCBB, ESEIF, decentral, geometric merging) on the labels.
    let options = RunOptions {
        frontend: FrontendKind::Labels,
        ..RunOptions::default()
    };
    let run = nekton_pipeline::run(&dataset, &results, &options, true, &Quiet)?;
    run.lines.iter().for_each(|line| println!("{line}"));
    nekton_pipeline::evaluate(&dataset, &[results], &out.join("report"))
}

fn main() -> nekton_pipeline::Result<()> {
    let out = std::env::args_os().nth(1).map(PathBuf::from);
    let report = two_robots(&out.unwrap_or_else(|| std::env::temp_dir().join("nekton-two")))?;
    let (_, m) = &report.runs[0];
    let ate = m.joint.ate_se3.as_ref().map_or(f64::NAN, |a| a.stats.rmse);
    let merges = &m.merges;
    println!(
        "joint ATE {ate:.3} m, {} merges, {} of {} landmark pairs right; report: {}",
        merges.merges,
        merges.correct_pairs,
        merges.pairs,
        report.report_md.display()
    );
    Ok(())
}
