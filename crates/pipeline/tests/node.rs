//! One robot per node (`nekton_pipeline::node`), the nodes on threads over the in-process
//! transport: in lock-step on the dataset's channel they give what the one-process team gives;
//! what the transport carries is checked on arrival (strangers, corruption, duplicates, stale
//! packets), and a node whose peer never answers still finishes.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::time::Duration;

use nekton_dataset::ResultsDir;
use nekton_merge::RobotIndex;
use nekton_merge::team::{Team, TeamConfig};
use nekton_pipeline::assemble::{NodeRun, assemble};
use nekton_pipeline::node::{
    Envelope, EnvelopeKind, MemoryHub, NodeOptions, NodeSummary, Speed, run_node,
};
use nekton_pipeline::{Quiet, load_scenario, run};

use common::{dataset, labels};

/// Runs `robots` as nodes on threads over one hub, each with `node(robot)`'s settings, into
/// `dir/node-<robot>`.
fn run_nodes(
    ds: &Path,
    dir: &Path,
    hub: &MemoryHub,
    robots: &[&str],
    node: &dyn Fn(&str) -> NodeOptions,
) -> Vec<NodeSummary> {
    let opts = labels();
    std::thread::scope(|s| {
        let handles: Vec<_> = robots
            .iter()
            .map(|r| {
                let mut transport = hub.join(r);
                let out = dir.join(format!("node-{r}"));
                let (opts, n) = (&opts, node(r));
                s.spawn(move || {
                    run_node(ds, &out, opts, &n, &mut transport, false, &Quiet).unwrap()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

fn fast(robot: &str) -> NodeOptions {
    NodeOptions {
        speed: Speed::Max,
        sync_timeout: Duration::from_secs(60),
        ..NodeOptions::new(robot, "test")
    }
}

#[test]
fn nodes_in_lock_step_exchange_what_the_one_process_team_exchanges() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), "two-auvs", &[]);
    let one = dir.path().join("one");
    run(&ds, &one, &labels(), false, &Quiet).unwrap();
    let hub = MemoryHub::new();
    let nodes = run_nodes(&ds, dir.path(), &hub, &["auv0", "auv1"], &fast);
    let one_dir = ResultsDir::open(&one).unwrap();
    let merges = one_dir.read_merges().unwrap();
    assert!(!merges.is_empty(), "the one-process run merged nothing");
    let read = |d: &Path, f: &str| std::fs::read_to_string(d.join(f)).unwrap();
    // Each node's results are in its own map frame; robot 0's map frame is the team's, so its
    // files equal the one-process run's byte for byte; auv1's associations and scores too.
    for (r, files) in [
        (
            "auv0",
            &["trajectory.tum", "covariance.csv", "associations.csv"][..],
        ),
        ("auv1", &["associations.csv", "detections.csv"][..]),
    ] {
        let node_dir = dir.path().join(format!("node-{r}"));
        for f in files {
            let f = format!("{r}/{f}");
            assert!(read(&one, &f).lines().count() > 100, "{f}");
            assert!(read(&one, &f) == read(&node_dir, &f), "{f} differs");
        }
    }
    // The team's RESULTS/ put together from the nodes' are the one-process run's, byte for
    // byte, but for wall times (timing.csv, timing.json) and the manifest's config.
    let node_runs: Vec<NodeRun> = ["auv0", "auv1"]
        .iter()
        .map(|r| NodeRun {
            robot: (*r).to_owned(),
            dir: dir.path().join(format!("node-{r}")),
            failed: None,
        })
        .collect();
    let team_dir = dir.path().join("team");
    let summary = assemble(
        &ds,
        &node_runs,
        &team_dir,
        &labels(),
        serde_json::Map::new(),
        false,
        std::time::Instant::now(),
    )
    .unwrap();
    assert!(summary.lines.iter().any(|l| l.starts_with("team: ")));
    for f in [
        "auv0/trajectory.tum",
        "auv0/covariance.csv",
        "auv1/associations.csv",
        "map/landmarks.csv",
        "merges.jsonl",
        "comm.jsonl",
    ] {
        assert!(read(&one, f) == read(&team_dir, f), "{f} differs");
    }
    let team = ResultsDir::open(&team_dir).unwrap();
    assert!(team.manifest().config.get("incomplete").is_none());
    let eval_dir = dir.path().join("eval");
    nekton_pipeline::evaluate(&ds, std::slice::from_ref(&team_dir), &eval_dir).unwrap();
    // A node that died: its robot is left out and marked incomplete; the other's results and
    // what it received of the dead robot's map stay.
    let mut dead = node_runs;
    dead[1].failed = Some("was killed by signal 9".into());
    let partial = dir.path().join("partial");
    assemble(
        &ds,
        &dead,
        &partial,
        &labels(),
        serde_json::Map::new(),
        false,
        std::time::Instant::now(),
    )
    .unwrap();
    let p = ResultsDir::open(&partial).unwrap();
    assert_eq!(p.robots(), ["auv0".to_owned()]);
    let why = &p.manifest().config["incomplete"]["auv1"];
    assert!(why.as_str().unwrap().contains("signal 9"), "{why}");
    assert!(read(&one, "auv0/trajectory.tum") == read(&partial, "auv0/trajectory.tum"));
    assert!(!p.read_map_landmarks().unwrap().is_empty());
    let eval_partial = dir.path().join("eval-partial");
    nekton_pipeline::evaluate(&ds, &[partial], &eval_partial).unwrap();
    let metrics = read(&eval_partial, "metrics.json");
    assert!(
        metrics.contains("auv1: incomplete in these results"),
        "{metrics}"
    );
    let parts: Vec<_> = nodes.iter().map(|n| n.part.clone()).collect();
    let assembled = Team::from_parts(2, TeamConfig::default(), &parts);
    assert_eq!(assembled.merges.len(), merges.len());
    for (a, b) in assembled.merges.iter().zip(&merges) {
        assert_eq!(a.t_ns, b.timestamp.0);
        assert_eq!(a.matched.len(), b.matched.len());
    }
    let comm = one_dir.read_comm().unwrap();
    assert_eq!(assembled.comm.len(), comm.len());
    let key = |t: u64, f: &str, to: &str, b: usize| (t, f.to_owned(), to.to_owned(), b);
    let names = ["auv0", "auv1"];
    let theirs: Vec<_> = comm
        .iter()
        .map(|c| {
            key(
                c.timestamp.0,
                &c.from,
                &c.to,
                usize::try_from(c.bytes).unwrap(),
            )
        })
        .collect();
    let ours: Vec<_> = assembled
        .comm
        .iter()
        .map(|c| key(c.t_ns, names[c.from.get()], names[c.to.get()], c.bytes))
        .collect();
    let first = theirs.iter().zip(&ours).position(|(a, b)| a != b);
    assert!(
        first.is_none(),
        "packets differ from {first:?}: {:?} vs {:?}",
        first.map(|i| &theirs[i]),
        first.map(|i| &ours[i])
    );
    let max_bytes = load_scenario(&ds.join("scenario.toml"))
        .unwrap()
        .comm
        .max_message_bytes as usize;
    for (i, n) in nodes.iter().enumerate() {
        assert!(n.part.comm.iter().all(|c| c.bytes <= max_bytes));
        let me = ["auv0", "auv1"][i];
        let lost = comm.iter().filter(|c| c.to == me && !c.delivered).count() as u64;
        let delivered = comm.iter().filter(|c| c.to == me && c.delivered).count() as u64;
        // Every packet addressed to it is handled as the links say, once.
        let st = n.inbox;
        assert_eq!(
            (
                st.packets,
                st.accepted,
                st.undelivered,
                st.stale,
                st.duplicates
            ),
            (lost + delivered, delivered, lost, 0, 0),
            "{me}"
        );
        assert_eq!(n.inbox.corrupt + n.inbox.foreign, 0, "{me}");
        assert_eq!(n.sync_timeouts, 0, "{me}");
        assert!(!n.latency_ms.is_empty());
        let written =
            std::fs::read_to_string(dir.path().join(format!("node-{me}/node.json"))).unwrap();
        let v: serde_json::Value = serde_json::from_str(&written).unwrap();
        assert_eq!(v["robot"], me);
        assert_eq!(v["received"]["accepted"], n.inbox.accepted);
    }
}

#[test]
fn a_node_checks_what_arrives() {
    let robots = ["auv0".to_owned(), "auv1".to_owned(), "auv2".to_owned()];
    let me = RobotIndex::new(0).unwrap();
    let mut inbox = nekton_pipeline::node::Inbox::new(
        me,
        &robots,
        nekton_pipeline::node::ChannelMode::Live,
        10.0,
    );
    let env = |from: u8, slot_s: u64, packet: &[u8]| Envelope {
        kind: EnvelopeKind::Packet,
        slot_ns: slot_s * 1_000_000_000,
        sent_unix_ns: 1,
        seq: u32::try_from(slot_s).unwrap(),
        from,
        to: 0,
        packet: packet.to_vec(),
    };
    let topology = nekton_merge::topology::Topology::new(robots.to_vec(), &[]).unwrap();
    let good = env(1, 35, b"one").encode().unwrap();
    inbox.push("auv1", &good);
    inbox.push("auv1", &good);
    // A stranger, a robot claiming another's index, a corrupted envelope.
    inbox.push("auv9", &env(1, 20, b"x").encode().unwrap());
    inbox.push("auv2", &env(1, 20, b"y").encode().unwrap());
    let mut bad = env(2, 20, b"z").encode().unwrap();
    bad[25] ^= 1;
    inbox.push("auv2", &bad);
    // Too old at slot 40 (horizon 10 s), and one from the future.
    inbox.push("auv2", &env(2, 25, b"old").encode().unwrap());
    inbox.push("auv2", &env(2, 41, b"later").encode().unwrap());
    let taken = inbox.take(40_000_000_000, &topology);
    assert_eq!(
        taken.iter().map(|t| t.0.clone()).collect::<Vec<_>>(),
        vec![b"one".to_vec()]
    );
    let s = inbox.stats;
    assert_eq!((s.foreign, s.corrupt, s.duplicates, s.stale), (2, 1, 1, 1));
    let later = inbox.take(41_000_000_000, &topology);
    assert_eq!(later.len(), 1);
    assert_eq!(later[0].0, b"later".to_vec());
}

#[test]
fn a_node_whose_peer_never_answers_finishes_alone() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), "two-auvs", &[]);
    let hub = MemoryHub::new();
    let nodes = run_nodes(&ds, dir.path(), &hub, &["auv0"], &|r| NodeOptions {
        speed: Speed::Max,
        sync_timeout: Duration::from_millis(200),
        startup_timeout: Duration::from_millis(200),
        ..NodeOptions::new(r, "test")
    });
    assert_eq!(nodes[0].sync_timeouts, 1, "waited for the silent peer once");
    assert!(nodes[0].part.merges.is_empty());
    assert!(dir.path().join("node-auv0/auv0/trajectory.tum").exists());
}
