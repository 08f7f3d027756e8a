//! `nekton generate`: scenario → simulation → DATASET/ (written atomically).

use std::path::Path;

use anyhow::Context as _;
use nekton_dataset::{
    CameraFrameRow, CameraSensor, DatasetManifest, DatasetWriter, DepthRow, GroundTruthRow, ImuRow,
    ImuSensor, LandmarkId, LandmarkRow, LinkRow, Nanos, TagId, TumRow, VisibleRow,
};
use nekton_scenario::Scenario;
use nekton_sim::{RobotSim, Simulation};

use crate::error::bad_input;
use crate::observer::Observer;
use crate::render::image_name;
use crate::text::count;

/// What `generate` reports when it is done.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Robots simulated.
    pub robots: usize,
    /// Camera frames, all robots.
    pub frames: usize,
    /// Tags on the seabed.
    pub tags: usize,
    /// Labelled (visible) tags per frame, mean.
    pub mean_tags_per_frame: f64,
    /// Link slots whose packet was delivered, all directed pairs.
    pub links_delivered: usize,
    /// Link slots, all directed pairs.
    pub links_total: usize,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}, {}, {}, {:.2} tags per frame, {}/{} delivered",
            count(self.robots, "robot"),
            count(self.frames, "frame"),
            count(self.tags, "tag"),
            self.mean_tags_per_frame,
            self.links_delivered,
            count(self.links_total, "link slot")
        )
    }
}

/// Simulates `scenario` and writes its DATASET/ to `out` (which must not exist unless
/// `force`; it is written under a temporary name and renamed when complete), with rendered
/// camera images unless `images` is false (everything else is written either way). Rendering
/// needs a graphics adapter (a GPU, or Mesa's lavapipe on the CPU).
pub fn generate(
    scenario: &Scenario,
    out: &Path,
    force: bool,
    images: bool,
    observer: &dyn Observer,
) -> crate::Result<Summary> {
    Ok(generate_checked(scenario, out, force, images, observer)?)
}

fn generate_checked(
    scenario: &Scenario,
    out: &Path,
    force: bool,
    images: bool,
    observer: &dyn Observer,
) -> anyhow::Result<Summary> {
    // Fail on an existing destination before spending time simulating.
    let mut writer = DatasetWriter::create(out, force).map_err(bad_input)?;
    let mut sim = nekton_sim::simulate(scenario, &|f| observer.progress("simulate", f))
        .map_err(|e| bad_input(anyhow::anyhow!("scenario: {e}")))?;
    observer.done("simulate");
    if !images && !scenario.effects.is_clean() {
        observer.warning(
            "the scenario's [effects] act on the images only: without them the labels are those of clean water",
        );
    }
    if images {
        crate::render::render_images(&mut writer, scenario, &mut sim, observer)?;
    }
    write_dataset(&mut writer, scenario, &sim)
        .with_context(|| format!("writing {}", writer.staging_path().display()))?;
    let manifest = DatasetManifest {
        scenario: scenario.name.clone(),
        robots: scenario.robots.iter().map(|r| r.name.clone()).collect(),
        generator: format!("nekton {}", env!("CARGO_PKG_VERSION")),
    };
    writer
        .finish(&manifest)
        .with_context(|| format!("finishing {}", out.display()))?;
    Ok(summarise(&sim))
}

fn summarise(sim: &Simulation) -> Summary {
    let frames: usize = sim.robots.iter().map(|r| r.frames.len()).sum();
    let labels: usize = sim
        .robots
        .iter()
        .flat_map(|r| &r.frames)
        .map(|f| f.labels.len())
        .sum();
    Summary {
        robots: sim.robots.len(),
        frames,
        tags: sim.tags.len(),
        mean_tags_per_frame: if frames == 0 {
            0.0
        } else {
            labels as f64 / frames as f64
        },
        links_delivered: sim.links.iter().filter(|l| l.delivered).count(),
        links_total: sim.links.len(),
    }
}

fn write_dataset(w: &mut DatasetWriter, s: &Scenario, sim: &Simulation) -> anyhow::Result<()> {
    w.write_scenario_toml(&s.to_toml_string()?)?;
    let landmarks: Vec<LandmarkRow> = sim
        .tags
        .iter()
        .map(|t| LandmarkRow {
            landmark: LandmarkId(t.landmark),
            tag_id: TagId(t.tag_id),
            size_m: t.size_m,
            world_from_tag: t.world_from_tag.to_isometry(),
        })
        .collect();
    w.write_landmarks(&landmarks)?;
    let links: Vec<LinkRow> = sim
        .links
        .iter()
        .map(|l| LinkRow {
            timestamp: Nanos(l.t_ns),
            from: sim.robots[l.from].name.clone(),
            to: sim.robots[l.to].name.clone(),
            range_m: l.range_m,
            strength: l.strength,
            delivered: l.delivered,
        })
        .collect();
    w.write_links(&links)?;
    for robot in &sim.robots {
        write_robot(w, s, sim, robot)?;
    }
    Ok(())
}

fn write_robot(
    w: &mut DatasetWriter,
    s: &Scenario,
    sim: &Simulation,
    r: &RobotSim,
) -> anyhow::Result<()> {
    let name = r.name.as_str();
    let cam = &sim.camera;
    w.write_camera_sensor(
        name,
        &CameraSensor {
            comment: format!(
                "{name} downward camera (nekton generate, scenario {})",
                s.name
            ),
            body_from_sensor: sim.body_from_camera.to_matrix4(),
            rate_hz: s.camera.rate_hz,
            resolution: [cam.width, cam.height],
            intrinsics: [cam.fx, cam.fy, cam.cx, cam.cy],
            distortion_coefficients: cam.distortion(),
        },
    )?;
    let frames: Vec<CameraFrameRow> = r
        .frames
        .iter()
        .map(|f| CameraFrameRow {
            timestamp: Nanos(f.t_ns),
            filename: image_name(f.t_ns),
        })
        .collect();
    w.write_camera_frames(name, &frames)?;
    w.write_imu_sensor(
        name,
        &ImuSensor {
            comment: format!("{name} IMU (body frame B)"),
            body_from_sensor: nalgebra::Matrix4::identity(),
            rate_hz: s.imu.rate_hz,
            gyroscope_noise_density: s.imu.gyro_noise,
            gyroscope_random_walk: s.imu.gyro_walk,
            accelerometer_noise_density: s.imu.accel_noise,
            accelerometer_random_walk: s.imu.accel_walk,
            gyroscope_bias_init_sigma: Some(s.imu.gyro_bias_init),
            accelerometer_bias_init_sigma: Some(s.imu.accel_bias_init),
        },
    )?;
    w.write_depth_sensor(
        name,
        &nekton_dataset::DepthSensor {
            comment: format!("{name} depth (pressure), positive down from the surface"),
            rate_hz: s.depth.rate_hz,
            noise_std_m: s.depth.noise_m,
        },
    )?;
    let imu: Vec<ImuRow> = r
        .imu
        .iter()
        .map(|m| ImuRow {
            timestamp: Nanos(m.t_ns),
            gyro: m.gyro,
            accel: m.accel,
        })
        .collect();
    w.write_imu(name, &imu)?;
    let depth: Vec<DepthRow> = r
        .depth
        .iter()
        .map(|&(t, d)| DepthRow {
            timestamp: Nanos(t),
            depth_m: d,
        })
        .collect();
    w.write_depth(name, &depth)?;
    let gt: Vec<GroundTruthRow> = r
        .trajectory
        .states
        .iter()
        .zip(&r.imu)
        .map(|(st, m)| GroundTruthRow {
            timestamp: Nanos(m.t_ns),
            world_from_body: st.world_from_body.to_isometry(),
            velocity: st.velocity,
            gyro_bias: m.gyro_bias,
            accel_bias: m.accel_bias,
        })
        .collect();
    w.write_groundtruth(name, &gt)?;
    let tum: Vec<TumRow> = r
        .frames
        .iter()
        .map(|f| TumRow {
            timestamp: Nanos(f.t_ns),
            world_from_body: f.world_from_body.to_isometry(),
        })
        .collect();
    w.write_groundtruth_tum(name, &tum)?;
    let visible: Vec<VisibleRow> = r
        .frames
        .iter()
        .flat_map(|f| {
            f.labels.iter().map(move |l| VisibleRow {
                timestamp: Nanos(f.t_ns),
                landmark: LandmarkId(l.landmark),
                tag_id: TagId(l.tag_id),
                corners: l.corners,
                distance_m: l.distance_m,
                visible_fraction: l.visible_fraction,
                in_image_fraction: l.in_image_fraction,
            })
        })
        .collect();
    w.write_visible_labels(name, &visible)?;
    Ok(())
}
