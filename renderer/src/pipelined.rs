//! Rendering overlapped with encoding: the GPU renders frame n + 1 while frame n is read back
//! ([`crate::FrameStream`]'s double buffering), and finished frames are encoded (PNG, labels:
//! whatever the caller's `encode` does) on the rayon pool, at most `queue_depth` at a time,
//! then handed to the caller's `sink` in submission order on the calling thread.
//!
//! Memory stays bounded whatever the sequence length: at most `queue_depth` frames are between
//! readback and `sink` (being encoded, or encoded and waiting for an earlier one), plus the
//! frame being handed over and the two staging buffers on the GPU. The output does not depend
//! on the number of threads: each frame's bytes come from its pose and index only, and `sink`
//! sees the frames in order.

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::sync::mpsc;

use crate::{RenderError, RenderedFrame, Renderer, Shot};

/// A good `queue_depth` for [`Renderer::render_pipelined`]: two frames per rayon thread, so
/// every thread has the next frame ready when it finishes one.
pub fn default_queue_depth() -> usize {
    2 * rayon::current_num_threads()
}

/// Frames given to the pool and not yet to `sink`: encoding results come back out of order
/// and are held here until their turn.
struct Reorder<T, E> {
    results: mpsc::Receiver<(usize, Result<T, E>)>,
    ready: BTreeMap<usize, Result<T, E>>,
    /// Sequence number of the next frame `sink` gets.
    next: usize,
    /// Frames given to the pool so far.
    dispatched: usize,
}

impl<T, E> Reorder<T, E> {
    fn outstanding(&self) -> usize {
        self.dispatched - self.next
    }

    /// The next encoding result to arrive. On a rayon worker (the caller runs inside a pool,
    /// perhaps of one thread) it runs queued jobs while it waits, so it never waits for a job
    /// queued behind itself; it blocks only once every job is running elsewhere or done.
    fn wait(&self) -> Result<(usize, Result<T, E>), RenderError> {
        let vanished = || RenderError::Encode("an encoding job vanished".to_owned());
        loop {
            match self.results.try_recv() {
                Ok(r) => return Ok(r),
                Err(mpsc::TryRecvError::Disconnected) => return Err(vanished()),
                Err(mpsc::TryRecvError::Empty) => {}
            }
            if rayon::yield_now() != Some(rayon::Yield::Executed) {
                return self.results.recv().map_err(|_| vanished());
            }
        }
    }

    /// Waits for one more encoding result, then hands every frame whose turn has come to
    /// `sink`.
    fn receive_one(&mut self, sink: &mut impl FnMut(T) -> Result<(), E>) -> Result<(), E>
    where
        E: From<RenderError>,
    {
        let (seq, result) = self.wait()?;
        // Errors too wait for their turn: every frame before a failing one reaches `sink`.
        self.ready.insert(seq, result);
        while let Some(t) = self.ready.remove(&self.next) {
            self.next += 1;
            sink(t?)?;
        }
        Ok(())
    }
}

impl Renderer {
    /// Renders `frames` (shots, or (pose, frame index) pairs) in order with double-buffered readback, runs
    /// `encode` on each finished frame on the rayon pool with at most `queue_depth` (≥ 1)
    /// frames between readback and `sink`, and hands the results to `sink` in the order of
    /// `frames`. Stops at the first error in that order, after every earlier frame reached
    /// `sink` (jobs already started finish first).
    pub fn render_pipelined<I, T, E>(
        &mut self,
        frames: I,
        queue_depth: usize,
        encode: impl Fn(RenderedFrame) -> Result<T, E> + Sync,
        mut sink: impl FnMut(T) -> Result<(), E>,
    ) -> Result<(), E>
    where
        I: IntoIterator,
        I::Item: Into<Shot>,
        T: Send,
        E: From<RenderError> + Send,
    {
        let depth = queue_depth.max(1);
        let (sender, results) = mpsc::channel();
        let mut order = Reorder {
            results,
            ready: BTreeMap::new(),
            next: 0,
            dispatched: 0,
        };
        let encode = &encode;
        rayon::in_place_scope(|scope| {
            self.render_sequence(frames, |frame| -> Result<(), E> {
                while order.outstanding() >= depth {
                    order.receive_one(&mut sink)?;
                }
                let seq = order.dispatched;
                order.dispatched += 1;
                let sender = sender.clone();
                scope.spawn(move |_| {
                    // A panic becomes an error here: otherwise its result would never come
                    // and the wait for it would not end.
                    let result = std::panic::catch_unwind(AssertUnwindSafe(|| encode(frame)))
                        .unwrap_or_else(|_| {
                            Err(RenderError::Encode("the encoding job panicked".to_owned()).into())
                        });
                    // The receiver is gone only if the caller already stopped on an error.
                    let _ = sender.send((seq, result));
                });
                Ok(())
            })?;
            while order.outstanding() > 0 {
                order.receive_one(&mut sink)?;
            }
            Ok(())
        })
    }
}
