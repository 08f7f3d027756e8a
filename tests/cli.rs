//! End-to-end tests of the `nekton` binary's argument and error handling.

use std::path::{Path, PathBuf};

mod common;
use common::nekton;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The `# expect: ...` line at the top of a broken scenario, if any.
fn expectation(path: &Path) -> Option<String> {
    let text = std::fs::read(path).ok()?;
    let text = String::from_utf8(text).ok()?;
    text.lines()
        .next()?
        .strip_prefix("# expect: ")
        .map(str::to_owned)
}

#[test]
fn broken_scenarios_give_one_line_and_exit_code_2() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo("tests/data/bad-scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= 10, "the broken-scenario corpus is there");
    for file in &files {
        let out = nekton(&["validate", file.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let name = file.display();
        assert_eq!(
            out.status.code(),
            Some(2),
            "{name}: exit code; stderr: {stderr}"
        );
        assert!(out.stdout.is_empty(), "{name}: nothing on stdout");
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(lines.len(), 1, "{name}: one line, got {stderr:?}");
        let line = lines[0];
        assert!(line.starts_with("error: "), "{name}: {line}");
        assert!(
            line.contains(file.file_name().unwrap().to_str().unwrap()),
            "{name}: {line}"
        );
        assert!(
            !line.contains("panicked") && !line.contains("internal error"),
            "{name}: {line}"
        );
        if let Some(want) = expectation(file) {
            assert!(line.contains(&want), "{name}: got {line:?}, want {want:?}");
        }
    }
}

#[test]
fn missing_scenario_file_is_bad_input() {
    let out = nekton(&["validate", "no/such/scenario.toml"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no/such/scenario.toml"), "{stderr}");
}

#[test]
fn bad_arguments_exit_2() {
    assert_eq!(nekton(&["validate"]).status.code(), Some(2));
    assert_eq!(nekton(&["frobnicate"]).status.code(), Some(2));
}

#[test]
fn validate_prints_the_resolved_scenario() {
    for name in [
        "tiny",
        "two-auvs",
        "four-auvs-reuse",
        "formation",
        "demo",
        "long-survey",
        "team-8",
    ] {
        let path = format!("datasets/{name}.toml");
        let out = nekton(&["validate", &path]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let printed = String::from_utf8(out.stdout).unwrap();
        // Defaults are filled in: keys the file leaves out appear in the output.
        assert!(
            printed.contains("gyro_bias_init"),
            "{name}: defaults filled in"
        );
        let reparsed = nekton_scenario::Scenario::from_toml_str(&printed).unwrap();
        let original = nekton_scenario::Scenario::load(&repo(&path)).unwrap();
        assert_eq!(
            reparsed, original,
            "{name}: printed scenario is the loaded one"
        );
    }
}

#[test]
fn a_bad_budget_is_one_line_and_exit_2() {
    for bad in ["nan", "inf", "1e9", "-1"] {
        let flag = format!("--time-budget-s={bad}");
        let o = nekton(&["run", "no-such-dataset", "--out", "x", &flag]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.starts_with("error: --time-budget-s = ") && err.lines().count() == 1,
            "{bad}: {err}"
        );
    }
}

/// Progress bars are for a terminal: with stderr piped (as here, and in CI logs) a command
/// that reports progress draws nothing, neither the bar's text nor the carriage returns and
/// escape sequences that redraw it.
#[test]
fn no_progress_bars_when_stderr_is_not_a_terminal() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    let o = nekton(&[
        "generate",
        "datasets/tiny.toml",
        "--no-images",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(out.join("manifest.json").is_file());
    assert!(!stderr.contains('\r'), "{stderr:?}");
    assert!(!stderr.contains('\x1b'), "{stderr:?}");
    // The bar's template: `{prefix} [{bar}] {percent}% {elapsed}`, its task `simulate`.
    assert!(
        !stderr.contains("simulate") && !stderr.contains("[=") && !stderr.contains("% "),
        "{stderr:?}"
    );
}

/// `generate` refuses an existing output in one line naming `--force`, exit 2, and replaces it
/// with `--force`, leaving no staging directory next to it.
#[test]
fn generate_into_an_existing_output_needs_force() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("d");
    let o = out.to_str().unwrap();
    let args = ["generate", "datasets/tiny.toml", "--no-images", "--out", o];
    common::ok(&args);
    let again = nekton(&args);
    assert_eq!(again.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains("--force") && stderr.lines().count() == 1,
        "{stderr}"
    );
    common::ok(&[
        "generate",
        "datasets/tiny.toml",
        "--no-images",
        "--force",
        "--out",
        o,
    ]);
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers, ["d"]);
}

/// `demo` with a scenario that does not load: one line naming it, exit 2, nothing written.
#[test]
fn demo_of_a_bad_scenario_is_one_line_and_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let bad = repo("tests/data/bad-scenarios/hfov-range.toml");
    let o = nekton(&[
        "demo",
        "--scenario",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.lines().count() == 1 && stderr.contains("hfov-range.toml"),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn envelope_with_a_bad_grid_or_despeckle_is_one_line_and_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = tmp.path().join("grid.toml");
    std::fs::write(&grid, "altitude_m = []\n").unwrap();
    let out = tmp.path().join("env");
    let scenario = repo("datasets/tiny.toml");
    let o = nekton(&[
        "envelope",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--grid",
        grid.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].contains("grid.toml") && lines[0].contains("altitude_m"),
        "{stderr}"
    );
    assert!(!out.exists());
    for (flag, value) in [("--despeckle-px", "9"), ("--flatten-px", "17")] {
        let o = nekton(&[
            "detect",
            "no/such/dataset",
            "--out",
            out.to_str().unwrap(),
            flag,
            value,
        ]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains(&format!("{flag} = {value}")), "{stderr}");
    }
}
