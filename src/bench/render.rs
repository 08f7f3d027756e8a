//! `nekton bench render`.

use std::path::Path;
use std::time::Instant;

use nekton_geom::Pose;
use serde_json::{Value, json};

use super::{machine, quantile, write_json};

/// Frames timed by `bench render`.
const RENDER_FRAMES: usize = 20;

/// `nekton bench render SCENARIO`: render + readback + PNG encode per frame against the whole
/// front-end (grey conversion, detection, pose, rejection) on the same frames, and the
/// throughput of the overlapped loop `generate` uses (double-buffered readback, PNG encoding
/// on the rayon pool).
pub(crate) fn bench_render(
    scenario: &nekton_scenario::Scenario,
    out: &Path,
) -> anyhow::Result<Value> {
    let sim =
        nekton_sim::simulate(scenario, &|_| {}).map_err(|e| anyhow::anyhow!("scenario: {e}"))?;
    let scene = crate::render::scene(scenario, &sim);
    let mut renderer = nekton_renderer::Renderer::new(&scene)?;
    let robot = sim
        .robots
        .first()
        .ok_or_else(|| anyhow::anyhow!("the scenario has no robot"))?;
    let poses: Vec<Pose> = robot
        .frames
        .iter()
        .take(RENDER_FRAMES)
        .map(|f| f.world_from_body * sim.body_from_camera)
        .collect();
    let timings = nekton_renderer::bench::time_frames(&mut renderer, &poses)?;
    let pipelined = nekton_renderer::bench::time_pipelined(
        &mut renderer,
        &poses,
        nekton_renderer::default_queue_depth(),
    )?;
    let mut frontend = nekton_frontend::Frontend::new(
        sim.camera,
        nekton_frontend::FrontendConfig {
            tag_size_m: scenario.tags.size_m,
            ..Default::default()
        },
    )?;
    let mut fe_ms = Vec::new();
    for (k, pose) in poses.iter().enumerate() {
        let frame = renderer.render(pose, k as u64)?;
        let rgb =
            image::RgbImage::from_raw(frame.rgb.width, frame.rgb.height, frame.rgb.data.clone())
                .ok_or_else(|| anyhow::anyhow!("rendered frame has the wrong size"))?;
        let start = Instant::now();
        let grey = nekton_frontend::GrayImage::from_dynamic(&image::DynamicImage::ImageRgb8(rgb))?;
        frontend.process(&grey)?;
        fe_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let sorted = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v
    };
    let total = sorted(
        timings
            .iter()
            .map(|t| t.render_ms + t.readback_ms + t.encode_ms)
            .collect(),
    );
    let render = sorted(timings.iter().map(|t| t.render_ms).collect());
    let readback = sorted(timings.iter().map(|t| t.readback_ms).collect());
    let encode = sorted(timings.iter().map(|t| t.encode_ms).collect());
    let fe = sorted(fe_ms);
    let row = |name: &str, v: &[f64]| json!({"name": name, "frames": v.len(), "median_ms": quantile(v, 0.5), "p95_ms": quantile(v, 0.95)});
    let mut m = machine();
    m["adapter"] = renderer.adapter_name().into();
    let report = json!({
        "bench": "render",
        "machine": m,
        "scenario": scenario.name,
        "resolution": [sim.camera.width, sim.camera.height],
        "rows": [
            row("render+readback+encode", &total),
            row("render", &render),
            row("readback", &readback),
            row("encode", &encode),
            row("frontend", &fe),
            json!({
                "name": "pipelined render→readback→encode (wall clock per frame)",
                "frames": pipelined.frames,
                "ms_per_frame": pipelined.ms_per_frame(),
                "fps": pipelined.fps(),
                "threads": rayon::current_num_threads(),
            }),
        ],
        "ratios": {
            "render_over_frontend": quantile(&total, 0.5) / quantile(&fe, 0.5),
            "fps": 1e3 / quantile(&total, 0.5),
            "pipelined_fps": pipelined.fps(),
        },
    });
    write_json(out, &report)?;
    Ok(report)
}
