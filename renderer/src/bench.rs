//! Per-frame timing of the renderer, split into render, readback and PNG encoding, and the
//! throughput of the overlapped loop, for `nekton bench render`.

use std::time::Instant;

use crate::{RenderError, RenderedFrame, Renderer, Shot};

/// Milliseconds spent on each stage of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameTiming {
    /// Uniform upload, both passes and the copy to staging buffers, until the GPU is done.
    pub render_ms: f64,
    /// Mapping the staging buffers, unpadding the rows and converting to RGB + ids.
    pub readback_ms: f64,
    /// Encoding the RGB image as PNG.
    pub encode_ms: f64,
}

impl FrameTiming {
    /// Render + readback + encode.
    pub fn total_ms(&self) -> f64 {
        self.render_ms + self.readback_ms + self.encode_ms
    }
}

/// Renders one frame without overlapping it with another (so the stages can be told apart)
/// and times every stage; returns the frame too (the PNG bytes are discarded).
pub fn time_frame(
    renderer: &mut Renderer,
    shot: &Shot,
) -> Result<(FrameTiming, RenderedFrame), RenderError> {
    let start = Instant::now();
    let in_flight = renderer.submit_and_wait(shot)?;
    let rendered = Instant::now();
    let frame = renderer.read_back(&in_flight)?;
    let read = Instant::now();
    let png = frame.rgb.encode_png()?;
    let encoded = Instant::now();
    std::hint::black_box(png);
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    let timing = FrameTiming {
        render_ms: ms(start, rendered),
        readback_ms: ms(rendered, read),
        encode_ms: ms(read, encoded),
    };
    Ok((timing, frame))
}

/// [`time_frame`] for each shot in turn.
pub fn time_frames(
    renderer: &mut Renderer,
    shots: &[Shot],
) -> Result<Vec<FrameTiming>, RenderError> {
    shots
        .iter()
        .map(|shot| time_frame(renderer, shot).map(|(t, _)| t))
        .collect()
}

/// Throughput of the overlapped loop ([`Renderer::render_pipelined`]: render, double-buffered
/// readback, PNG encoding on the rayon pool).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelinedTiming {
    /// Frames rendered and encoded.
    pub frames: usize,
    /// Wall-clock time of the whole sequence, milliseconds.
    pub total_ms: f64,
}

impl PipelinedTiming {
    /// Wall-clock milliseconds per frame.
    pub fn ms_per_frame(&self) -> f64 {
        self.total_ms / self.frames.max(1) as f64
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        1e3 / self.ms_per_frame()
    }
}

/// Renders and PNG-encodes each shot through [`Renderer::render_pipelined`] with
/// `queue_depth` and times the whole sequence.
pub fn time_pipelined(
    renderer: &mut Renderer,
    shots: &[Shot],
    queue_depth: usize,
) -> Result<PipelinedTiming, RenderError> {
    let start = Instant::now();
    let mut frames = 0;
    renderer.render_pipelined(
        shots.iter().cloned(),
        queue_depth,
        |frame| frame.rgb.encode_png(),
        |png| {
            std::hint::black_box(png);
            frames += 1;
            Ok::<(), RenderError>(())
        },
    )?;
    Ok(PipelinedTiming {
        frames,
        total_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}
