//! Test-only access to the reference data in `tests/data/external` (fails loudly when missing).

use std::path::PathBuf;

/// `tests/data/external/apriltag-imgs-tag36h11/tag36h11`, vendored in the repository.
const TAG_BITMAP_DIR: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/data/external/apriltag-imgs-tag36h11/tag36h11"
);

/// The 10 x 10 reference bitmap of `tag_id` (`true` = white), one pixel per cell.
pub(crate) fn reference_bitmap(tag_id: u32) -> [[bool; 10]; 10] {
    let path = PathBuf::from(TAG_BITMAP_DIR).join(format!("tag36_11_{tag_id:05}.png"));
    let img = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "reference bitmap {} is missing or unreadable ({e}): the tests need tests/data/external",
                path.display()
            )
        })
        .to_luma8();
    assert_eq!(img.dimensions(), (10, 10), "{}", path.display());
    let mut out = [[false; 10]; 10];
    for (row, line) in out.iter_mut().enumerate() {
        for (col, cell) in line.iter_mut().enumerate() {
            *cell =
                img.get_pixel(u32::try_from(col).unwrap(), u32::try_from(row).unwrap())[0] > 127;
        }
    }
    out
}
