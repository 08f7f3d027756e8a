//! `nekton view` and `nekton run --rerun`: rerun recordings, when the binary is built with the
//! `rerun` feature (the SDK is a large dependency; `make build-full` and `make test` turn it on).

use std::path::{Path, PathBuf};

#[cfg(not(feature = "rerun"))]
use nekton_pipeline as pipeline;

#[cfg(feature = "rerun")]
pub(crate) fn record(
    dataset: &Path,
    results: &[PathBuf],
    out: &Path,
    image_every: usize,
    force: bool,
) -> anyhow::Result<()> {
    let options = nekton_view::ViewOptions { image_every, force };
    let s = nekton_view::view(
        dataset,
        results,
        out,
        &options,
        &crate::progress::Terminal::default(),
    )?;
    print_summary(&s)
}

#[cfg(feature = "rerun")]
fn print_summary(s: &nekton_view::ViewSummary) -> anyhow::Result<()> {
    use std::io::Write as _;

    use anyhow::Context as _;

    let mut stdout = std::io::stdout();
    writeln!(
        stdout,
        "recording: {} runs, {} frames, {} images, {} detections, {} merges, {} entities, {} bytes",
        s.runs.len(),
        s.frames,
        s.images,
        s.detections,
        s.merges,
        s.entities,
        s.bytes,
    )
    .context("writing to stdout")?;
    if let Some([median, p95]) = s.corner_error_px {
        let source = if s.reprojected.is_empty() {
            "the associator's predictions".to_owned()
        } else {
            format!("final map re-projected for {}", s.reprojected.join(", "))
        };
        writeln!(
            stdout,
            "{source}: {} predictions, matched corners' error median {median:.2} px, p95 {p95:.2} px",
            s.predictions
        )
        .context("writing to stdout")?;
    }
    writeln!(stdout, "open it with: rerun {}", s.out.display()).context("writing to stdout")?;
    Ok(())
}

/// The demo's recording (`nekton_view::demo_recording`); without the `rerun` feature, one line
/// saying how to get it.
pub(crate) fn demo_recording(out: &Path) -> anyhow::Result<()> {
    #[cfg(feature = "rerun")]
    {
        let s = nekton_view::demo_recording(out, &crate::progress::Terminal::default())?;
        print_summary(&s)
    }
    #[cfg(not(feature = "rerun"))]
    {
        use std::io::Write as _;

        use anyhow::Context as _;

        writeln!(
            std::io::stdout(),
            "rerun recording: not in this build; `make demo-rerun` builds with rerun and writes {}",
            out.join("demo.rrd").display()
        )
        .context("writing to stdout")
    }
}

#[cfg(not(feature = "rerun"))]
pub(crate) fn record(
    _dataset: &Path,
    _results: &[PathBuf],
    _out: &Path,
    _image_every: usize,
    _force: bool,
) -> anyhow::Result<()> {
    Err(without_rerun())
}

#[cfg(not(feature = "rerun"))]
fn without_rerun() -> anyhow::Error {
    anyhow::Error::new(pipeline::Error::Failed(
        "this nekton was built without rerun recordings: build it with `cargo build --release --features rerun` (or `make build-full`)".into(),
    ))
}

/// Refuses a recording path that `record` would refuse, before a run spends its time.
pub(crate) fn check_out(out: &Path, force: bool) -> anyhow::Result<()> {
    #[cfg(not(feature = "rerun"))]
    {
        let _ = (out, force);
        Err(without_rerun())
    }
    #[cfg(feature = "rerun")]
    {
        Ok(nekton_view::check_output(out, force)?)
    }
}
