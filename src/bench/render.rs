//! `nekton bench render`.

use std::path::Path;
use std::time::Instant;

use serde_json::{Value, json};

use super::{machine, quantile, write_json};

/// Frames timed by `bench render`.
const RENDER_FRAMES: usize = 30;

/// `nekton bench render SCENARIO`: render + readback + PNG encode per frame against the whole
/// front-end (grey conversion, detection, pose, rejection) on the same frames, frame by frame
/// in turn, the one-off setup (albedo bake) with the texture's size, and the
/// throughput of the overlapped loop `generate` uses (double-buffered readback, PNG encoding
/// on the rayon pool).
pub(crate) fn bench_render(
    scenario: &nekton_scenario::Scenario,
    out: &Path,
) -> anyhow::Result<Value> {
    let sim =
        nekton_sim::simulate(scenario, &|_| {}).map_err(|e| anyhow::anyhow!("scenario: {e}"))?;
    let scene = nekton_pipeline::render::scene(scenario, &sim);
    let setup = Instant::now();
    let mut renderer = nekton_renderer::Renderer::new(&scene)?;
    let setup_ms = setup.elapsed().as_secs_f64() * 1e3;
    let robot = sim
        .robots
        .first()
        .ok_or_else(|| anyhow::anyhow!("the scenario has no robot"))?;
    // The shots `generate` renders (sub-frame poses with motion blur, metering with
    // auto-exposure).
    let mut shots =
        nekton_pipeline::render::robot_shots(&scene, &sim.terrain, robot, &sim.body_from_camera, 0);
    shots.truncate(RENDER_FRAMES);
    let mut frontend = nekton_frontend::Frontend::new(
        sim.camera,
        nekton_frontend::FrontendConfig {
            tag_size_m: scenario.tags.size_m,
            ..Default::default()
        },
    )?;
    // Each frame is rendered and then run through the front-end before the next one, so that
    // both sides of the ratio see the same load on a shared machine.
    let mut timings = Vec::new();
    let mut fe_ms = Vec::new();
    for shot in &shots {
        let (timing, frame) = nekton_renderer::bench::time_frame(&mut renderer, shot)?;
        timings.push(timing);
        let rgb = image::RgbImage::from_raw(frame.rgb.width, frame.rgb.height, frame.rgb.data)
            .ok_or_else(|| anyhow::anyhow!("rendered frame has the wrong size"))?;
        let start = Instant::now();
        let grey = nekton_frontend::GrayImage::from_dynamic(&image::DynamicImage::ImageRgb8(rgb))?;
        frontend.process(&grey)?;
        fe_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let pipelined = nekton_renderer::bench::time_pipelined(
        &mut renderer,
        &shots,
        nekton_renderer::default_queue_depth(),
    )?;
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
    let row = |name: &str, v: &[f64]| json!({"name": name, "frames": v.len(), "median_ms": quantile(v, 0.5), "p95_ms": quantile(v, 0.95), "min_ms": v.first()});
    let albedo = renderer.albedo_layout();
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
                "name": "setup (device, pipelines, seabed albedo bake; once per scene)",
                "ms": setup_ms,
                "albedo_texels": albedo.size,
                "albedo_texel_m": albedo.texel_m,
                "albedo_bytes": albedo.bytes(),
            }),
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
