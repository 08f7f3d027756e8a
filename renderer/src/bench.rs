//! Per-frame timing of the renderer, split into render, readback and PNG encoding, for
//! `nekton bench render`.

use std::time::Instant;

use nekton_geom::Pose;

use crate::{RenderError, Renderer};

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

/// Renders each pose in turn without overlapping frames (so the stages can be told apart) and
/// times every stage; `frame_index` of pose `k` is `k`. The PNG bytes are discarded.
pub fn time_frames(
    renderer: &mut Renderer,
    poses: &[Pose],
) -> Result<Vec<FrameTiming>, RenderError> {
    let mut out = Vec::with_capacity(poses.len());
    for (k, pose) in poses.iter().enumerate() {
        let start = Instant::now();
        let in_flight = renderer.submit_and_wait(pose, k as u64)?;
        let rendered = Instant::now();
        let frame = renderer.read_back(&in_flight)?;
        let read = Instant::now();
        let png = frame.rgb.encode_png()?;
        let encoded = Instant::now();
        std::hint::black_box(png);
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
        out.push(FrameTiming {
            render_ms: ms(start, rendered),
            readback_ms: ms(rendered, read),
            encode_ms: ms(read, encoded),
        });
    }
    Ok(out)
}
