//! Map summaries as bytes: quantised, self-contained acoustic-modem packets with a CRC-32.
//!
//! The modem delivers whole packets or nothing, without acknowledgements, so every packet carries
//! its own header (sender, source, summary version, part k of n) and is usable alone.
//!
//! Layout (little-endian), [`HEADER_BYTES`] of overhead plus [`ENTRY_BYTES`] per landmark:
//! ```text
//! magic u8 = 0x4E ('N') | format u8 = 1 | sender u8 | source u8 | version u32 | seq u32
//! | part u16 | parts u16 | count u8 | count × entry | crc32 u32 (IEEE, over all bytes before it)
//! entry: key u16 | tag_id u16 | position 3 × i24 (1 mm) | rotation vector 3 × i16 (π/32767 rad)
//!        | covariance 6 × 12 bits packed into 9 bytes: 3 log-variances + 3 eigen-frame rotation
//! ```
//! The position marginal's information Ω is sent as the eigen-decomposition of its covariance
//! Σ = R diag(λ) Rᵀ: `ln λᵢ` on a uniform 12-bit grid over [[`MIN_STD_M`]², [`MAX_STD_M`]²] and the
//! eigen frame R as a rotation vector on a 12-bit grid per axis. The decoded Ω is SPD by
//! construction (positive eigenvalues, orthonormal frame), and because the error is relative per
//! eigenvalue plus a small frame rotation, both Σ and Ω come back within about 0.5% (relative
//! Frobenius) whatever the conditioning; the tests check 1% for standard deviations from 1 mm to
//! 10 m and condition numbers up to 1e4.

use nalgebra::{Matrix3, Rotation3, SymmetricEigen, UnitQuaternion, Vector3};
use nekton_geom::MapKey;
use thiserror::Error;

use crate::RobotIndex;

/// First byte of every packet.
pub const MAGIC: u8 = 0x4E;
/// Format version this module writes and reads.
pub const FORMAT_VERSION: u8 = 1;
/// Fixed bytes per packet: the header (17) and the trailing CRC-32 (4).
pub const HEADER_BYTES: usize = 17 + 4;
/// Bytes per landmark entry.
pub const ENTRY_BYTES: usize = 28;
/// Most entries one packet can hold (the count is one byte).
pub const MAX_ENTRIES: usize = 255;

/// Most robots in a team: packets name the sender and the source in one byte each.
pub const MAX_ROBOTS: usize = RobotIndex::MAX + 1;
/// Default modem packet size, bytes.
pub const DEFAULT_MAX_BYTES: usize = 192;
/// Position quantum, metres.
pub const POSITION_STEP_M: f64 = 1e-3;
/// Largest |coordinate| that fits 24 bits at [`POSITION_STEP_M`], metres.
pub const MAX_COORD_M: f64 = I24_MAX as f64 * POSITION_STEP_M;
/// Rotation-vector quantum of the tag orientation, radians.
pub const ROTATION_STEP_RAD: f64 = std::f64::consts::PI / 32767.0;
/// Smallest standard deviation (along a covariance eigen-axis) that can be sent, metres.
pub const MIN_STD_M: f64 = 5e-5;
/// Largest standard deviation (along a covariance eigen-axis) that can be sent, metres.
pub const MAX_STD_M: f64 = 100.0;

const HEADER_ONLY: usize = 17;
const CRC_BYTES: usize = 4;
const I24_MAX: i32 = (1 << 23) - 1;
const CODE12_MAX: u16 = 4095;
/// Eigen-frame rotation-vector quantum: signed 12-bit codes −2047..=2047 over [−π, π].
const FRAME_STEP_RAD: f64 = std::f64::consts::PI / 2047.0;

/// Why a packet could not be encoded or decoded.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WireError {
    /// Fewer bytes than the header and the entries it announces.
    #[error("packet truncated: {have} bytes, need {need}")]
    Truncated {
        /// Bytes given.
        have: usize,
        /// Bytes needed.
        need: usize,
    },
    /// The first byte is not [`MAGIC`].
    #[error("bad magic byte {0:#04x}")]
    BadMagic(u8),
    /// A format version this code does not read.
    #[error("unsupported wire format version {0}")]
    UnsupportedVersion(u8),
    /// The CRC-32 does not match the bytes.
    #[error("checksum mismatch: stored {stored:#010x}, computed {computed:#010x}")]
    Checksum {
        /// CRC in the packet.
        stored: u32,
        /// CRC of the received bytes.
        computed: u32,
    },
    /// Bytes that pass the checksum but do not make a packet (trailing bytes, part ≥ parts).
    #[error("malformed packet: {0}")]
    Malformed(String),
    /// A packet that cannot be encoded (the entry index and the problem).
    #[error("cannot encode entry {index}: {problem}")]
    BadEntry {
        /// Index into `Packet::landmarks`.
        index: usize,
        /// What is wrong.
        problem: String,
    },
    /// A header that cannot be encoded.
    #[error("cannot encode packet: {0}")]
    BadHeader(String),
}

/// One landmark of a map summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkEntry {
    /// The source's landmark key, < 65536.
    pub key: MapKey,
    /// Tag id, < 65536.
    pub tag_id: u32,
    /// Position in the source's map frame, metres.
    pub position: Vector3<f64>,
    /// Tag orientation R_M_T; only a linearisation point.
    pub rotation: UnitQuaternion<f64>,
    /// Information (inverse covariance) of the position marginal, SPD.
    pub information: Matrix3<f64>,
}

/// One modem packet: part `part` of `parts` of the summary `version` of `source`'s map.
#[derive(Debug, Clone, PartialEq)]
pub struct Packet {
    /// Transmitter.
    pub sender: RobotIndex,
    /// Robot whose map this is (≠ sender when relayed).
    pub source: RobotIndex,
    /// The source's summary version, increasing.
    pub version: u32,
    /// The sender's packet counter.
    pub seq: u32,
    /// This packet's index among the summary's packets, < `parts`.
    pub part: u16,
    /// How many packets the summary has, ≥ 1.
    pub parts: u16,
    /// The landmarks, at most [`MAX_ENTRIES`].
    pub landmarks: Vec<LandmarkEntry>,
}

impl Packet {
    /// Encoded size of this packet, bytes.
    pub fn encoded_len(&self) -> usize {
        encoded_len(self.landmarks.len())
    }
}

/// Encoded size of a packet with `entries` landmarks, bytes.
pub const fn encoded_len(entries: usize) -> usize {
    HEADER_BYTES + entries * ENTRY_BYTES
}

/// How many entries fit a packet of at most `max_bytes` (0 when not even one does).
pub fn entries_per_packet(max_bytes: usize) -> usize {
    (max_bytes.saturating_sub(HEADER_BYTES) / ENTRY_BYTES).min(MAX_ENTRIES)
}

/// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320, init and final xor 0xFFFFFFFF).
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc = CRC_TABLE[((crc ^ u32::from(b)) & 0xFF) as usize] ^ (crc >> 8);
    }
    !crc
}

const CRC_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        // i < 256: nothing truncates (`u32::try_from` is not const).
        #[allow(clippy::cast_possible_truncation)]
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};

/// Encodes a packet.
///
/// # Errors
/// [`WireError::BadHeader`] for `part ≥ parts` or more than [`MAX_ENTRIES`] landmarks;
/// [`WireError::BadEntry`] for a key or tag id ≥ 65536, a non-finite value, a coordinate beyond
/// ±[`MAX_COORD_M`], information that is not symmetric positive definite, or a covariance
/// eigen-axis standard deviation outside [[`MIN_STD_M`], [`MAX_STD_M`]].
pub fn encode(p: &Packet) -> Result<Vec<u8>, WireError> {
    if p.part >= p.parts {
        return Err(WireError::BadHeader(format!(
            "part {} of {} parts",
            p.part, p.parts
        )));
    }
    let count = u8::try_from(p.landmarks.len())
        .ok()
        .filter(|_| p.landmarks.len() <= MAX_ENTRIES)
        .ok_or_else(|| {
            WireError::BadHeader(format!(
                "{} landmarks, at most {MAX_ENTRIES} fit",
                p.landmarks.len()
            ))
        })?;
    let mut out = Vec::with_capacity(p.encoded_len());
    out.push(MAGIC);
    out.push(FORMAT_VERSION);
    out.push(p.sender.byte());
    out.push(p.source.byte());
    out.extend_from_slice(&p.version.to_le_bytes());
    out.extend_from_slice(&p.seq.to_le_bytes());
    out.extend_from_slice(&p.part.to_le_bytes());
    out.extend_from_slice(&p.parts.to_le_bytes());
    out.push(count);
    for (index, e) in p.landmarks.iter().enumerate() {
        encode_entry(e, &mut out).map_err(|problem| WireError::BadEntry { index, problem })?;
    }
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    debug_assert_eq!(out.len(), p.encoded_len());
    Ok(out)
}

/// Decodes a packet. Never panics: every input gives a packet or an error.
///
/// # Errors
/// [`WireError::Truncated`], [`WireError::BadMagic`], [`WireError::UnsupportedVersion`],
/// [`WireError::Checksum`] (any single flipped bit ends here or earlier), and
/// [`WireError::Malformed`] for trailing bytes or `part ≥ parts`.
pub fn decode(bytes: &[u8]) -> Result<Packet, WireError> {
    if bytes.len() < HEADER_BYTES {
        return Err(WireError::Truncated {
            have: bytes.len(),
            need: HEADER_BYTES,
        });
    }
    if bytes[0] != MAGIC {
        return Err(WireError::BadMagic(bytes[0]));
    }
    if bytes[1] != FORMAT_VERSION {
        return Err(WireError::UnsupportedVersion(bytes[1]));
    }
    let count = usize::from(bytes[HEADER_ONLY - 1]);
    let need = encoded_len(count);
    if bytes.len() < need {
        return Err(WireError::Truncated {
            have: bytes.len(),
            need,
        });
    }
    let (body, rest) = bytes.split_at(need - CRC_BYTES);
    let stored = u32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]);
    let computed = crc32(body);
    if stored != computed {
        return Err(WireError::Checksum { stored, computed });
    }
    if rest.len() > CRC_BYTES {
        return Err(WireError::Malformed(format!(
            "{} bytes after the checksum",
            rest.len() - CRC_BYTES
        )));
    }
    let u16_at = |i: usize| u16::from_le_bytes([body[i], body[i + 1]]);
    let u32_at = |i: usize| u32::from_le_bytes([body[i], body[i + 1], body[i + 2], body[i + 3]]);
    let part = u16_at(12);
    let parts = u16_at(14);
    if part >= parts {
        return Err(WireError::Malformed(format!(
            "part {part} of {parts} parts"
        )));
    }
    let landmarks = body[HEADER_ONLY..]
        .chunks_exact(ENTRY_BYTES)
        .map(decode_entry)
        .collect();
    Ok(Packet {
        sender: RobotIndex::from_byte(body[2]),
        source: RobotIndex::from_byte(body[3]),
        version: u32_at(4),
        seq: u32_at(8),
        part,
        parts,
        landmarks,
    })
}

/// Splits a summary into self-contained packets of at most `max_bytes` each, in entry order,
/// with `seq` counting up from `first_seq` (wrapping).
///
/// Empty `entries` give one empty packet (a version announcement). When not even one entry fits
/// `max_bytes` the result is empty, as it is for an empty summary whose header does not fit.
/// At most `u16::MAX` packets are made; entries beyond that are left out (far more than a
/// summary of 16-bit keys at one entry per packet needs, so only a degenerate `max_bytes` hits it).
pub fn fragment(
    sender: RobotIndex,
    source: RobotIndex,
    version: u32,
    first_seq: u32,
    entries: &[LandmarkEntry],
    max_bytes: usize,
) -> Vec<Packet> {
    let per = entries_per_packet(max_bytes);
    let header_fits = max_bytes >= HEADER_BYTES;
    let chunks: Vec<&[LandmarkEntry]> = if entries.is_empty() {
        if header_fits { vec![&[]] } else { Vec::new() }
    } else if per == 0 {
        Vec::new()
    } else {
        entries.chunks(per).take(usize::from(u16::MAX)).collect()
    };
    // At most u16::MAX chunks (taken above): nothing truncates.
    #[allow(clippy::cast_possible_truncation)]
    let parts = chunks.len() as u16;
    chunks
        .into_iter()
        .zip(0..parts)
        .map(|(chunk, part)| Packet {
            sender,
            source,
            version,
            seq: first_seq.wrapping_add(u32::from(part)),
            part,
            parts,
            landmarks: chunk.to_vec(),
        })
        .collect()
}

fn encode_entry(e: &LandmarkEntry, out: &mut Vec<u8>) -> Result<(), String> {
    let key = u16::try_from(e.key.0).map_err(|_| format!("key {} ≥ 65536", e.key))?;
    let tag = u16::try_from(e.tag_id).map_err(|_| format!("tag id {} ≥ 65536", e.tag_id))?;
    if e.position.iter().any(|x| !x.is_finite()) {
        return Err("non-finite position".into());
    }
    if e.rotation.coords.iter().any(|x| !x.is_finite()) {
        return Err("non-finite rotation".into());
    }
    if e.information.iter().any(|x| !x.is_finite()) {
        return Err("non-finite information".into());
    }
    let mut pos = [0i32; 3];
    for (code, &x) in pos.iter_mut().zip(e.position.iter()) {
        let q = (x / POSITION_STEP_M).round();
        if q.abs() > f64::from(I24_MAX) {
            return Err(format!("coordinate {x} m beyond ±{MAX_COORD_M} m"));
        }
        // A whole number with |q| ≤ 2^23 − 1 (checked above): nothing truncates.
        #[allow(clippy::cast_possible_truncation)]
        let q = q as i32;
        *code = q;
    }
    let rotvec = e.rotation.scaled_axis();
    let cov = covariance_codes(&e.information)?;

    out.extend_from_slice(&key.to_le_bytes());
    out.extend_from_slice(&tag.to_le_bytes());
    for c in pos {
        out.extend_from_slice(&c.to_le_bytes()[..3]);
    }
    for &v in rotvec.iter() {
        // |v| ≤ π, so the code is within ±32767; the clamp keeps it there: nothing truncates.
        #[allow(clippy::cast_possible_truncation)]
        let c = (v / ROTATION_STEP_RAD).round().clamp(-32767.0, 32767.0) as i16;
        out.extend_from_slice(&c.to_le_bytes());
    }
    let mut packed: u128 = 0;
    for (i, &c) in cov.iter().enumerate() {
        packed |= u128::from(c) << (12 * i);
    }
    out.extend_from_slice(&packed.to_le_bytes()[..9]);
    Ok(())
}

fn decode_entry(b: &[u8]) -> LandmarkEntry {
    let i24 = |i: usize| {
        // Sign-extend by placing the 3 bytes in the top of an i32.
        i32::from_le_bytes([0, b[i], b[i + 1], b[i + 2]]) >> 8
    };
    let i16_at = |i: usize| i16::from_le_bytes([b[i], b[i + 1]]);
    let position = Vector3::new(
        f64::from(i24(4)) * POSITION_STEP_M,
        f64::from(i24(7)) * POSITION_STEP_M,
        f64::from(i24(10)) * POSITION_STEP_M,
    );
    let rotvec = Vector3::new(
        f64::from(i16_at(13)),
        f64::from(i16_at(15)),
        f64::from(i16_at(17)),
    ) * ROTATION_STEP_RAD;
    let mut raw = [0u8; 16];
    raw[..9].copy_from_slice(&b[19..28]);
    let packed = u128::from_le_bytes(raw);
    let mut codes = [0u16; 6];
    for (i, c) in codes.iter_mut().enumerate() {
        // Masked to 12 bits: nothing truncates.
        #[allow(clippy::cast_possible_truncation)]
        let code = ((packed >> (12 * i)) & u128::from(CODE12_MAX)) as u16;
        *c = code;
    }
    LandmarkEntry {
        key: MapKey(u32::from(u16::from_le_bytes([b[0], b[1]]))),
        tag_id: u32::from(u16::from_le_bytes([b[2], b[3]])),
        position,
        rotation: UnitQuaternion::from_scaled_axis(rotvec),
        information: information_from_codes(&codes),
    }
}

fn ln_var_range() -> (f64, f64) {
    (2.0 * MIN_STD_M.ln(), 2.0 * MAX_STD_M.ln())
}

/// Covariance eigenvalues (log grid) and eigen frame (rotation vector grid) as six 12-bit codes.
fn covariance_codes(information: &Matrix3<f64>) -> Result<[u16; 6], String> {
    let asym = (information - information.transpose()).norm();
    if asym > 1e-9 * information.norm() {
        return Err("information not symmetric".into());
    }
    let sym = (information + information.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym);
    if eig.eigenvalues.iter().any(|&l| l.is_nan() || l <= 0.0) {
        return Err(format!(
            "information not positive definite (eigenvalues {:?})",
            eig.eigenvalues.as_slice()
        ));
    }
    let (lo, hi) = ln_var_range();
    let step = (hi - lo) / f64::from(CODE12_MAX);
    let mut codes = [0u16; 6];
    for (code, &l) in codes.iter_mut().zip(eig.eigenvalues.iter()) {
        let ln_var = -l.ln();
        if !(lo - 0.5 * step..=hi + 0.5 * step).contains(&ln_var) {
            return Err(format!(
                "standard deviation {:.3e} m outside [{MIN_STD_M}, {MAX_STD_M}] m",
                (0.5 * ln_var).exp()
            ));
        }
        // Rounded and clamped to 0..=CODE12_MAX: nothing truncates.
        #[allow(clippy::cast_possible_truncation)]
        let c = ((ln_var - lo) / step)
            .round()
            .clamp(0.0, f64::from(CODE12_MAX)) as u16;
        *code = c;
    }
    let mut frame = eig.eigenvectors;
    if frame.determinant() < 0.0 {
        frame.column_mut(2).neg_mut();
    }
    // Eigenvector signs are free; of the four proper choices take the smallest rotation, which
    // keeps the rotation vector away from the ±π wrap.
    let best = [
        (1.0, 1.0, 1.0),
        (1.0, -1.0, -1.0),
        (-1.0, 1.0, -1.0),
        (-1.0, -1.0, 1.0),
    ]
    .iter()
    .map(|&(a, b, c)| {
        let m = frame * Matrix3::from_diagonal(&Vector3::new(a, b, c));
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
    })
    .min_by(|p, q| p.angle().total_cmp(&q.angle()))
    .unwrap_or_else(UnitQuaternion::identity);
    for (code, &v) in codes[3..].iter_mut().zip(best.scaled_axis().iter()) {
        // Rounded and clamped to ±2047: nothing truncates.
        #[allow(clippy::cast_possible_truncation)]
        let c = (v / FRAME_STEP_RAD).round().clamp(-2047.0, 2047.0) as i16;
        // Two's complement in 12 bits.
        *code = (c as u16) & CODE12_MAX;
    }
    Ok(codes)
}

/// The information Ω = R diag(1/λ) Rᵀ from six 12-bit codes; SPD for every code.
fn information_from_codes(codes: &[u16; 6]) -> Matrix3<f64> {
    let (lo, hi) = ln_var_range();
    let step = (hi - lo) / f64::from(CODE12_MAX);
    let inv_var = Vector3::from_fn(|i, _| (-(lo + f64::from(codes[i]) * step)).exp());
    let signed = |c: u16| {
        // Sign-extend 12 bits.
        f64::from(((c << 4) as i16) >> 4)
    };
    let rotvec =
        Vector3::new(signed(codes[3]), signed(codes[4]), signed(codes[5])) * FRAME_STEP_RAD;
    let r = UnitQuaternion::from_scaled_axis(rotvec)
        .to_rotation_matrix()
        .into_inner();
    let omega = r * Matrix3::from_diagonal(&inv_var) * r.transpose();
    (omega + omega.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use proptest::prelude::*;

    /// Relative Frobenius error the covariance (and information) must stay within.
    const COV_REL_TOL: f64 = 0.01;

    fn info_from(stds: [f64; 3], frame: Vector3<f64>) -> Matrix3<f64> {
        let r = UnitQuaternion::from_scaled_axis(frame)
            .to_rotation_matrix()
            .into_inner();
        let cov = r * Matrix3::from_diagonal(&Vector3::from(stds).map(|s| s * s)) * r.transpose();
        let info = cov.try_inverse().unwrap();
        (info + info.transpose()) * 0.5
    }

    fn robot(i: u8) -> RobotIndex {
        RobotIndex::from_byte(i)
    }

    fn entry(key: u32) -> LandmarkEntry {
        LandmarkEntry {
            key: MapKey(key),
            tag_id: key % 7,
            position: Vector3::new(1.234, -5.678, -9.5),
            rotation: UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
            information: info_from([0.02, 0.03, 0.05], Vector3::new(0.3, 0.2, -0.1)),
        }
    }

    fn packet(n: usize) -> Packet {
        Packet {
            sender: robot(1),
            source: robot(2),
            version: 77,
            seq: 1234,
            part: 0,
            parts: 1,
            landmarks: (0..u32::try_from(n).unwrap()).map(entry).collect(),
        }
    }

    fn rel_frobenius(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        (a - b).norm() / b.norm()
    }

    #[test]
    fn crc32_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn sizes_fit_the_default_budget() {
        const { assert!(HEADER_BYTES <= 24 && ENTRY_BYTES <= 28) };
        assert_eq!(entries_per_packet(DEFAULT_MAX_BYTES), 6);
        assert!(entries_per_packet(DEFAULT_MAX_BYTES) >= 5);
        assert_eq!(entries_per_packet(HEADER_BYTES + ENTRY_BYTES - 1), 0);
        assert_eq!(entries_per_packet(0), 0);
        assert_eq!(entries_per_packet(usize::MAX), MAX_ENTRIES);
        for n in [0, 1, 6, MAX_ENTRIES] {
            assert_eq!(encode(&packet(n)).unwrap().len(), encoded_len(n));
        }
    }

    #[test]
    fn empty_packet_round_trips() {
        let p = packet(0);
        let bytes = encode(&p).unwrap();
        assert_eq!(bytes.len(), HEADER_BYTES);
        assert_eq!(decode(&bytes).unwrap(), p);
    }

    #[test]
    fn max_size_packet_round_trips() {
        let p = packet(MAX_ENTRIES);
        let q = decode(&encode(&p).unwrap()).unwrap();
        assert_eq!(q.landmarks.len(), MAX_ENTRIES);
        assert_eq!(q.landmarks[254].key, MapKey(254));
        let too_many = Packet {
            landmarks: (0..256).map(entry).collect(),
            ..packet(0)
        };
        assert!(matches!(encode(&too_many), Err(WireError::BadHeader(_))));
    }

    #[test]
    fn encode_rejects_bad_entries() {
        let bad = |f: &dyn Fn(&mut LandmarkEntry)| {
            let mut p = packet(3);
            f(&mut p.landmarks[2]);
            match encode(&p) {
                Err(WireError::BadEntry { index: 2, problem }) => problem,
                other => panic!("expected BadEntry for entry 2, got {other:?}"),
            }
        };
        assert!(bad(&|e| e.key = MapKey(65536)).contains("key"));
        assert!(bad(&|e| e.tag_id = 70000).contains("tag id"));
        assert!(bad(&|e| e.position.x = f64::NAN).contains("non-finite"));
        assert!(bad(&|e| e.position.y = 9000.0).contains("beyond"));
        assert!(bad(&|e| e.information[(0, 0)] = f64::INFINITY).contains("non-finite"));
        assert!(bad(&|e| e.information = -e.information).contains("positive definite"));
        assert!(
            bad(&|e| e.information = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0)))
                .contains("positive definite")
        );
        assert!(bad(&|e| e.information[(0, 1)] += 1.0).contains("symmetric"));
        assert!(bad(&|e| e.information = Matrix3::identity() * 1e-6).contains("outside"));
        assert!(bad(&|e| e.information = Matrix3::identity() * 1e10).contains("outside"));
        let mut p = packet(1);
        p.part = 1;
        assert!(matches!(encode(&p), Err(WireError::BadHeader(_))));
    }

    #[test]
    fn a_count_beyond_the_bytes_is_truncated_before_anything_is_decoded() {
        let mut bytes = encode(&packet(1)).unwrap();
        bytes[HEADER_ONLY - 1] = u8::MAX;
        assert!(matches!(
            decode(&bytes),
            Err(WireError::Truncated { have, need }) if have == bytes.len() && need == encoded_len(255)
        ));
    }

    #[test]
    fn decode_errors() {
        let bytes = encode(&packet(2)).unwrap();
        for len in 0..bytes.len() {
            assert!(
                matches!(decode(&bytes[..len]), Err(WireError::Truncated { .. })),
                "prefix of {len} bytes"
            );
        }
        let mut b = bytes.clone();
        b[0] = 0x00;
        assert_eq!(decode(&b), Err(WireError::BadMagic(0)));
        let mut b = bytes.clone();
        b[1] = 2;
        assert_eq!(decode(&b), Err(WireError::UnsupportedVersion(2)));
        let mut b = bytes.clone();
        b[20] ^= 0x10;
        assert!(matches!(decode(&b), Err(WireError::Checksum { .. })));
        let mut b = bytes.clone();
        b.push(0);
        assert!(matches!(decode(&b), Err(WireError::Malformed(_))));
        // A packet with part ≥ parts and a valid checksum.
        let mut b = bytes[..bytes.len() - 4].to_vec();
        b[12] = 5;
        b[14] = 5;
        let crc = crc32(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        assert!(matches!(decode(&b), Err(WireError::Malformed(_))));
    }

    #[test]
    fn every_single_bit_flip_is_caught() {
        let bytes = encode(&packet(3)).unwrap();
        for i in 0..bytes.len() * 8 {
            let mut b = bytes.clone();
            b[i / 8] ^= 1 << (i % 8);
            assert!(decode(&b).is_err(), "bit {i} flipped decoded as Ok");
        }
    }

    #[test]
    fn fragment_makes_self_contained_packets_within_budget() {
        let entries: Vec<_> = (0..20).map(entry).collect();
        let packets = fragment(robot(3), robot(1), 9, 100, &entries, DEFAULT_MAX_BYTES);
        assert_eq!(packets.len(), 4, "20 entries at 6 per packet");
        let mut keys = Vec::new();
        for (i, p) in packets.iter().enumerate() {
            let bytes = encode(p).unwrap();
            assert!(bytes.len() <= DEFAULT_MAX_BYTES);
            let q = decode(&bytes).unwrap();
            assert_eq!((q.sender, q.source, q.version), (robot(3), robot(1), 9));
            let i = u16::try_from(i).unwrap();
            assert_eq!((q.part, q.parts, q.seq), (i, 4, 100 + u32::from(i)));
            keys.extend(q.landmarks.iter().map(|l| l.key));
        }
        assert_eq!(keys, (0..20).map(MapKey).collect::<Vec<_>>());
        let empty = fragment(robot(0), robot(0), 1, 0, &[], DEFAULT_MAX_BYTES);
        assert_eq!(empty.len(), 1);
        assert!(empty[0].landmarks.is_empty());
        assert!(fragment(robot(0), robot(0), 1, 0, &entries, HEADER_BYTES + 5).is_empty());
        assert!(fragment(robot(0), robot(0), 1, 0, &[], 10).is_empty());
        let wrap = fragment(
            robot(0),
            robot(0),
            1,
            u32::MAX,
            &entries[..7],
            DEFAULT_MAX_BYTES,
        );
        assert_eq!((wrap[0].seq, wrap[1].seq), (u32::MAX, 0));
    }

    #[test]
    fn covariance_within_one_percent_at_the_extremes() {
        // Standard deviations 1 mm .. 10 m, condition numbers (of Σ) up to 1e4.
        let cases = [
            [1e-3, 1e-3, 1e-3],
            [10.0, 10.0, 10.0],
            [1e-3, 1e-2, 1e-1],
            [1.0, 0.01, 0.5],
            [10.0, 0.1, 0.1],
        ];
        let mut worst: f64 = 0.0;
        for stds in cases {
            for frame in [
                Vector3::zeros(),
                Vector3::new(0.4, -1.1, 2.0),
                Vector3::new(3.1, 0.0, 0.0),
                Vector3::new(0.0, -3.1, 0.01),
            ] {
                let info = info_from(stds, frame);
                let mut p = packet(1);
                p.landmarks[0].information = info;
                let q = decode(&encode(&p).unwrap()).unwrap();
                let got = q.landmarks[0].information;
                let (cov, got_cov) = (info.try_inverse().unwrap(), got.try_inverse().unwrap());
                let e_cov = rel_frobenius(&got_cov, &cov);
                let e_info = rel_frobenius(&got, &info);
                worst = worst.max(e_cov).max(e_info);
                assert!(e_cov < COV_REL_TOL, "{stds:?} {frame:?}: cov error {e_cov}");
                assert!(
                    e_info < COV_REL_TOL,
                    "{stds:?} {frame:?}: info error {e_info}"
                );
                assert!(got.cholesky().is_some());
            }
        }
        // The design note promises about 0.5%; 1% is the contract.
        assert!(worst < 0.006, "worst relative error {worst}");
    }

    #[test]
    fn every_covariance_code_decodes_spd() {
        for c in [0u16, 1, 2047, 2048, 4094, 4095] {
            let info = information_from_codes(&[c, 4095 - c, c / 2, c, 4095 - c, c]);
            assert!(info.cholesky().is_some(), "code {c}");
            assert!(info.iter().all(|x| x.is_finite()));
        }
    }

    fn arb_entry() -> impl Strategy<Value = LandmarkEntry> {
        (
            0u32..65536,
            0u32..65536,
            prop::array::uniform3(-8000.0f64..8000.0),
            prop::array::uniform3(-3.2f64..3.2),
            prop::array::uniform3(-3.0f64..1.0),
            // log10 condition number of Σ ≤ 4: the two other stds within 10^2 of the first
            prop::array::uniform2(-1.0f64..1.0),
            prop::array::uniform3(-3.2f64..3.2),
        )
            .prop_map(|(key, tag_id, p, rv, log_s, ratio, frame)| {
                let s0 = 10f64.powf(log_s[0]);
                let s1 = (s0 * 10f64.powf(2.0 * ratio[0])).clamp(1e-3, 10.0);
                let s2 = (s0 * 10f64.powf(2.0 * ratio[1])).clamp(1e-3, 10.0);
                // Condition of Σ = (max/min)² ≤ 1e4 needs max/min ≤ 100.
                let max = s0.max(s1).max(s2);
                let stds = [s0, s1, s2].map(|s| s.max(max / 100.0));
                LandmarkEntry {
                    key: MapKey(key),
                    tag_id,
                    position: Vector3::from(p),
                    rotation: UnitQuaternion::from_scaled_axis(Vector3::from(rv)),
                    information: info_from(stds, Vector3::from(frame)),
                }
            })
    }

    fn arb_packet() -> impl Strategy<Value = Packet> {
        (
            any::<u8>(),
            any::<u8>(),
            any::<u32>(),
            any::<u32>(),
            1u16..=u16::MAX,
            prop::collection::vec(arb_entry(), 0..8),
        )
            .prop_flat_map(|(sender, source, version, seq, parts, landmarks)| {
                (0..parts).prop_map(move |part| Packet {
                    sender: RobotIndex::from_byte(sender),
                    source: RobotIndex::from_byte(source),
                    version,
                    seq,
                    part,
                    parts,
                    landmarks: landmarks.clone(),
                })
            })
    }

    proptest! {
        // 256 cases in the test suite; `make fuzz` sets PROPTEST_CASES for a longer run.
        #![proptest_config(ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(256)
        ))]

        #[test]
        fn round_trip_within_quantisation(p in arb_packet()) {
            let bytes = encode(&p).unwrap();
            prop_assert_eq!(bytes.len(), p.encoded_len());
            let q = decode(&bytes).unwrap();
            prop_assert_eq!(
                (q.sender, q.source, q.version, q.seq, q.part, q.parts),
                (p.sender, p.source, p.version, p.seq, p.part, p.parts)
            );
            prop_assert_eq!(q.landmarks.len(), p.landmarks.len());
            for (a, b) in p.landmarks.iter().zip(&q.landmarks) {
                prop_assert_eq!((a.key, a.tag_id), (b.key, b.tag_id));
                prop_assert!((a.position - b.position).amax() <= 0.5e-3 + 1e-9);
                prop_assert!(a.rotation.angle_to(&b.rotation) < 2e-4);
                let (ca, cb) = (a.information.try_inverse().unwrap(), b.information.try_inverse().unwrap());
                prop_assert!(rel_frobenius(&cb, &ca) < COV_REL_TOL, "cov {}", rel_frobenius(&cb, &ca));
                prop_assert!(rel_frobenius(&b.information, &a.information) < COV_REL_TOL);
                prop_assert!(b.information.cholesky().is_some());
            }
        }

        #[test]
        fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
            let _ = decode(&bytes);
            // With a valid magic and version the deeper paths run too.
            let mut b = bytes;
            if b.len() >= 2 {
                b[0] = MAGIC;
                b[1] = FORMAT_VERSION;
            }
            // What decodes holds no more entries than its bytes carry: the count field cannot
            // make the decoder allocate beyond the packet's size.
            if let Ok(p) = decode(&b) {
                prop_assert_eq!(encoded_len(p.landmarks.len()), b.len());
            }
        }

        #[test]
        fn single_bit_flips_never_decode(p in arb_packet(), bit in any::<prop::sample::Index>()) {
            let mut bytes = encode(&p).unwrap();
            let i = bit.index(bytes.len() * 8);
            bytes[i / 8] ^= 1 << (i % 8);
            prop_assert!(decode(&bytes).is_err());
        }

        #[test]
        fn valid_checksum_garbage_decodes_spd(body in prop::collection::vec(any::<u8>(), 0..(8 * ENTRY_BYTES))) {
            // Any bytes behind a valid header and CRC must still decode to SPD information.
            let n = body.len() / ENTRY_BYTES;
            let mut b = vec![MAGIC, FORMAT_VERSION, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, u8::try_from(n).unwrap()];
            b.extend_from_slice(&body[..n * ENTRY_BYTES]);
            let crc = crc32(&b);
            b.extend_from_slice(&crc.to_le_bytes());
            let p = decode(&b).unwrap();
            for e in &p.landmarks {
                prop_assert!(e.information.cholesky().is_some());
                prop_assert!(e.position.iter().all(|x| x.is_finite()));
            }
        }
    }
}
