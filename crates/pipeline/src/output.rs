//! What a run writes besides the estimates: per-stage and per-frame timings, memory figures.

use std::collections::BTreeMap;

use nekton_dataset::{FrameTimingRow, PerFrameMs, RobotFrames, RunTiming, StageTiming};

pub(crate) fn stage(ms: &[f64]) -> StageTiming {
    let mut v = ms.to_vec();
    v.sort_by(f64::total_cmp);
    // q is in [0, 1], so the rounded rank is in 0..v.len(): nothing truncates.
    #[allow(clippy::cast_possible_truncation)]
    let pick = |q: f64| {
        if v.is_empty() {
            0.0
        } else {
            v[((v.len() - 1) as f64 * q).round() as usize]
        }
    };
    StageTiming {
        frames: v.len() as u64,
        total_s: v.iter().sum::<f64>() / 1e3,
        per_frame_ms: PerFrameMs {
            mean: if v.is_empty() {
                0.0
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            },
            p50: pick(0.5),
            p95: pick(0.95),
            max: v.last().copied().unwrap_or(0.0),
        },
    }
}

/// `timing.json`'s `run` entry: the frames processed per robot and in all, whether the budget
/// stopped the run (a robot's filter stopped with frames left), and the process's memory.
pub(crate) fn run_timing(
    [wall_s, filters_started_s]: [f64; 2],
    time_budget_s: Option<f64>,
    stopped_by_budget: bool,
    robots: BTreeMap<String, RobotFrames>,
    rss_at_filter_start_bytes: Option<u64>,
) -> RunTiming {
    let frames_processed = robots.values().map(|r| r.frames_processed).sum();
    let frames_total = robots.values().map(|r| r.frames_total).sum();
    RunTiming {
        wall_s,
        filters_started_s: Some(filters_started_s),
        time_budget_s,
        stopped_by_budget,
        frames_processed,
        frames_total,
        robots,
        peak_rss_bytes: proc_status_bytes("VmHWM"),
        rss_at_filter_start_bytes,
    }
}

/// A memory figure of this process from `/proc/self/status` (`VmHWM`: peak resident set,
/// `VmRSS`: resident now), bytes; `None` where the system has no such file (not Linux).
pub(crate) fn proc_status_bytes(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status.lines().find_map(|line| {
        let rest = line.strip_prefix(field)?.strip_prefix(':')?;
        let kb = rest.trim().strip_suffix("kB")?.trim().parse::<u64>().ok()?;
        Some(kb * 1024)
    })
}

/// CPU time this process has used (user and system, all threads), seconds, from
/// `/proc/self/stat` (in clock ticks of 1/100 s, Linux's `USER_HZ`); `None` where the system has
/// no such file.
pub fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name may hold spaces: the fields start after its closing parenthesis.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are the 14th and 15th fields of the line, 12th and 13th after the name.
    let ticks = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
    Some(ticks as f64 / 100.0)
}

/// `<robot>/timing.csv` rows: per frame, the front-end's time (`frontend_ms`, one per frame),
/// the association's (the observe callback's time, less the detection when it ran inside it:
/// `guided`), the filter's, and the map's size.
pub(crate) fn frame_timing(
    r: &crate::team::RobotOutcome,
    frontend_ms: &[f64],
    guided: bool,
) -> Vec<FrameTimingRow> {
    // One entry per camera frame in each (the same report, and the front-end's per frame).
    r.trajectory
        .iter()
        .zip(frontend_ms)
        .zip(&r.observe_ms)
        .zip(&r.backend_ms)
        .zip(&r.map_size)
        .map(
            |((((row, &frontend), &observe), &backend), &(landmarks, active))| FrameTimingRow {
                timestamp: row.timestamp,
                frontend_ms: frontend,
                association_ms: if guided {
                    (observe - frontend).max(0.0)
                } else {
                    observe
                },
                backend_ms: backend,
                landmarks: landmarks as u64,
                active: active as u64,
            },
        )
        .collect()
}
