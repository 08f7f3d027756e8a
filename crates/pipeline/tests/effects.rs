//! Datasets with every image effect on: byte-identical at any thread count, and labels that
//! the effects only ever hide (the id buffer's visible pixels), never add to.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::Path;

use nekton_dataset::DatasetDir;
use nekton_pipeline::{Quiet, generate, load_scenario};
use nekton_scenario::Scenario;

mod common;
use common::{assert_same_files, repo, snapshot};

fn scenarios() -> (Scenario, Scenario) {
    let mut clean = load_scenario(&repo("datasets/tiny.toml")).unwrap();
    clean.duration_s = 2.0;
    let text = format!(
        "{}\n[effects.marine_snow]\nper_litre = 2.0\n[effects.motion_blur]\nexposure_ms = 30.0\n\
         [effects.caustics]\n[effects.fouling]\ntag_share = 1.0\n[effects.auto_exposure]\n",
        clean.to_toml_string().unwrap()
    );
    (clean, Scenario::from_toml_str(&text).unwrap())
}

fn on(threads: usize, s: &Scenario, out: &Path) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| generate(s, out, false, true, &Quiet))
        .unwrap();
}

/// `(frame, landmark) -> visible_fraction` of a dataset's first robot.
fn fractions(dir: &Path) -> BTreeMap<(u64, u32), f64> {
    let ds = DatasetDir::open(dir).unwrap();
    let robot = ds.robots()[0].clone();
    ds.read_visible_labels(&robot)
        .unwrap()
        .into_iter()
        .map(|l| ((l.timestamp.0, l.landmark.0), l.visible_fraction))
        .collect()
}

#[test]
fn every_effect_on_is_deterministic_and_only_hides_tags() {
    let tmp = tempfile::tempdir().unwrap();
    let (clean, all) = scenarios();
    let (c, a, b) = (
        tmp.path().join("clean"),
        tmp.path().join("a"),
        tmp.path().join("b"),
    );
    on(2, &clean, &c);
    on(1, &all, &a);
    on(2, &all, &b);
    assert_same_files(&snapshot(&a), &snapshot(&b), "between 1 and 2 threads");
    // The same trajectory, so the same frames; the effects' labels are a subset of clean
    // water's, each no more visible.
    let (fc, fa) = (fractions(&c), fractions(&a));
    assert!(!fa.is_empty());
    let mut hidden = 0;
    for (key, &v) in &fa {
        let clean_v = *fc
            .get(key)
            .unwrap_or_else(|| panic!("{key:?} only with effects"));
        assert!(
            v <= clean_v + 0.02,
            "{key:?}: {v} with effects, {clean_v} clean"
        );
        hidden += usize::from(v < clean_v - 0.02);
    }
    // Every tag fouled (tag_share 1): most labels lose some of their pixels.
    assert!(
        hidden > fa.len() / 2,
        "{hidden} of {} labels hidden in part",
        fa.len()
    );
    // Different images, same truth.
    let images = |d: &Path| {
        snapshot(d)
            .into_iter()
            .filter(|(k, _)| k.extension().is_some_and(|e| e == "png"))
            .count()
    };
    assert_eq!(images(&a), images(&c));
    for f in ["auv0/groundtruth/trajectory.tum", "auv0/imu0/data.csv"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(c.join(f)).unwrap(),
            "{f}"
        );
    }
}
