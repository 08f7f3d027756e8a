//! The tag36h11 code table of the apriltag C library and the cell pattern it paints.
//!
//! Neither the `apriltag` nor the `apriltag-sys` crate exposes the code table without `unsafe`,
//! so [`codes`] is a generated copy of `tag36h11.c` (see its header for provenance and licence;
//! `renderer/scripts/gen_tag36h11.py` regenerates it). The tests check every code against the
//! reference bitmaps in `tests/data/external/apriltag-imgs-tag36h11`.
//!
//! Cell coordinates are those of `nekton_geom::tag`: `(u, v)` in `[-1, 9)²`, the white ring at
//! `u` or `v` in `{-1, 8}`, the black ring at `{0, 7}`, and bit `k` of the code (most significant
//! first, `1` = white) at cell `(BIT_X[k], BIT_Y[k])`.

mod codes;

/// Number of codes in tag36h11.
// 587 codes: nothing truncates (`u32::try_from` is not const).
#[allow(clippy::cast_possible_truncation)]
pub const TAG36H11_CODE_COUNT: u32 = codes::CODES.len() as u32;

/// Side of the data area in cells (6 x 6 bits inside the black ring).
pub const DATA_CELLS: u32 = 6;

/// The 36-bit code of `tag_id` (most significant bit = bit 0 of the library), or `None` for an
/// id outside the family.
pub fn code(tag_id: u32) -> Option<u64> {
    codes::CODES.get(tag_id as usize).copied()
}

/// The data bits of `tag_id` in row-major cell order: bit `6 * (v - 1) + (u - 1)` is the data
/// cell `(u, v)`, `u, v ∈ 1..=6`, set when that cell is white. This is what the shader reads.
pub fn row_major_data_mask(tag_id: u32) -> Option<u64> {
    let code = code(tag_id)?;
    let mut mask = 0u64;
    for k in 0..36 {
        if (code >> (35 - k)) & 1 == 1 {
            let u = u64::from(codes::BIT_X[k]) - 1;
            let v = u64::from(codes::BIT_Y[k]) - 1;
            mask |= 1 << (v * u64::from(DATA_CELLS) + u);
        }
    }
    Some(mask)
}

/// Whether cell `(u, v)` (`-1..=8` each) of `tag_id` is white, or `None` for an unknown id or a
/// cell outside the tag. The reference the renderer's shader must reproduce.
pub fn cell_is_white(tag_id: u32, u: i32, v: i32) -> Option<bool> {
    let mask = row_major_data_mask(tag_id)?;
    if !(-1..=8).contains(&u) || !(-1..=8).contains(&v) {
        return None;
    }
    Some(match (u, v) {
        (-1 | 8, _) | (_, -1 | 8) => true,
        (0 | 7, _) | (_, 0 | 7) => false,
        _ => (mask >> ((v - 1) * DATA_CELLS as i32 + (u - 1))) & 1 == 1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::reference_bitmap;

    #[test]
    fn every_code_matches_its_reference_bitmap() {
        for id in 0..TAG36H11_CODE_COUNT {
            let bitmap = reference_bitmap(id);
            for row in 0..10 {
                for col in 0..10 {
                    let white = cell_is_white(id, col - 1, row - 1).expect("known id and cell");
                    assert_eq!(
                        white, bitmap[row as usize][col as usize],
                        "tag {id}: cell (col {col}, row {row})"
                    );
                }
            }
        }
    }

    #[test]
    fn unknown_ids_and_cells_are_rejected() {
        assert_eq!(code(TAG36H11_CODE_COUNT), None);
        assert_eq!(cell_is_white(0, 9, 0), None);
        assert_eq!(code(0), Some(0xd7e00984b));
    }
}
