//! `nekton bench merge`.
//!
//! Packet loss levels come from the simulator itself: the scenario is generated again (without
//! images) with `comm.packet_loss` set to each level. A slot's packet is delivered when the
//! `comm.links` stream's uniform draw is below `(1 − loss) · D`, and the stream does not depend
//! on the loss, so the draws are the same at every level: what arrives at 60% loss also arrives
//! at 30% and 0%, and the robots' sensors and paths are identical (unless `formation` is enabled,
//! whose coupling follows the links).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use nekton_dataset::ResultsDir;
use nekton_scenario::Scenario;
use serde_json::{Value, json};

use super::{machine, write_json};
use nekton_pipeline::{AssociationKind, FrontendKind, MergeKind, RunOptions};

/// The loss levels whose map errors are compared (the ratio keys name them in percent).
const LOSSES: [f64; 3] = [0.0, 0.3, 0.6];

fn options(merge: MergeKind) -> RunOptions {
    RunOptions {
        frontend: FrontendKind::Labels,
        association: AssociationKind::Jcbb,
        merge,
        ..RunOptions::default()
    }
}

/// Merge latency per robot pair: first slot with a delivered packet between them (either
/// direction) to their first merge record. Pairs whose first merge came before any direct
/// delivery (through relayed summaries) are counted apart.
fn latencies(results: &ResultsDir) -> anyhow::Result<(Vec<Value>, Vec<f64>, usize)> {
    let pair = |a: &str, b: &str| {
        if a <= b {
            (a.to_owned(), b.to_owned())
        } else {
            (b.to_owned(), a.to_owned())
        }
    };
    let mut first_delivery: BTreeMap<(String, String), u64> = BTreeMap::new();
    for c in results.read_comm()?.iter().filter(|c| c.delivered) {
        first_delivery
            .entry(pair(&c.from, &c.to))
            .or_insert(c.timestamp.0);
    }
    let mut first_merge: BTreeMap<(String, String), u64> = BTreeMap::new();
    for m in results.read_merges()? {
        first_merge
            .entry(pair(&m.robots[0], &m.robots[1]))
            .or_insert(m.timestamp.0);
    }
    let (mut rows, mut direct, mut relayed) = (Vec::new(), Vec::new(), 0);
    for (p, &merged) in &first_merge {
        let delivered = first_delivery.get(p).copied();
        let latency = delivered
            .filter(|&d| d <= merged)
            .map(|d| (merged - d) as f64 * 1e-9);
        match latency {
            Some(l) => direct.push(l),
            None => relayed += 1,
        }
        rows.push(json!({
            "robots": [p.0, p.1],
            "first_delivery_s": delivered.map(|d| d as f64 * 1e-9),
            "first_merge_s": merged as f64 * 1e-9,
            "latency_s": latency,
        }));
    }
    direct.sort_by(f64::total_cmp);
    Ok((rows, direct, relayed))
}

/// One run of the bench: the dataset at a loss level, one merge method, evaluated.
fn measure(
    name: &str,
    loss: f64,
    method: MergeKind,
    dataset: &Path,
    results: &Path,
    duration_s: f64,
) -> anyhow::Result<Value> {
    let (metrics, ds, res) = super::run_and_evaluate(name, &options(method), dataset, results)?;
    let robots = ds.robots().len().max(1) as f64;
    let comm = res.read_comm()?;
    let bytes: u64 = comm.iter().map(|c| c.bytes).sum();
    let (pairs, direct, relayed) = latencies(&res)?;
    let timing = res.read_timing()?;
    let slot = timing.stages.get("merge");
    let median = |v: &[f64]| (!v.is_empty()).then(|| super::quantile(v, 0.5));
    Ok(json!({
        "name": name,
        "packet_loss": loss,
        "merge": match method {
            MergeKind::Geometric => "geometric",
            MergeKind::Id => "id",
        },
        // Wall time of one slot's exchange (alignment, matching, fusion), for the table's shape.
        "median_ms": slot.map(|s| s.per_frame_ms.p50),
        "p95_ms": slot.map(|s| s.per_frame_ms.p95),
        "bytes": bytes,
        "bytes_per_robot_per_s": bytes as f64 / robots / duration_s,
        "merges": metrics["merges"]["merges"],
        "merge_precision": metrics["merges"]["precision"],
        "merge_recall": metrics["merges"]["recall"],
        "merge_recall_received": metrics["merges"]["recall_received"],
        "map_rmse_m": metrics["map"]["rmse_se3_m"],
        "map_ospa_m": metrics["map"]["ospa"]["distance_m"],
        "joint_ate_m": metrics["joint"]["ate_se3"]["stats"]["rmse"],
        "latency_median_s": median(&direct),
        "latency_max_s": direct.last(),
        "pairs_merged_through_relay_first": relayed,
        "pairs": pairs,
    }))
}

/// `nekton bench merge SCENARIO`: the geometric merge at 0%, 30% and 60% packet loss and at the
/// scenario's own loss, and the naive id-trusting merge at the scenario's loss, on the same
/// generated data (labels front-end, JCBB, SEIF).
pub(crate) fn bench_merge(scenario: &Scenario, out: &Path) -> anyhow::Result<Value> {
    if scenario.robots.len() < 2 {
        anyhow::bail!("bench merge needs a scenario with two or more robots");
    }
    let work: PathBuf = out.with_extension(format!("work-{}", std::process::id()));
    let result = run_all(scenario, out, &work);
    let cleanup = std::fs::remove_dir_all(&work);
    let report = result?;
    cleanup.with_context(|| format!("removing {}", work.display()))?;
    Ok(report)
}

fn run_all(scenario: &Scenario, out: &Path, work: &Path) -> anyhow::Result<Value> {
    let own = scenario.comm.packet_loss;
    let mut levels: Vec<f64> = LOSSES.to_vec();
    if !levels.contains(&own) {
        levels.push(own);
    }
    let mut rows = Vec::new();
    let mut rmse: BTreeMap<String, f64> = BTreeMap::new();
    let mut by_method: BTreeMap<&str, Value> = BTreeMap::new();
    for (k, &loss) in levels.iter().enumerate() {
        let mut s = scenario.clone();
        s.comm.packet_loss = loss;
        let dataset = work.join(format!("dataset-{k}"));
        nekton_pipeline::generate(
            &s,
            &dataset,
            true,
            false,
            &crate::progress::Terminal::default(),
        )?;
        let mut methods = vec![MergeKind::Geometric];
        if loss == own {
            methods.push(MergeKind::Id);
        }
        for method in methods {
            let tag = match method {
                MergeKind::Geometric => "geometric",
                MergeKind::Id => "id",
            };
            let name = format!("{tag}_loss_{:.0}", loss * 100.0);
            let row = measure(
                &name,
                loss,
                method,
                &dataset,
                &work.join(format!("results-{name}")),
                scenario.duration_s,
            )?;
            if let Some(x) = row["map_rmse_m"].as_f64() {
                rmse.insert(name.clone(), x);
            }
            if loss == own {
                by_method.insert(
                    tag,
                    json!({
                        "packet_loss": loss,
                        "precision": row["merge_precision"],
                        "recall": row["merge_recall"],
                        "recall_received": row["merge_recall_received"],
                        "map_rmse_m": row["map_rmse_m"],
                        "joint_ate_m": row["joint_ate_m"],
                    }),
                );
            }
            rows.push(row);
        }
    }
    let ratio = |a: &str, b: &str| match (rmse.get(a), rmse.get(b)) {
        (Some(x), Some(y)) if *y > 0.0 => Value::from(x / y),
        _ => Value::Null,
    };
    let own_name = |tag: &str| format!("{tag}_loss_{:.0}", own * 100.0);
    let report = json!({
        "bench": "merge",
        "machine": machine(),
        "scenario": scenario.name,
        "duration_s": scenario.duration_s,
        "robots": scenario.robots.len(),
        "run": "--frontend labels --association jcbb --backend seif; loss by regenerating the \
                dataset with comm.packet_loss set (same link draws)",
        "rows": rows,
        "merge": by_method,
        "ratios": {
            "map_rmse_30_over_0": ratio("geometric_loss_30", "geometric_loss_0"),
            "map_rmse_60_over_0": ratio("geometric_loss_60", "geometric_loss_0"),
            "id_over_geometric_map_rmse": ratio(&own_name("id"), &own_name("geometric")),
        },
    });
    write_json(out, &report)?;
    Ok(report)
}
