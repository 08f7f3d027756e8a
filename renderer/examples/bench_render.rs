//! Times render, readback and PNG encoding per 640x480 frame on this machine's adapter:
//! `cargo run --release -p nekton-renderer --example bench_render [mesh_step_m] [supersample]
//! [seabed_side_m]` (defaults 0.25, 1, 40), with the minimum as well as the median (the minimum
//! is the steadier number on a loaded machine).
#![allow(clippy::print_stdout)]

use nalgebra::Vector3;
use nekton_geom::{PinholeRadtan, Pose, body_from_camera_down};
use nekton_renderer::{Renderer, Scene, SeabedMesh, Shot, bench};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let step: f64 = args.get(1).map_or(Ok(0.25), |s| s.parse())?;
    let supersample: u32 = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let half = args.get(3).map_or(Ok(40.0), |s| s.parse::<f64>())? / 2.0;
    // A whole number of steps, saturating for absurd arguments (then the mesh cannot be made).
    #[allow(clippy::cast_possible_truncation)]
    let n = (2.0 * half / step).ceil() as u32;
    let coord = |k: u32| -half + 2.0 * half * f64::from(k) / f64::from(n);
    let mut mesh = SeabedMesh::default();
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (coord(i), coord(j));
            mesh.vertices
                .push([x, y, -10.0 + 0.2 * (0.4 * x).sin() * (0.3 * y).cos()]);
        }
    }
    for j in 0..n {
        for i in 0..n {
            let at = |i: u32, j: u32| j * (n + 1) + i;
            mesh.triangles
                .push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            mesh.triangles
                .push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    let triangles = mesh.triangles.len();
    let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [-0.1, 0.01, 0.0, 0.0]);
    let mut scene = Scene::new(camera, mesh);
    scene.supersample = supersample;
    let start = std::time::Instant::now();
    let mut renderer = Renderer::new(&scene)?;
    let setup_ms = start.elapsed().as_secs_f64() * 1e3;
    let albedo = *renderer.albedo_layout();
    let poses: Vec<Shot> = (0..30u32)
        .map(|k| {
            let t = Vector3::new(-0.4 * half + 0.02 * half * f64::from(k), 0.0, -7.5);
            let pose = Pose::from_translation(t) * body_from_camera_down(Vector3::zeros());
            Shot::still(pose, u64::from(k))
        })
        .collect();
    bench::time_frames(&mut renderer, &poses[..3])?; // warm-up
    let cpu_start = process_cpu_s();
    let timings = bench::time_frames(&mut renderer, &poses)?;
    let cpu_ms = process_cpu_s()
        .zip(cpu_start)
        .map(|(b, a)| 1e3 * (b - a) / poses.len() as f64);
    let median = |f: &dyn Fn(&bench::FrameTiming) -> f64| {
        let mut v: Vec<f64> = timings.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        format!("{:.1} (min {:.1})", v[v.len() / 2], v[0])
    };
    let streamed = bench::time_pipelined(
        &mut renderer,
        &poses,
        nekton_renderer::default_queue_depth(),
    )?
    .ms_per_frame();
    println!(
        "{} | {triangles} triangles, supersample {supersample}, scene {:?}, albedo {:?} texels of {:.1} mm ({:.0} MB), setup {setup_ms:.0} ms | median ms: render {}, readback {}, encode {}, total {} | CPU {:.1} ms/frame (all threads) | pipelined {streamed:.1} ms/frame",
        renderer.adapter_name(),
        renderer.scene_size(),
        albedo.size,
        albedo.texel_m * 1e3,
        albedo.bytes() as f64 / 1e6,
        median(&|t| t.render_ms),
        median(&|t| t.readback_ms),
        median(&|t| t.encode_ms),
        median(&|t| t.total_ms()),
        cpu_ms.unwrap_or(f64::NAN),
    );
    Ok(())
}

/// CPU time of this process, all threads, seconds (Linux `/proc/self/stat`; 10 ms ticks): a
/// per-frame cost that other processes' load inflates far less than wall-clock time.
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
