use super::*;
use nekton_geom::so3;

const TINY: &str = include_str!("../../../datasets/tiny.toml");

fn noiseless(mut s: Scenario) -> Scenario {
    s.imu.gyro_noise = 0.0;
    s.imu.accel_noise = 0.0;
    s.imu.gyro_walk = 0.0;
    s.imu.accel_walk = 0.0;
    s.imu.gyro_bias_init = 0.0;
    s.imu.accel_bias_init = 0.0;
    s
}

fn sim(s: &Scenario) -> Simulation {
    simulate(s, &|_| {}).unwrap()
}

/// Forward integration of IMU samples, the textbook way (what a filter does).
fn integrate(r: &RobotSim, steps: usize) -> State {
    let dt = r.trajectory.dt_ns as f64 * 1e-9;
    let s0 = r.trajectory.states[0];
    let (mut q, mut p, mut v) = (
        s0.world_from_body.rotation,
        s0.world_from_body.translation,
        s0.velocity,
    );
    for m in &r.imu[..steps] {
        let a = q * (m.accel - m.accel_bias) + vehicle::GRAVITY;
        p += v * dt + a * (0.5 * dt * dt);
        v += a * dt;
        q *= so3::exp(&((m.gyro - m.gyro_bias) * dt));
    }
    State {
        world_from_body: Pose::new(q, p),
        velocity: v,
    }
}

/// Integrating the noiseless IMU from the true initial state reproduces the ground truth.
#[test]
fn noiseless_imu_integrates_to_the_true_pose() {
    let s = noiseless(Scenario::from_toml_str(TINY).unwrap());
    let out = sim(&s);
    let r = &out.robots[0];
    let steps = 2000; // 10 s at 200 Hz
    let got = integrate(r, steps);
    let want = r.trajectory.states[steps];
    let dp = (got.world_from_body.translation - want.world_from_body.translation).norm();
    let dq = so3::log(&(got.world_from_body.rotation.inverse() * want.world_from_body.rotation))
        .norm()
        .to_degrees();
    // Issue bound: 1 cm and 0.05° after 10 s; the model makes it exact up to rounding.
    assert!(dp < 1e-6, "position error {dp} m");
    assert!(dq < 1e-6, "attitude error {dq} deg");
    // And the robot actually moved and turned.
    let travelled = (want.world_from_body.translation
        - r.trajectory.states[0].world_from_body.translation)
        .norm();
    assert!(travelled > 3.0, "moved {travelled} m");
}

/// Bias random walk: after T seconds the bias has moved with variance σ_b² T per axis, and the
/// initial bias has variance bias_init².
#[test]
fn bias_random_walk_has_the_kalibr_statistics() {
    let base = Scenario::from_toml_str(TINY).unwrap();
    let terrain = Terrain::new(&base);
    let (trajs, _) = fly(&base, &terrain, &|_| {});
    let traj = &trajs[0];
    let t_total = (traj.states.len() - 1) as f64 * traj.dt_ns as f64 * 1e-9;
    let (mut walk_sq, mut init_sq, mut count) = (0.0, 0.0, 0.0);
    for seed in 0..300 {
        let mut s = base.clone();
        s.seed = seed;
        let imu = imu::imu_samples(&s, "auv0", traj);
        let (first, last) = (imu[0].gyro_bias, imu[imu.len() - 1].gyro_bias);
        // The last sample's bias is the walk after len-1 steps.
        walk_sq += (last - first).norm_squared();
        init_sq += first.norm_squared();
        count += 3.0;
    }
    let walk_var = walk_sq / count;
    let want_walk = base.imu.gyro_walk.powi(2) * t_total;
    let init_var = init_sq / count;
    let want_init = base.imu.gyro_bias_init.powi(2);
    // 900 samples: the sample variance has a relative standard error √(2/900) ≈ 4.7%; allow 4σ.
    assert!(
        (walk_var / want_walk - 1.0).abs() < 0.19,
        "walk variance {walk_var} vs {want_walk}"
    );
    assert!(
        (init_var / want_init - 1.0).abs() < 0.19,
        "initial variance {init_var} vs {want_init}"
    );
}

#[test]
fn imu_white_noise_has_the_discretised_density() {
    let s = Scenario::from_toml_str(TINY).unwrap();
    let out = sim(&s);
    let quiet = sim(&noiseless(s.clone()));
    let (r, q) = (&out.robots[0], &quiet.robots[0]);
    let dt = r.trajectory.dt_ns as f64 * 1e-9;
    let mut sum = 0.0;
    for (a, b) in r.imu.iter().zip(&q.imu) {
        sum += (a.accel - a.accel_bias - b.accel).norm_squared();
    }
    let var = sum / (3.0 * r.imu.len() as f64);
    let want = s.imu.accel_noise.powi(2) / dt;
    // 6000 samples: relative standard error ≈ 1.8%; allow 4σ.
    assert!((var / want - 1.0).abs() < 0.08, "{var} vs {want}");
}

/// Back-projecting each label's corners with the true pose lands on the tag's true corners.
#[test]
fn labels_back_project_onto_the_true_corners() {
    let s = Scenario::from_toml_str(TINY).unwrap();
    let out = sim(&s);
    let mut checked = 0;
    for f in &out.robots[0].frames {
        let world_from_camera = f.world_from_body * out.body_from_camera;
        for l in &f.labels {
            let tag = &out.tags[l.landmark as usize];
            let tag_from_camera = tag.world_from_tag.inverse() * world_from_camera;
            let eye = tag_from_camera.translation;
            for (px, corner) in l
                .corners
                .iter()
                .zip(nekton_geom::tag::tag_corners_in_tag(tag.size_m))
            {
                let ray_c = out.camera.unproject(px).unwrap();
                let ray_t = tag_from_camera.rotation * ray_c;
                let hit = eye + ray_t * (-eye.z / ray_t.z);
                let err = (hit - corner).norm();
                assert!(
                    err < 1e-6,
                    "frame {} landmark {}: {err} m",
                    f.t_ns,
                    l.landmark
                );
                checked += 1;
            }
            // Not hidden by the seabed: at least the scenario's share of the in-image part.
            assert!(
                l.visible_fraction / l.in_image_fraction >= s.camera.min_visible_fraction - 1e-12
            );
        }
    }
    assert!(checked > 100, "tiny sees tags: {checked} corners checked");
}

/// Whole tags have every corner in the image and `in_image_fraction` 1; tags cut by the image
/// edge are labelled too, with some corner outside and a fraction in (0, 1) that matches the
/// share of a fine grid of points on the tag that lands in the image.
#[test]
fn whole_and_edge_tags_are_labelled_with_their_in_image_fraction() {
    let s = Scenario::from_toml_str(TINY).unwrap();
    let out = sim(&s);
    let frames = &out.robots[0].frames;
    let whole: usize = frames
        .iter()
        .flat_map(|f| &f.labels)
        .filter(|l| l.in_image_fraction == 1.0)
        .count();
    let mean = whole as f64 / frames.len() as f64;
    assert!(
        mean > 0.5,
        "tiny sees whole tags in most frames: mean {mean}"
    );
    let mut cut = 0;
    for f in frames {
        let world_from_camera = f.world_from_body * out.body_from_camera;
        let camera_from_world = world_from_camera.inverse();
        for l in &f.labels {
            let in_image = l
                .corners
                .iter()
                .filter(|c| out.camera.in_image(c, 0.0))
                .count();
            assert!(l.distance_m > 1.5 && l.distance_m < 6.0, "{}", l.distance_m);
            if l.in_image_fraction == 1.0 {
                assert_eq!(in_image, 4, "a whole tag has its corners in the image");
                continue;
            }
            assert!(in_image < 4 && l.in_image_fraction > 0.0 && l.in_image_fraction < 1.0);
            assert!(l.visible_fraction <= l.in_image_fraction);
            // The clipped outline against a 40 × 40 grid of the tag's points.
            let tag = &out.tags[l.landmark as usize];
            let camera_from_tag = camera_from_world * tag.world_from_tag;
            let n = 40;
            let half = tag.size_m / 2.0;
            let inside = (0..n * n)
                .filter(|i| {
                    let u = ((i % n) as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                    let v = ((i / n) as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                    let p = camera_from_tag.transform_point(&Vector3::new(u * half, v * half, 0.0));
                    out.camera
                        .project(&p)
                        .is_some_and(|px| out.camera.in_image(&px, 0.0))
                })
                .count();
            let grid = inside as f64 / (n * n) as f64;
            // The grid's cells straddling the image edge: one cell row's worth, 1/40 per side.
            assert!(
                (grid - l.in_image_fraction).abs() < 0.05,
                "landmark {} at {}: grid {grid} vs clipped {}",
                l.landmark,
                f.t_ns,
                l.in_image_fraction
            );
            cut += 1;
        }
        assert!(
            f.labels.len() < out.tags.len() / 2,
            "not every tag is seen at once"
        );
    }
    assert!(cut > 10, "tiny's edges cut tags: {cut} labels");
}

#[test]
fn vehicle_keeps_its_altitude_and_its_limits() {
    let s = Scenario::from_toml_str(include_str!("../../../datasets/two-auvs.toml")).unwrap();
    let out = sim(&s);
    for r in &out.robots {
        let tr = &r.trajectory;
        for (k, st) in tr.states.iter().enumerate() {
            let p = st.world_from_body.translation;
            let t = k as f64 * tr.dt_ns as f64 * 1e-9;
            if t > 30.0 {
                let alt = p.z - out.terrain.height(p.x, p.y);
                assert!((alt - 2.5).abs() < 0.4, "{} t={t}: altitude {alt}", r.name);
            }
            assert!(out.terrain.contains(p.x, p.y), "{} over the seabed", r.name);
        }
        for w in &tr.omega_body {
            assert!(w.norm() < 0.35, "turn rate bounded: {w}");
        }
        for a in &tr.accel_world {
            assert!(a.norm() < 0.2, "acceleration bounded: {a}");
        }
    }
}

#[test]
fn links_follow_range_and_loss() {
    let s = Scenario::from_toml_str(include_str!("../../../datasets/two-auvs.toml")).unwrap();
    let out = sim(&s);
    // 61 slots (t = 0..=60 s) × 2 ordered pairs.
    assert_eq!(out.links.len(), 61 * 2);
    for l in &out.links {
        let a = out.robots[l.from]
            .trajectory
            .state_at(l.t_ns)
            .world_from_body
            .translation;
        let b = out.robots[l.to]
            .trajectory
            .state_at(l.t_ns)
            .world_from_body
            .translation;
        assert!(((a - b).norm() - l.range_m).abs() < 1e-9);
        assert!((l.strength - links::strength(&s, l.range_m)).abs() < 1e-15);
    }
    // Delivery rate ≈ (1 − loss) · D over many draws.
    let mut rng = s.rng("test.links");
    let positions = [Vector3::zeros(), Vector3::new(25.0, 0.0, 0.0)];
    let n = 20_000;
    let delivered = (0..n)
        .filter(|_| links::slot(&s, &mut rng, 0, &positions)[0].delivered)
        .count() as f64
        / f64::from(n);
    let want = 0.9 * 0.5;
    assert!((delivered - want).abs() < 0.015, "{delivered} vs {want}");
}

fn formation_scenario(range_m: f64) -> Scenario {
    Scenario::from_toml_str(&format!(
        r#"
duration_s = 60.0
[comm]
range_m = {range_m}
falloff_m = 0.01
packet_loss = 0.0
slot_s = 0.5
[formation]
enabled = true
gain = 0.2
[[robot]]
name = "lead"
start = [-15.0, -4.0, -7.0, 0.0]
path = "waypoints"
waypoints = [[15.0, -4.0, -7.0]]
formation_offset_m = [0.0, 0.0, 0.0]
[[robot]]
name = "wing"
start = [-16.5, 0.0, -7.0, 0.0]
path = "waypoints"
waypoints = [[15.0, 0.0, -7.0]]
formation_offset_m = [0.0, 4.0, 0.0]
"#
    ))
    .unwrap()
}

fn offset_error(out: &Simulation, k: usize) -> f64 {
    let a = out.robots[0].trajectory.states[k]
        .world_from_body
        .translation
        .xy();
    let b = out.robots[1].trajectory.states[k]
        .world_from_body
        .translation
        .xy();
    (b - a - Vector2::new(0.0, 4.0)).norm()
}

#[test]
fn formation_converges_when_links_are_delivered() {
    let out = sim(&formation_scenario(1e4));
    assert!(
        out.links.iter().all(|l| l.delivered),
        "links always delivered"
    );
    let k_end = out.robots[0].trajectory.states.len() - 1;
    let (start, end) = (offset_error(&out, 0), offset_error(&out, k_end));
    assert!((start - 1.5).abs() < 1e-9);
    assert!(end < 0.15, "offset error {start} m -> {end} m");
}

#[test]
fn formation_without_links_is_free_flight() {
    let coupled = sim(&formation_scenario(0.1));
    assert!(
        coupled.links.iter().all(|l| !l.delivered),
        "links never delivered"
    );
    let mut free = formation_scenario(0.1);
    free.formation.enabled = false;
    let free = sim(&free);
    for (a, b) in coupled.robots.iter().zip(&free.robots) {
        assert_eq!(
            a.trajectory.states, b.trajectory.states,
            "{} follows its own path",
            a.name
        );
    }
    let k_end = free.robots[0].trajectory.states.len() - 1;
    assert!(
        offset_error(&free, k_end) > 1.4,
        "without coupling the along-track gap stays"
    );
}

#[test]
fn simulation_is_deterministic() {
    let s = Scenario::from_toml_str(TINY).unwrap();
    let (a, b) = (sim(&s), sim(&s));
    assert_eq!(a.tags, b.tags);
    assert_eq!(a.robots[0].imu, b.robots[0].imu);
    assert_eq!(a.robots[0].frames, b.robots[0].frames);
}

#[test]
fn starting_inside_the_seabed_is_an_error() {
    let mut s = Scenario::from_toml_str(TINY).unwrap();
    let terrain = Terrain::new(&s);
    let floor = terrain.height(s.robots[0].start[0], s.robots[0].start[1]);
    s.robots[0].start[2] = floor - 0.01;
    let e = simulate(&s, &|_| {}).unwrap_err().to_string();
    assert!(
        e.starts_with("robot[0].start z = ") && e.contains("below the seabed"),
        "{e}"
    );
}
