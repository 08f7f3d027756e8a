use super::*;

/// A minimal valid scenario: one robot, everything else default.
const MINIMAL: &str = r#"
[[robot]]
name = "auv0"
start = [0.0, 0.0, -5.0, 0.0]
"#;

fn with(extra_top: &str) -> String {
    format!("{extra_top}\n{MINIMAL}")
}

fn err(text: &str) -> String {
    match Scenario::from_toml_str(text) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn minimal_scenario_gets_documented_defaults() {
    let s = Scenario::from_toml_str(MINIMAL).unwrap();
    assert_eq!(s.duration_s, 60.0);
    assert_eq!(s.seabed.size_m, [40.0, 40.0]);
    assert_eq!(
        s.water.jerlov,
        Some(Jerlov::II),
        "water defaults to Jerlov II"
    );
    assert_eq!(s.camera.width, 640);
    assert_eq!(s.imu.rate_hz, 200.0);
    assert_eq!(s.tags.family, TagFamily::Tag36h11);
    assert_eq!(s.comm.max_message_bytes, 192);
    let r = &s.robots[0];
    assert_eq!(
        (r.path, r.speed_mps, r.altitude_m),
        (PathKind::Lawnmower, 0.4, 2.5)
    );
    assert_eq!(r.formation_offset_m, Some([0.0, 0.0, 0.0]));
}

#[test]
fn shipped_scenarios_are_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            names.push((s.name.clone(), s.robots.len()));
        }
    }
    names.sort();
    assert_eq!(
        names,
        [
            ("aliased".to_owned(), 2),
            ("aliased-strip".to_owned(), 2),
            ("demo".to_owned(), 3),
            ("formation".to_owned(), 3),
            ("four-auvs-reuse".to_owned(), 4),
            ("long-survey".to_owned(), 1),
            ("team-8".to_owned(), 8),
            ("tiny".to_owned(), 1),
            ("two-auvs".to_owned(), 2)
        ]
    );
    // The scale benchmarks (issue 13): an hour alone and half an hour as eight, every tag36h11
    // id reused many times.
    for (name, duration) in [("long-survey", 3600.0), ("team-8", 1800.0)] {
        let s = Scenario::load(&dir.join(format!("{name}.toml"))).unwrap();
        assert_eq!(s.duration_s, duration, "{name}");
        assert!(
            s.tags.id_pool == 587 && s.tags.count >= 4 * s.tags.id_pool,
            "{name}"
        );
    }
    let reuse = Scenario::load(&dir.join("four-auvs-reuse.toml")).unwrap();
    assert_eq!(reuse.tags.count, 3 * reuse.tags.id_pool, "ids reused 3x");
    assert_eq!(reuse.comm.packet_loss, 0.25);
    // The demo shows what the product is for: a team, ambiguous ids, a lossy network.
    let demo = Scenario::load(&dir.join("demo.toml")).unwrap();
    assert!(demo.robots.len() >= 2);
    assert_eq!(demo.tags.count, 3 * demo.tags.id_pool, "ids reused 3x");
    assert_eq!(demo.comm.packet_loss, 0.3);
}

#[test]
fn resolved_toml_round_trips() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets");
    for name in [
        "tiny.toml",
        "two-auvs.toml",
        "four-auvs-reuse.toml",
        "demo.toml",
    ] {
        let s = Scenario::load(&dir.join(name)).unwrap();
        let text = s.to_toml_string().unwrap();
        let back = Scenario::from_toml_str(&text).unwrap();
        assert_eq!(s, back, "{name} changed on a round trip through TOML");
    }
}

#[test]
fn integers_are_accepted_for_float_keys() {
    let s = Scenario::from_toml_str(&with("duration_s = 30")).unwrap();
    assert_eq!(s.duration_s, 30.0);
}

#[test]
fn unknown_keys_are_errors_with_location() {
    let e = err(&format!("{MINIMAL}\n[camera]\nhfov = 80.0\n"));
    assert!(e.contains("unknown field `hfov`"), "{e}");
    assert!(e.starts_with("7:1:"), "location of the key: {e}");
    let e = err(&with("colour = 1"));
    assert!(e.contains("unknown field `colour`"), "{e}");
    let e = err(&format!("{MINIMAL}\nspeed = 3\n"));
    assert!(
        e.contains("unknown field `speed`"),
        "robot table keys are checked: {e}"
    );
}

#[test]
fn errors_are_one_line() {
    for text in ["x = [", "[camera]\nwidth = \"wide\"\n", "duration_s = -1\n"] {
        let e = err(&with(text));
        assert!(!e.contains('\n'), "multi-line error: {e:?}");
    }
}

#[test]
fn type_errors_name_the_position() {
    let e = err(&format!("[camera]\nwidth = \"wide\"\n{MINIMAL}"));
    assert!(e.starts_with("2:9:"), "{e}");
    assert!(e.contains("invalid type"), "{e}");
}

#[test]
fn range_errors_name_field_and_range() {
    let cases = [
        (
            "[camera]\nhfov_deg = 190",
            "camera.hfov_deg = 190: must be in (10, 170)",
        ),
        ("duration_s = 0", "duration_s = 0: must be in (0, 3600]"),
        ("duration_s = nan", "duration_s = NaN: must be in (0, 3600]"),
        (
            "[seabed]\nsize_m = [40.0, -1.0]",
            "seabed.size_m[1] = -1: must be in (0, 10000]",
        ),
        (
            "[seabed]\nrelief_m = 20.0",
            "seabed.relief_m = 20: must be in [0, 10)",
        ),
        (
            "[camera]\nwidth = 8",
            "camera.width = 8: must be in [16, 8192]",
        ),
        (
            "[camera]\nrate_hz = 0",
            "camera.rate_hz = 0: must be in (0, 100]",
        ),
        (
            "[imu]\nrate_hz = 5",
            "imu.rate_hz = 5: must be in [10, 2000]",
        ),
        (
            "[imu]\ngyro_noise = -1e-3",
            "imu.gyro_noise = -0.001: must be in [0, 1)",
        ),
        (
            "[depth]\nnoise_m = -0.1",
            "depth.noise_m = -0.1: must be in [0, 10)",
        ),
        (
            "[tags]\nsize_m = -0.25",
            "tags.size_m = -0.25: must be in [0.02, 5]",
        ),
        (
            "[tags]\nid_pool = 600",
            "tags.id_pool = 600: must be in [1, 587]",
        ),
        (
            "[comm]\npacket_loss = 1.0",
            "comm.packet_loss = 1: must be in [0, 1)",
        ),
        (
            "[comm]\nmax_message_bytes = 8",
            "comm.max_message_bytes = 8: must be in [16, 65535]",
        ),
        (
            "[disturbance]\ncurrent_mps = 3",
            "disturbance.current_mps = 3: must be in [0, 2]",
        ),
        (
            "[formation]\ngain = -1",
            "formation.gain = -1: must be in [0, 10]",
        ),
        (
            "[camera]\ndistortion = [0.0, 0.0, 0.2, 0.0]",
            "camera.distortion[2] = 0.2",
        ),
    ];
    for (text, want) in cases {
        let e = err(&with(text));
        assert!(e.contains(want), "for {text:?}: got {e:?}, want {want:?}");
    }
}

#[test]
fn folding_distortion_is_rejected() {
    let e = err(&with("[camera]\ndistortion = [-0.6, 0.0, 0.0, 0.0]"));
    assert!(
        e.contains("camera.distortion") && e.contains("folds back"),
        "{e}"
    );
    // Barrel distortion of a real wide lens is fine.
    Scenario::from_toml_str(&with(
        "[camera]\ndistortion = [-0.28, 0.07, 0.001, -0.0005]",
    ))
    .unwrap();
}

#[test]
fn water_is_a_preset_or_all_explicit() {
    let explicit = "[water]\nattenuation_per_m = [0.4, 0.1, 0.08]\nbackscatter_per_m = [0.3, 0.1, 0.05]\nveiling_light = [0.05, 0.2, 0.3]";
    let s = Scenario::from_toml_str(&with(explicit)).unwrap();
    assert_eq!(
        s.water.jerlov, None,
        "explicit water does not get the preset default"
    );
    let e = err(&with("[water]\nattenuation_per_m = [0.4, 0.1, 0.08]"));
    assert!(e.contains("water.backscatter_per_m is missing"), "{e}");
    let e = err(&with(&format!("{explicit}\njerlov = \"II\"")));
    assert!(e.contains("water.jerlov is given together"), "{e}");
    let e = err(&with("[water]\njerlov = \"IV\""));
    assert!(e.contains("unknown variant `IV`"), "{e}");
    let s = Scenario::from_toml_str(&with("[water]\njerlov = \"3C\"")).unwrap();
    assert_eq!(s.water.jerlov, Some(Jerlov::C3));
}

#[test]
fn too_many_tags_for_the_spacing_is_an_error() {
    let e = err(&with("[tags]\ncount = 5000\nid_pool = 100"));
    assert!(e.contains("tags.count = 5000: more tags than fit"), "{e}");
    let e = err(&with(
        "[tags]\ncount = 800\nlayout = \"grid\"\nmin_spacing_m = 1.5",
    ));
    assert!(
        e.contains("at most 676 for layout Grid"),
        "26 x 26 grid: {e}"
    );
    let e = err(&with("[tags]\nmin_spacing_m = 0.3"));
    assert!(
        e.contains("tags.min_spacing_m = 0.3: must be at least 0.4419"),
        "{e}"
    );
}

#[test]
fn robots_are_checked() {
    let e = err("duration_s = 10");
    assert!(e.contains("robot is missing"), "{e}");
    let robot = |body: &str| format!("[[robot]]\nname = \"auv0\"\n{body}\n");
    let cases = [
        (
            "start = [0.0, 0.0, -12.0, 0.0]",
            "robot[0].start z = -12: at or below the seabed",
        ),
        (
            "start = [0.0, 0.0, 1.0, 0.0]",
            "robot[0].start z = 1: above the water surface",
        ),
        (
            "start = [30.0, 0.0, -5.0, 0.0]",
            "robot[0].start start (30.000, 0.000) is outside",
        ),
        (
            "start = [0.0, 0.0, -5.0, 0.0]\nspeed_mps = 0",
            "robot[0].speed_mps = 0",
        ),
        (
            "start = [0.0, 0.0, -5.0, 0.0]\npath = \"waypoints\"",
            "robot[0].waypoints is missing",
        ),
        (
            "start = [0.0, 0.0, -5.0, 0.0]\nwaypoints = [[1.0, 1.0, -5.0]]",
            "robot[0].waypoints is only allowed with path = \"waypoints\"",
        ),
        (
            "start = [0.0, 0.0, -5.0, 0.0]\npath = \"waypoints\"\nwaypoints = [[1.0, 1.0, -11.0]]",
            "robot[0].waypoints[0] z = -11",
        ),
        (
            "start = [10.0, 0.0, -5.0, 0.0]\nlane_length_m = 15.0",
            "robot[0].path the lawnmower area reaches (25.000, 0.000) is outside",
        ),
        (
            "start = [0.0, 12.0, -5.0, 0.0]\npath = \"circle\"\nradius_m = 5.0",
            "robot[0].radius_m = 5: the circle around (0.000, 17.000) leaves the seabed",
        ),
        (
            "start = [0.0, 0.0, -5.0, 0.0]\naltitude_m = 0.1",
            "robot[0].altitude_m = 0.1",
        ),
        ("start = [0.0, 0.0]", "invalid length 2"),
    ];
    for (body, want) in cases {
        let e = err(&robot(body));
        assert!(e.contains(want), "for {body:?}: got {e:?}, want {want:?}");
    }
    let e = err(&format!("{MINIMAL}{MINIMAL}"));
    assert!(
        e.contains("robot[1].name = \"auv0\": already used by robot[0]"),
        "{e}"
    );
    let e = err("[[robot]]\nname = \"map\"\nstart = [0.0, 0.0, -5.0, 0.0]");
    assert!(e.contains("robot[0].name = \"map\""), "{e}");
    let e = err("[[robot]]\nname = \"a/b\"\nstart = [0.0, 0.0, -5.0, 0.0]");
    assert!(e.contains("robot[0].name = \"a/b\""), "{e}");
    let e = err("[[robot]]\nstart = [0.0, 0.0, -5.0, 0.0]");
    assert!(e.contains("missing field `name`"), "{e}");
}

#[test]
fn formation_offsets_default_to_start_differences() {
    let text = "[[robot]]\nname = \"a\"\nstart = [1.0, 2.0, -5.0, 0.0]\n\
                [[robot]]\nname = \"b\"\nstart = [4.0, 0.0, -6.0, 0.0]\n\
                [[robot]]\nname = \"c\"\nstart = [0.0, 0.0, -5.0, 0.0]\nformation_offset_m = [9.0, 0.0, 0.0]\n";
    let s = Scenario::from_toml_str(text).unwrap();
    assert_eq!(s.robots[1].formation_offset_m, Some([3.0, -2.0, -1.0]));
    assert_eq!(
        s.robots[2].formation_offset_m,
        Some([9.0, 0.0, 0.0]),
        "explicit kept"
    );
}

#[test]
fn effects_are_off_unless_asked_for_and_left_out_of_a_clean_scenarios_toml() {
    let clean = Scenario::from_toml_str(MINIMAL).unwrap();
    assert!(clean.effects.is_clean());
    let text = clean.to_toml_string().unwrap();
    assert!(!text.contains("effects"), "{text}");
    // An empty sub-table turns an effect on at its documented defaults, and round-trips.
    let s = Scenario::from_toml_str(&format!(
        "{MINIMAL}\n[effects.caustics]\n[effects.fouling]\n"
    ))
    .unwrap();
    assert_eq!(s.effects.caustics, Some(schema::Caustics::default()));
    assert_eq!(s.effects.fouling, Some(schema::Fouling::default()));
    assert_eq!(s.effects.marine_snow, None);
    let again = Scenario::from_toml_str(&s.to_toml_string().unwrap()).unwrap();
    assert_eq!(again, s);
    let d = schema::Caustics::default();
    assert_eq!(
        (d.sun_elevation_deg, d.wave_amplitude_m, d.wavelength_m),
        (60.0, 0.02, 1.0)
    );
    let e = err(&format!(
        "{MINIMAL}\n[effects.caustics]\nwave_amplitude_m = 0.5\n"
    ));
    assert!(e.contains("effects.caustics.wave_amplitude_m = 0.5"), "{e}");
    let e = err(&format!(
        "{MINIMAL}\n[effects.auto_exposure]\nmax_gain = 0.5\n"
    ));
    assert!(e.contains("effects.auto_exposure.max_gain"), "{e}");
}
