//! One process per robot over Zenoh, end to end: `nekton run --transport zenoh` against the
//! in-process team, and the faults (a node killed, one started late, two teams on one
//! network, strangers and corrupted packets). Every node listens on 127.0.0.1 only, and every
//! test stops by itself (the nodes' sync and startup timeouts bound each wait).
#![cfg(feature = "zenoh")]
#![allow(clippy::unwrap_used)]

mod common;

use std::io::{BufRead as _, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::ok;
use nekton_dataset::ResultsDir;
use nekton_pipeline::node::{Envelope, EnvelopeKind, Transport as _};
use nekton_pipeline::zenoh_transport::{ZenohSettings, ZenohTransport};

/// A scenario of datasets/ generated without images into `dir`.
fn dataset(dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    ok(&[
        "generate",
        &format!("datasets/{name}.toml"),
        "--out",
        out.to_str().unwrap(),
        "--no-images",
    ]);
    out
}

/// The joint ATE (SE(3)-aligned RMSE) of `results` of `ds`, evaluated into `out`.
fn joint_ate(ds: &Path, results: &Path, out: &Path) -> f64 {
    let e = nekton_pipeline::evaluate(ds, &[results.to_path_buf()], out).unwrap();
    e.runs[0].1.joint.ate_se3.as_ref().unwrap().stats.rmse
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn endpoint(p: u16) -> String {
    format!("tcp/127.0.0.1:{p}")
}

/// `nekton node` for `robot` of `ds`, listening on `port` and connecting to `peers`.
fn spawn_node(
    ds: &Path,
    out: &Path,
    robot: &str,
    team: &str,
    port: u16,
    peers: &[u16],
    extra: &[&str],
) -> Child {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_nekton"));
    cmd.arg("node")
        .arg(ds)
        .args(["--robot", robot, "--team", team, "--loopback-only"])
        .args(["--frontend", "labels"])
        .arg("--out")
        .arg(out)
        .args(["--listen", &endpoint(port)])
        .args(extra);
    for p in peers {
        cmd.args(["--connect", &endpoint(*p)]);
    }
    cmd.stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The two text files have the same lines and fields, numbers within `tol` (absolute, or
/// relative to the larger), everything else equal.
fn same_numbers(a: &Path, b: &Path, tol: f64) {
    let (ta, tb) = (
        std::fs::read_to_string(a).unwrap(),
        std::fs::read_to_string(b).unwrap(),
    );
    assert_eq!(ta.lines().count(), tb.lines().count(), "{}", a.display());
    for (k, (la, lb)) in ta.lines().zip(tb.lines()).enumerate() {
        let split = |l: &str| -> Vec<String> { l.split([',', ' ']).map(str::to_owned).collect() };
        let (fa, fb) = (split(la), split(lb));
        assert_eq!(fa.len(), fb.len(), "{}:{}", a.display(), k + 1);
        for (x, y) in fa.iter().zip(&fb) {
            match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(u), Ok(v)) => assert!(
                    (u - v).abs() <= tol * u.abs().max(v.abs()).max(1.0),
                    "{}:{}: {u} vs {v}",
                    a.display(),
                    k + 1
                ),
                _ => assert_eq!(x, y, "{}:{}", a.display(), k + 1),
            }
        }
    }
}

fn node_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("node.json")).unwrap()).unwrap()
}

#[test]
fn three_nodes_over_zenoh_give_the_in_process_team() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), "demo");
    let (one, many) = (dir.path().join("one"), dir.path().join("many"));
    let s = |p: &Path| p.to_str().unwrap().to_owned();
    ok(&["run", &s(&ds), "--out", &s(&one), "--frontend", "labels"]);
    let out = ok(&[
        "run",
        &s(&ds),
        "--out",
        &s(&many),
        "--frontend",
        "labels",
        "--transport",
        "zenoh",
    ]);
    for r in ["auv0", "auv1", "auv2"] {
        assert!(out.contains(&format!("{r}: node started, pid ")), "{out}");
    }
    let res = ResultsDir::open(&many).unwrap();
    assert_eq!(res.robots(), ["auv0", "auv1", "auv2"]);
    assert_eq!(res.manifest().config["transport"], "zenoh");
    assert!(res.manifest().config.get("incomplete").is_none());
    assert!(
        !res.read_merges().unwrap().is_empty(),
        "the nodes merged nothing"
    );
    // Lock-step at full speed: the same packets as the in-process run, each within the limit.
    let comm = res.read_comm().unwrap();
    assert_eq!(comm, ResultsDir::open(&one).unwrap().read_comm().unwrap());
    let max = nekton_pipeline::load_scenario(&ds.join("scenario.toml"))
        .unwrap()
        .comm
        .max_message_bytes;
    assert!(comm.iter().all(|c| c.bytes <= u64::from(max)));
    for r in ["auv0", "auv1", "auv2"] {
        let n: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(many.join(format!("node-{r}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(n["received"]["corrupt"], 0, "{r}");
        assert_eq!(n["sync_timeouts"], 0, "{r}");
        assert!(n["latency_ms"]["median"].as_f64().unwrap() >= 0.0);
    }
    // The same packets at the same slots: the same estimates. The associations byte for byte;
    // the trajectories and covariances to 1e-9 (a node's filter reaches the same numbers by
    // another order of arithmetic: 2e-13 apart on this run).
    for r in ["auv0", "auv1", "auv2"] {
        for f in ["associations.csv", "detections.csv"] {
            let (x, y) = (one.join(r).join(f), many.join(r).join(f));
            assert!(
                std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
                "{r}/{f} differs between the in-process team and the Zenoh nodes"
            );
        }
        for f in ["trajectory.tum", "covariance.csv"] {
            same_numbers(&one.join(r).join(f), &many.join(r).join(f), 1e-9);
        }
    }
    let a = joint_ate(&ds, &one, &dir.path().join("e1"));
    let b = joint_ate(&ds, &many, &dir.path().join("e2"));
    assert!(
        (a - b).abs() <= 1e-9,
        "joint ATE over Zenoh {b} m, in process {a} m"
    );
    assert!(
        !many.with_extension("nodes").exists(),
        "the nodes' work is left"
    );
}

#[test]
fn a_node_killed_mid_run_leaves_its_robot_incomplete() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), "demo");
    let many = dir.path().join("many");
    let mut child = Command::new(env!("CARGO_BIN_EXE_nekton"))
        .arg("run")
        .arg(&ds)
        .arg("--out")
        .arg(&many)
        .args([
            "--frontend",
            "labels",
            "--transport",
            "zenoh",
            "--speed",
            "4",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut pid = None;
    for line in lines.by_ref() {
        let line = line.unwrap();
        if let Some(p) = line.strip_prefix("auv1: node started, pid ") {
            pid = Some(p.trim().to_owned());
            break;
        }
    }
    let pid = pid.expect("auv1's node started");
    // Mid-run: the team starts 3 s after the nodes, and the 40 s mission takes 10 s at 4×.
    std::thread::sleep(Duration::from_secs(8));
    assert!(
        Command::new("kill")
            .args(["-9", &pid])
            .status()
            .unwrap()
            .success()
    );
    let rest: Vec<String> = lines.map(Result::unwrap).collect();
    assert!(child.wait().unwrap().success(), "{rest:?}");
    let res = ResultsDir::open(&many).unwrap();
    assert_eq!(res.robots(), ["auv0", "auv2"]);
    let why = res.manifest().config["incomplete"]["auv1"]
        .as_str()
        .unwrap()
        .to_owned();
    assert!(why.contains("signal 9"), "{why}");
    assert!(
        rest.iter().any(|l| l.starts_with("nodes' logs: ")),
        "{rest:?}"
    );
    // The others finished, and eval reads the results (the dead robot said to be left out).
    let report = ok(&[
        "eval",
        ds.to_str().unwrap(),
        many.to_str().unwrap(),
        "--out",
        dir.path().join("e").to_str().unwrap(),
    ]);
    assert!(report.contains("report: "));
    let metrics = std::fs::read_to_string(dir.path().join("e/metrics.json")).unwrap();
    assert!(metrics.contains("auv1: incomplete in these results"));
}

#[test]
fn late_nodes_strangers_and_other_teams() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), "two-auvs");
    let ports: Vec<u16> = (0..5).map(|_| free_port()).collect();
    let start = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos()
        + 2_000_000_000;
    let start = start.to_string();
    let common = [
        "--speed",
        "2",
        "--start-unix-ns",
        start.as_str(),
        "--startup-timeout-s",
        "3",
    ];
    // Team a: auv0 now, auv1 10 s late (it replays at full speed until it has caught up).
    // Team b: the same dataset under another key, on the same network.
    let a0 = spawn_node(
        &ds,
        &dir.path().join("a0"),
        "auv0",
        "a",
        ports[0],
        &ports[1..4],
        &common,
    );
    let b0 = spawn_node(
        &ds,
        &dir.path().join("b0"),
        "auv0",
        "b",
        ports[2],
        &[ports[0], ports[1], ports[3]],
        &common,
    );
    let b1 = spawn_node(
        &ds,
        &dir.path().join("b1"),
        "auv1",
        "b",
        ports[3],
        &ports[0..3],
        &common,
    );
    // A stranger on team a's key: packets from a robot not in the dataset, and corrupted ones
    // in auv1's name.
    let mut stranger = ZenohTransport::open(
        "auv9",
        "a",
        &ZenohSettings {
            listen: vec![endpoint(ports[4])],
            connect: ports[0..4].iter().map(|p| endpoint(*p)).collect(),
            loopback_only: true,
            ..ZenohSettings::default()
        },
    )
    .unwrap();
    let mut impostor = ZenohTransport::open(
        "auv1",
        "a",
        &ZenohSettings {
            connect: vec![endpoint(ports[0])],
            loopback_only: true,
            ..ZenohSettings::default()
        },
    )
    .unwrap();
    let env = Envelope {
        kind: EnvelopeKind::Packet,
        slot_ns: 1_000_000_000,
        sent_unix_ns: 0,
        seq: 1_000_000,
        from: 1,
        to: 0,
        packet: vec![1, 2, 3],
    };
    let mut bad = env.encode().unwrap();
    bad[30] ^= 0x40;
    // Until auv1 of team a starts, 10 s late (Zenoh's connections come up in the background).
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(10) {
        stranger.publish(&env.encode().unwrap()).unwrap();
        impostor.publish(&bad).unwrap();
        std::thread::sleep(Duration::from_millis(250));
    }
    drop(impostor);
    let a1 = spawn_node(
        &ds,
        &dir.path().join("a1"),
        "auv1",
        "a",
        ports[1],
        &[ports[0], ports[2], ports[3]],
        &common,
    );
    for (name, c) in [("a0", a0), ("a1", a1), ("b0", b0), ("b1", b1)] {
        let out = c.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    drop(stranger);
    let (a0, a1, b0, b1) = (
        node_json(&dir.path().join("a0")),
        node_json(&dir.path().join("a1")),
        node_json(&dir.path().join("b0")),
        node_json(&dir.path().join("b1")),
    );
    // The stranger and the impostor reached team a only, and were counted there.
    assert!(
        a0["received"]["foreign"].as_u64().unwrap() >= 1,
        "{}",
        a0["received"]
    );
    assert!(
        a0["received"]["corrupt"].as_u64().unwrap() >= 1,
        "{}",
        a0["received"]
    );
    for (n, v) in [("b0", &b0), ("b1", &b1)] {
        assert_eq!(v["received"]["foreign"], 0, "{n}");
        assert_eq!(v["received"]["corrupt"], 0, "{n}");
        // Team b ran in lock-step, never hearing team a: every packet handled as the links say.
        assert_eq!(v["sync_timeouts"], 0, "{n}");
        let r = &v["received"];
        assert_eq!(
            r["packets"].as_u64().unwrap(),
            r["accepted"].as_u64().unwrap() + r["undelivered"].as_u64().unwrap(),
            "{n}: {r}"
        );
    }
    // The late node caught up: it processed every frame, and the two merged.
    assert_eq!(a1["frames_processed"], a1["frames_total"]);
    assert!(
        a1["received"]["accepted"].as_u64().unwrap() > 0,
        "{}",
        a1["received"]
    );
    assert!(
        !a0["part"]["merges"].as_array().unwrap().is_empty()
            || !a1["part"]["merges"].as_array().unwrap().is_empty(),
        "the late node never merged"
    );
}

#[test]
fn bad_node_and_transport_arguments_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), "two-auvs");
    let d = ds.to_str().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    for (args, expected) in [
        (
            vec!["node", d, "--robot", "auv9", "--out", o],
            "no robot named auv9",
        ),
        (
            vec!["node", d, "--robot", "auv0", "--out", o, "--speed", "0"],
            "--speed \"0\"",
        ),
        (
            vec!["node", d, "--robot", "auv0", "--out", o, "--team", "a/b"],
            "--team \"a/b\"",
        ),
        (
            vec![
                "node",
                d,
                "--robot",
                "auv0",
                "--out",
                o,
                "--zenoh-config",
                "/nonexistent.json5",
            ],
            "/nonexistent.json5",
        ),
        (
            vec![
                "run",
                d,
                "--out",
                o,
                "--transport",
                "zenoh",
                "--mode",
                "central",
            ],
            "--mode decentral",
        ),
        (
            vec!["run", d, "--out", o, "--team", "x"],
            "--team is for --transport zenoh",
        ),
    ] {
        let r = common::nekton(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(expected), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} left {o}");
    }
}
