//! [`write_report`]: metrics.json, report.md and the plots, written atomically.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use nekton_dataset::{DatasetDir, ResultsDir};
use serde::Serialize;

use crate::consistency::POSE_FRAME_BOUNDS_95;
use crate::metrics::Metrics;
use crate::{EvalError, plots};

/// `format` of the report's metrics.json.
pub const REPORT_FORMAT: &str = "nekton-eval-report";

/// What [`write_report`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReportFiles {
    /// The report directory.
    pub dir: PathBuf,
    /// `<dir>/metrics.json`.
    pub metrics_json: PathBuf,
    /// `<dir>/report.md`.
    pub report_md: PathBuf,
    /// The PNG plots, sorted.
    pub plots: Vec<PathBuf>,
}

#[derive(Serialize)]
struct ReportJson<'a> {
    format: &'static str,
    version: u32,
    dataset: &'a str,
    order: Vec<&'a str>,
    runs: BTreeMap<&'a str, &'a Metrics>,
}

/// Labels for runs from their directory names (`RESULTS-seif` → `RESULTS-seif`), made unique
/// with `#2`, `#3`, … where two directories share a name.
pub fn default_labels(results: &[ResultsDir]) -> Vec<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    results
        .iter()
        .map(|r| {
            let base = r.root().file_name().map_or_else(
                || r.root().display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
            let n = seen.entry(base.clone()).or_default();
            *n += 1;
            if *n == 1 { base } else { format!("{base}#{n}") }
        })
        .collect()
}

/// Writes the report of `runs` (label and metrics, in the order to show them; `results[i]` is
/// the RESULTS/ of `runs[i]`) on `dataset` to `out_dir`: `metrics.json`, `report.md` and PNG
/// plots (see the crate doc).
///
/// Everything is written to a sibling temporary directory `<out_dir>.tmp-<pid>` that is renamed
/// to `out_dir` at the end, so `out_dir` is either the previous report or the complete new one.
/// An existing `out_dir` is replaced only if it is empty or holds a `metrics.json` (a previous
/// report); anything else is refused.
pub fn write_report(
    runs: &[(String, Metrics)],
    dataset: &DatasetDir,
    results: &[ResultsDir],
    out_dir: &Path,
) -> Result<ReportFiles, EvalError> {
    let err = |path: &Path, message: String| EvalError::Report {
        path: path.to_path_buf(),
        message,
    };
    if runs.is_empty() {
        return Err(err(out_dir, "no runs to report".into()));
    }
    if runs.len() != results.len() {
        return Err(err(
            out_dir,
            format!(
                "{} runs but {} RESULTS directories",
                runs.len(),
                results.len()
            ),
        ));
    }
    let mut labels = BTreeMap::new();
    for (label, _) in runs {
        if labels.insert(label.as_str(), ()).is_some() {
            return Err(err(out_dir, format!("run label {label:?} is used twice")));
        }
    }
    if out_dir.exists() {
        let is_report = out_dir.join("metrics.json").is_file();
        let is_empty = fs::read_dir(out_dir)
            .map_err(|e| err(out_dir, format!("cannot read: {e}")))?
            .next()
            .is_none();
        if !(is_report || is_empty) {
            return Err(err(
                out_dir,
                "exists and is not a report (no metrics.json); choose another --out".into(),
            ));
        }
    }
    let name = out_dir
        .file_name()
        .ok_or_else(|| err(out_dir, "not a directory name".into()))?
        .to_string_lossy()
        .into_owned();
    let staging = out_dir.with_file_name(format!("{name}.tmp-{}", std::process::id()));
    if staging.exists() {
        fs::remove_dir_all(&staging).map_err(|e| err(&staging, format!("cannot remove: {e}")))?;
    }
    fs::create_dir_all(&staging).map_err(|e| err(&staging, format!("cannot create: {e}")))?;
    let written = write_into(runs, dataset, results, &staging);
    let plots = match written {
        Ok(p) => p,
        Err(e) => {
            // Best effort: the staging directory is ours and incomplete.
            let _ = fs::remove_dir_all(&staging);
            return Err(e);
        }
    };
    if out_dir.exists() {
        let old = out_dir.with_file_name(format!("{name}.old-{}", std::process::id()));
        fs::rename(out_dir, &old).map_err(|e| err(out_dir, format!("cannot move aside: {e}")))?;
        fs::rename(&staging, out_dir).map_err(|e| err(out_dir, format!("cannot rename: {e}")))?;
        fs::remove_dir_all(&old).map_err(|e| err(&old, format!("cannot remove: {e}")))?;
    } else {
        fs::rename(&staging, out_dir).map_err(|e| err(out_dir, format!("cannot rename: {e}")))?;
    }
    Ok(ReportFiles {
        dir: out_dir.to_path_buf(),
        metrics_json: out_dir.join("metrics.json"),
        report_md: out_dir.join("report.md"),
        plots: plots.iter().map(|p| out_dir.join(p)).collect(),
    })
}

fn write_into(
    runs: &[(String, Metrics)],
    dataset: &DatasetDir,
    results: &[ResultsDir],
    dir: &Path,
) -> Result<Vec<String>, EvalError> {
    let write = |file: &str, text: &str| {
        let path = dir.join(file);
        fs::write(&path, text).map_err(|e| EvalError::Report {
            path,
            message: format!("cannot write: {e}"),
        })
    };
    let json = ReportJson {
        format: REPORT_FORMAT,
        version: 1,
        dataset: &dataset.manifest().scenario,
        order: runs.iter().map(|(l, _)| l.as_str()).collect(),
        runs: runs.iter().map(|(l, m)| (l.as_str(), m)).collect(),
    };
    // Through Value: object keys sorted, whatever the struct field order.
    let value = serde_json::to_value(&json).map_err(|e| EvalError::Report {
        path: dir.join("metrics.json"),
        message: e.to_string(),
    })?;
    let mut text = serde_json::to_string_pretty(&value).map_err(|e| EvalError::Report {
        path: dir.join("metrics.json"),
        message: e.to_string(),
    })?;
    text.push('\n');
    write("metrics.json", &text)?;
    let plots = plots::write_plots(runs, dataset, results, dir)?;
    write("report.md", &markdown(runs, dataset, &plots))?;
    Ok(plots.iter().map(|p| p.file.clone()).collect())
}

fn f(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_string(), |v| format!("{v:.digits$}"))
}

fn md_escape(s: &str) -> String {
    s.replace('|', "\\|")
}

/// report.md: comparison tables, the plots with captions, definitions, warnings.
/// The report: a header naming the runs, then each section below.
fn markdown(runs: &[(String, Metrics)], dataset: &DatasetDir, plots: &[plots::Plot]) -> String {
    let mut md = String::new();
    let robots = dataset.robots();
    let _ = writeln!(
        md,
        "# Nekton evaluation: dataset `{}`\n",
        dataset.manifest().scenario
    );
    let _ = writeln!(
        md,
        "Robots: {}. Runs compared: {}. All numbers are against the dataset's ground truth; \
         definitions are at the end. The same numbers, and more, are in `metrics.json`.\n",
        robots.join(", "),
        runs.len()
    );
    md.push_str("| run | RESULTS | configuration |\n| --- | --- | --- |\n");
    for (label, m) in runs {
        let config = serde_json::Value::Object(m.config.clone()).to_string();
        let _ = writeln!(
            md,
            "| {} | `{}` | `{}` |",
            md_escape(label),
            m.results,
            md_escape(&config)
        );
    }

    per_robot(&mut md, runs, robots);
    team_and_map(&mut md, runs);
    association_counts(&mut md, runs, robots);
    map_and_communication(&mut md, runs);
    plot_section(&mut md, plots);
    definitions(&mut md);
    warning_section(&mut md, runs);
    md
}

/// The per-robot table: ATE, RPE, pose ANEES, DA F1 and bytes, one row per robot and run.
fn per_robot(md: &mut String, runs: &[(String, Metrics)], robots: &[String]) {
    md.push_str("\n## Per robot\n\n");
    md.push_str(
        "| robot | run | ATE known start RMSE [m] | ATE SE(3) RMSE [m] | RPE 1 m RMSE [m] | \
         pose ANEES (95% bounds) | frames in χ² bounds | DA F1 (method) | bytes sent |\n\
         | --- | --- | ---: | ---: | ---: | --- | ---: | --- | ---: |\n",
    );
    for robot in robots {
        for (label, m) in runs {
            let Some(r) = m.robots.get(robot) else {
                continue;
            };
            let nees = r.pose_nees.as_ref().map_or_else(
                || "–".to_string(),
                |n| {
                    format!(
                        "{:.2} [{:.2}, {:.2}]{}",
                        n.anees,
                        n.anees_bounds_95[0],
                        n.anees_bounds_95[1],
                        if n.anees_in_bounds { "" } else { " ✗" }
                    )
                },
            );
            let in_bounds = r.pose_nees.as_ref().map_or_else(
                || "–".into(),
                |n| format!("{:.0}%", 100.0 * n.fraction_in_single_bounds),
            );
            let da: Vec<String> = r
                .data_association
                .iter()
                .map(|(method, d)| format!("{} ({})", f(d.f1, 3), md_escape(method)))
                .collect();
            let bytes = m.comm.per_robot.get(robot).map_or(0, |c| c.bytes_sent);
            let _ = writeln!(
                *md,
                "| {robot} | {} | {:.3} | {} | {} | {nees} | {in_bounds} | {} | {bytes} |",
                md_escape(label),
                r.ate_known_start.rmse,
                f(r.ate_se3.as_ref().map(|a| a.stats.rmse), 3),
                f(r.rpe_1m.map(|s| s.rmse), 3),
                if da.is_empty() {
                    "–".into()
                } else {
                    da.join(", ")
                },
            );
        }
    }
}

/// The whole-team table: joint ATE and DA, map error, landmark ANEES, merges, bytes/s.
fn team_and_map(md: &mut String, runs: &[(String, Metrics)]) {
    md.push_str("\n## Whole team and map\n\n");
    md.push_str(
        "| run | joint ATE SE(3) RMSE [m] | joint ATE known start RMSE [m] | DA precision | DA recall | DA F1 | \
         map RMSE SE(3) [m] | map OSPA [m] | landmark ANEES (95% bounds) | merge precision | merge recall | bytes/s |\n\
         | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: |\n",
    );
    for (label, m) in runs {
        let da = &m.joint.data_association;
        let lm = m.map.landmark_nees.as_ref().map_or_else(
            || "–".to_string(),
            |n| {
                format!(
                    "{:.2} [{:.2}, {:.2}]",
                    n.anees, n.anees_bounds_95[0], n.anees_bounds_95[1]
                )
            },
        );
        let _ = writeln!(
            *md,
            "| {} | {} | {:.3} | {} | {} | {} | {} | {:.3} | {lm} | {} | {} | {:.1} |",
            md_escape(label),
            f(m.joint.ate_se3.as_ref().map(|a| a.stats.rmse), 3),
            m.joint.ate_known_start.rmse,
            f(da.precision, 3),
            f(da.recall, 3),
            f(da.f1, 3),
            f(m.map.rmse_se3_m, 3),
            m.map.ospa.distance_m,
            f(m.merges.precision, 3),
            f(m.merges.recall, 3),
            m.comm.bytes_per_second,
        );
    }
}

/// The data-association counts per robot, run and method.
fn association_counts(md: &mut String, runs: &[(String, Metrics)], robots: &[String]) {
    md.push_str("\n## Data association counts\n\n");
    md.push_str(
        "| robot | run | method | detections | false detections | associated | correct | wrong | \
         new keys | false new | rejects | missed re-observations | precision | recall |\n\
         | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for robot in robots {
        for (label, m) in runs {
            let Some(r) = m.robots.get(robot) else {
                continue;
            };
            for (method, d) in &r.data_association {
                let _ = writeln!(
                    *md,
                    "| {robot} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    md_escape(label),
                    md_escape(method),
                    d.detections,
                    d.false_detections,
                    d.associated,
                    d.correct,
                    d.wrong_associations,
                    d.new_landmarks,
                    d.false_new_landmarks,
                    d.rejects,
                    d.missed_reobservations,
                    f(d.precision, 3),
                    f(d.recall, 3),
                );
            }
        }
    }
}

/// One paragraph per run on the map, the merges and the messages.
fn map_and_communication(md: &mut String, runs: &[(String, Metrics)]) {
    md.push_str("\n## Map and communication\n\n");
    for (label, m) in runs {
        let _ = writeln!(
            *md,
            "- **{}**: {} map landmarks, {} of them standing for a real tag ({} tags duplicated); {} tags were seen. \
             Landmark RMSE {} m after an SE(3) fit, {} m in the known-start frames. OSPA (c = {} m, p = {}) {:.3} m \
             (localisation {:.3} m, cardinality {:.3} m; {} estimated vs {} true, {} positions). \
             {} merges with {} matched pairs ({} correct). {} messages, {} bytes sent, {} delivered ({:.1} bytes/s).",
            md_escape(label),
            m.map.landmarks,
            m.map.matched,
            m.map.duplicated_tags,
            m.map.observed_tags,
            f(m.map.rmse_se3_m, 3),
            f(m.map.rmse_known_start_m, 3),
            m.map.ospa.c_m,
            m.map.ospa.p,
            m.map.ospa.distance_m,
            m.map.ospa.localisation_m,
            m.map.ospa.cardinality_m,
            m.map.ospa.estimated,
            m.map.ospa.truth,
            if m.map.ospa.frame == "se3" {
                "SE(3)-fitted"
            } else {
                "known-start"
            },
            m.merges.merges,
            m.merges.pairs,
            m.merges.correct_pairs,
            m.comm.messages,
            m.comm.bytes_sent,
            m.comm.bytes_delivered,
            m.comm.bytes_per_second,
        );
        if m.merges.revocations > 0 {
            let _ = writeln!(
                *md,
                "  {} alignments revoked (the grown maps contradicted them); their merges' pairs are counted above.",
                m.merges.revocations
            );
        }
        if !m.comm.bytes_per_kind.is_empty() {
            let kinds: Vec<String> = m
                .comm
                .bytes_per_kind
                .iter()
                .map(|(k, b)| format!("{k}: {b} B"))
                .collect();
            let _ = writeln!(*md, "  Bytes per message kind: {}.", kinds.join(", "));
        }
    }
}

/// The plots, each with its caption.
fn plot_section(md: &mut String, plots: &[plots::Plot]) {
    md.push_str("\n## Plots\n\n");
    for p in plots {
        let _ = writeln!(
            *md,
            "### {}\n\n{}\n\n![{}]({})\n",
            p.title, p.caption, p.title, p.file
        );
    }
}

/// What every number above means.
fn definitions(md: &mut String) {
    let [b0, b1] = POSE_FRAME_BOUNDS_95;
    let _ = write!(
        *md,
        "## Definitions\n\n\
         - **Known-start frame M**: the estimator's map frame as the truth defines it: origin at the robot's true start \
         x, y on the surface (z = 0, so depths are absolute), x axis along the start heading. A robot that merged into \
         a team is compared in the frame of the team's first-named robot.\n\
         - **ATE**: RMSE of the position error per frame (estimate matched to ground truth by timestamp, within 10 ms). \
         *Known start*: no alignment, in M. *SE(3)*: after the rotation + translation that fits the estimate best \
         (Umeyama, as `evo_ape --align`). *Joint*: all robots with one shared SE(3) fit.\n\
         - **RPE 1 m**: translation error of the relative motion over consecutive 1 m stretches of path (`evo_rpe \
         --delta 1 --delta_unit m`).\n\
         - **NEES**: eᵀ P⁻¹ e per frame, e = [p_true − p_est; log(R_estᵀ R_true)] in M, P from covariance.csv. A consistent \
         filter averages 6 (ANEES), with 95% bounds χ²(6N)/N for N frames (Wilson–Hilferty), and has 95% of its \
         frames within the per-frame bounds [{b0:.3}, {b1:.3}]. Above: overconfident; below: pessimistic. The ANEES bounds \
         assume independent frames; a filter's errors are correlated in time, so a value just outside them is a hint, \
         not a verdict (✗ in the tables marks an ANEES outside its bounds). Landmark NEES: 3 DOF from the map's \
         diagonal variances.\n\
         - **Data association**: each detection is matched to the truth label of the same frame and tag id with the \
         nearest corners (within 4 px), else it is a false detection; each landmark key stands for the physical tag \
         most of its detections saw. A detection is correct when its key stands for its own tag. Precision = correct / \
         associated, recall = correct / real-tag detections. *False new*: a new key for a tag the robot already had a \
         key for; *missed re-observation*: a rejected detection of such a tag.\n\
         - **Map**: landmark RMSE after an SE(3) fit of the matched landmarks; OSPA (c = 1 m, p = 2) between all map \
         landmarks and all tags some robot saw, with an optimal (Hungarian) assignment.\n\
         - **Merges**: a matched pair is correct when both keys stand for the same tag; recall is over the tags both \
         robots had keys for at the merge; recall over received also requires that the receiver had received the \
         other robot's summary of the tag.\n",
    );
}

/// The runs' warnings, when there are any.
fn warning_section(md: &mut String, runs: &[(String, Metrics)]) {
    let warnings: Vec<String> = runs
        .iter()
        .flat_map(|(label, m)| m.warnings.iter().map(move |w| format!("- {label}: {w}")))
        .collect();
    if !warnings.is_empty() {
        md.push_str("\n## Warnings\n\n");
        md.push_str(&warnings.join("\n"));
        md.push('\n');
    }
}
