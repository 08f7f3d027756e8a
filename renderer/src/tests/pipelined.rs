//! The overlapped render → readback → encode loop: order, equality with single renders, and
//! the bound on frames held at once.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use nekton_geom::{PinholeRadtan, Pose};

use super::{SEABED_Z, camera_down, clear_scene, renderer, tag_on_seabed};
use crate::{RenderError, RenderedFrame};

/// Frames in flight on the GPU side of the loop besides the encoding queue: the one just
/// submitted and the one being read back.
const GPU_SIDE_FRAMES: usize = 2;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap_or_else(|e| panic!("{e}"))
}

fn poses(n: usize) -> Vec<(Pose, u64)> {
    (0..n)
        .map(|k| {
            (
                camera_down(0.05 * k as f64, 0.0, SEABED_Z + 1.5),
                3 * k as u64,
            )
        })
        .collect()
}

#[test]
fn pipelined_frames_come_out_in_order_and_equal_single_frame_renders() {
    let camera = PinholeRadtan::from_hfov(160, 120, 80.0, [-0.05, 0.01, 0.0, 0.0]);
    let mut scene = clear_scene(camera, vec![tag_on_seabed(0, 7, 0.25, 0.1, 0.0, 0.2)]);
    scene.sensor.noise_std = 2.0;
    scene.seed = 3;
    let mut r = renderer(&scene);
    let sequence = poses(7);
    let single: Vec<RenderedFrame> = sequence
        .iter()
        .map(|(p, k)| r.render(p, *k).unwrap_or_else(|e| panic!("{e}")))
        .collect();
    // A one-thread pool (the caller waits on its own pool's queue) and a two-thread one.
    for (threads, depth) in [(1, 1), (1, 3), (2, 1), (2, 3)] {
        let mut out = Vec::new();
        pool(threads)
            .install(|| {
                r.render_pipelined(
                    sequence.iter().copied(),
                    depth,
                    |frame| {
                        let png = frame.rgb.encode_png()?;
                        Ok::<_, RenderError>((frame, png))
                    },
                    |done| {
                        out.push(done);
                        Ok(())
                    },
                )
            })
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(out.len(), single.len(), "{threads} threads, depth {depth}");
        for ((frame, png), expected) in out.iter().zip(&single) {
            assert_eq!(
                frame.frame_index, expected.frame_index,
                "in order ({threads} threads, depth {depth})"
            );
            assert!(
                frame.rgb == expected.rgb && frame.ids == expected.ids,
                "frame {} differs from its single render ({threads} threads, depth {depth})",
                frame.frame_index
            );
            assert_eq!(
                png,
                &expected.rgb.encode_png().unwrap_or_else(|e| panic!("{e}")),
                "PNG bytes of frame {}",
                frame.frame_index
            );
        }
    }
}

#[test]
fn the_encoding_queue_bounds_the_frames_held_at_once() {
    // Rendering a tiny image is much faster than this deliberately slow encoder: without the
    // bound the loop would run ahead and hold every frame of the sequence.
    let camera = PinholeRadtan::from_hfov(32, 24, 80.0, [0.0; 4]);
    let mut r = renderer(&clear_scene(camera, Vec::new()));
    let n = 16;
    for depth in [1, 3] {
        let pulled = AtomicUsize::new(0);
        let delivered = AtomicUsize::new(0);
        let most = AtomicUsize::new(0);
        let frames = poses(n).into_iter().inspect(|_| {
            let held = pulled.fetch_add(1, Ordering::SeqCst) + 1 - delivered.load(Ordering::SeqCst);
            most.fetch_max(held, Ordering::SeqCst);
        });
        let mut order = Vec::new();
        pool(2)
            .install(|| {
                r.render_pipelined(
                    frames,
                    depth,
                    |frame| {
                        std::thread::sleep(Duration::from_millis(40));
                        Ok::<_, RenderError>(frame.frame_index)
                    },
                    |k| {
                        delivered.fetch_add(1, Ordering::SeqCst);
                        order.push(k);
                        Ok(())
                    },
                )
            })
            .unwrap_or_else(|e| panic!("{e}"));
        let expected: Vec<u64> = poses(n).iter().map(|(_, k)| *k).collect();
        assert_eq!(order, expected, "depth {depth}");
        let most = most.into_inner();
        assert!(
            most <= depth + GPU_SIDE_FRAMES,
            "depth {depth}: {most} frames held at once"
        );
    }
}

#[test]
fn an_encoding_error_stops_the_loop_and_is_returned() {
    let camera = PinholeRadtan::from_hfov(32, 24, 80.0, [0.0; 4]);
    let mut r = renderer(&clear_scene(camera, Vec::new()));
    let mut delivered = Vec::new();
    let result = r.render_pipelined(
        poses(6),
        2,
        |frame| {
            if frame.frame_index == 6 {
                Err(RenderError::Encode("frame 6 refused".to_owned()))
            } else {
                Ok(frame.frame_index)
            }
        },
        |k| {
            delivered.push(k);
            Ok(())
        },
    );
    let e = result.expect_err("frame 6 (the third) fails");
    assert!(e.to_string().contains("frame 6 refused"), "{e}");
    assert_eq!(
        delivered,
        [0, 3],
        "frames before the failing one are delivered"
    );
}
