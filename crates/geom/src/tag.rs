//! AprilTag geometry as the apriltag C library (AprilRobotics/apriltag) defines it: the tag
//! frame, the corner order, and where each bit cell of a tag36h11 tag lies.
//!
//! **Tag frame T** (`apriltag_pose.c`): origin at the tag centre, `x_T` and `y_T` in the tag
//! plane, `z_T = x_T × y_T` pointing *into* the tag (away from a viewer who can read it). A
//! camera looking straight at an upright tag (as the library's `apriltag_to_image` draws it:
//! bitmap column = +x, bitmap row = +y) has `camera_from_tag.rotation = I`: `x_T` is image-right,
//! `y_T` image-down. A tag lying face-up on the seabed therefore has `z_T` pointing down.
//!
//! **Corners**: the four outer corners of the black border, in the library's order (`det->p[i]`
//! of `apriltag_detection_t`): the pose code `estimate_tag_pose` uses the object points
//! `(-s, s, 0), (s, s, 0), (s, -s, 0), (-s, -s, 0)` with `s = tagsize / 2` for corners 0..3.
//! Seen by that upright camera they are bottom-left, bottom-right, top-right, top-left: counter
//! clockwise on screen (the header's "wrap counter-clock wise around the tag").
//!
//! **tag36h11 layout**: 10 x 10 cells (`total_width = 10`): a 1-cell white ring outside an
//! 8 x 8 black-bordered square (`width_at_border = 8`), whose outer corners are the tag corners,
//! and inside its 1-cell black ring the 6 x 6 data bits. The scenario's `size_m` is the side of
//! the black square, the library's `tagsize` (the printed square including the white ring is
//! [`tag_outer_size`]).
//!
//! **Cell coordinates** `(u, v)` (see [`tag_point_in_tag`]): `u` runs along `+x_T`, `v` along
//! `+y_T`, in cells, with `(0, 0)` at corner 3 `(-s, -s)` and `(8, 8)` at corner 1 `(s, s)`;
//! the white ring is `[-1, 9]² \ [0, 8]²`. This is the library's bit coordinate: `quad_decode`
//! samples bit `i` at `tag = 2 ((bit_x[i] + 0.5) / width_at_border - 0.5)` (same for y) in the
//! ideal tag square `[-1, 1]²`, i.e. at the centre of cell `[bit_x[i], bit_x[i] + 1) x
//! [bit_y[i], bit_y[i] + 1)`, and the detection's homography maps `(x, y) ∈ [-1, 1]²` to
//! `s (x, y, 0)` in T. So a renderer paints cell `(bit_x[i], bit_y[i])` white when bit
//! `nbits - 1 - i` of `codes[id]` is 1 (the code is read most significant bit first, `1` =
//! white, exactly as `apriltag_to_image` draws it), cells with `u` or `v` in `{0, 7}` black and
//! the ring `u` or `v` in `{-1, 8}` white; the library then decodes rotation 0 and reports
//! corners in the order above.

use nalgebra::Vector3;

/// Cells across the black-bordered square of tag36h11 (the library's `width_at_border`).
pub const TAG36H11_WIDTH_AT_BORDER: u32 = 8;

/// Cells across the whole tag36h11 including the white ring (the library's `total_width`).
pub const TAG36H11_TOTAL_WIDTH: u32 = 10;

/// The four outer corners of the black border in T, in the apriltag library's order:
/// `(-s, s, 0), (s, s, 0), (s, -s, 0), (-s, -s, 0)` with `s = size_m / 2`.
///
/// `size_m` is the side of the black square (the library's `tagsize`), metres.
pub fn tag_corners_in_tag(size_m: f64) -> [Vector3<f64>; 4] {
    let s = size_m / 2.0;
    [
        Vector3::new(-s, s, 0.0),
        Vector3::new(s, s, 0.0),
        Vector3::new(s, -s, 0.0),
        Vector3::new(-s, -s, 0.0),
    ]
}

/// The side of the whole printed tag36h11 including its white ring, `size_m * 10 / 8`, metres.
pub fn tag_outer_size(size_m: f64) -> f64 {
    size_m * f64::from(TAG36H11_TOTAL_WIDTH) / f64::from(TAG36H11_WIDTH_AT_BORDER)
}

/// The side of one bit cell, `size_m / 8`, metres.
pub fn tag_cell_size(size_m: f64) -> f64 {
    size_m / f64::from(TAG36H11_WIDTH_AT_BORDER)
}

/// The point of T at cell coordinates `(u, v)` (module doc): `((u - 4) c, (v - 4) c, 0)` with
/// `c = size_m / 8`. The centre of bit cell `(bit_x, bit_y)` is `(bit_x + 0.5, bit_y + 0.5)`.
pub fn tag_point_in_tag(u: f64, v: f64, size_m: f64) -> Vector3<f64> {
    let c = tag_cell_size(size_m);
    let half = f64::from(TAG36H11_WIDTH_AT_BORDER) / 2.0;
    Vector3::new((u - half) * c, (v - half) * c, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::PinholeRadtan;
    use crate::se3::Pose;

    const SIZE: f64 = 0.25;

    #[test]
    fn corners_follow_the_library_order() {
        let s = SIZE / 2.0;
        let c = tag_corners_in_tag(SIZE);
        assert_eq!(c[0], Vector3::new(-s, s, 0.0));
        assert_eq!(c[1], Vector3::new(s, s, 0.0));
        assert_eq!(c[2], Vector3::new(s, -s, 0.0));
        assert_eq!(c[3], Vector3::new(-s, -s, 0.0));
        // A square of side SIZE centred on the origin, wound about -z_T (towards the viewer).
        for i in 0..4 {
            assert!(((c[(i + 1) % 4] - c[i]).norm() - SIZE).abs() < 1e-15);
        }
        assert_eq!(c.iter().sum::<Vector3<f64>>(), Vector3::zeros());
        let normal = (c[1] - c[0]).cross(&(c[2] - c[1]));
        assert!(normal.z < 0.0);
    }

    #[test]
    fn cell_coordinates_span_the_tag() {
        assert_eq!(tag_cell_size(SIZE), SIZE / 8.0);
        assert!((tag_outer_size(SIZE) - 0.3125).abs() < 1e-15);
        let c = tag_corners_in_tag(SIZE);
        assert_eq!(tag_point_in_tag(0.0, 0.0, SIZE), c[3]);
        assert_eq!(tag_point_in_tag(8.0, 8.0, SIZE), c[1]);
        assert_eq!(tag_point_in_tag(0.0, 8.0, SIZE), c[0]);
        assert_eq!(tag_point_in_tag(8.0, 0.0, SIZE), c[2]);
        assert_eq!(tag_point_in_tag(4.0, 4.0, SIZE), Vector3::zeros());
        // The white ring's outer edge is the outer size.
        let outer = tag_point_in_tag(9.0, 9.0, SIZE) - tag_point_in_tag(-1.0, -1.0, SIZE);
        assert!((outer.x - tag_outer_size(SIZE)).abs() < 1e-15);
    }

    #[test]
    fn upright_tag_corners_appear_bottom_left_first_counter_clockwise() {
        let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]);
        let camera_from_tag = Pose::from_translation(Vector3::new(0.0, 0.0, 1.0));
        let px: Vec<_> = tag_corners_in_tag(SIZE)
            .iter()
            .map(|p| {
                camera
                    .project(&camera_from_tag.transform_point(p))
                    .expect("in front")
            })
            .collect();
        let (cx, cy) = (camera.cx, camera.cy);
        // Image y grows downwards.
        assert!(
            px[0].x < cx && px[0].y > cy,
            "corner 0 bottom-left: {}",
            px[0]
        );
        assert!(
            px[1].x > cx && px[1].y > cy,
            "corner 1 bottom-right: {}",
            px[1]
        );
        assert!(
            px[2].x > cx && px[2].y < cy,
            "corner 2 top-right: {}",
            px[2]
        );
        assert!(px[3].x < cx && px[3].y < cy, "corner 3 top-left: {}", px[3]);
        // Cell (0, 0), the bitmap's first row and column, is top-left on screen.
        let first_cell = camera
            .project(&camera_from_tag.transform_point(&tag_point_in_tag(0.5, 0.5, SIZE)))
            .expect("in front");
        assert!(first_cell.x < cx && first_cell.y < cy);
    }
}
