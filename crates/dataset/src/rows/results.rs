//! Rows of the RESULTS/ tables (what `nekton run` writes).

use nalgebra::{Isometry3, Matrix6, SMatrix, Vector2, Vector3};

use super::f64_where;
use crate::csv::{Fields, RowWriter, TableRow, TimeOrder};
use crate::error::Result;
use crate::types::{AssociationTarget, LandmarkKey, Nanos, TagId};

/// `<robot>/timing.csv`: one camera frame's wall times and the map's size after it. Wall times
/// differ from run to run (the only RESULTS/ file besides `timing.json` that does).
#[derive(Clone, Debug, PartialEq)]
pub struct FrameTimingRow {
    /// Frame time.
    pub timestamp: Nanos,
    /// Front-end (detection, pose, rejection; the labels front-end's mean per frame), ms.
    pub frontend_ms: f64,
    /// Data association (prediction, marginals, gating, JCBB), ms.
    pub association_ms: f64,
    /// The filter: motion and depth updates since the previous frame, the tag update,
    /// sparsification, mean recovery and the pose covariance, ms (with the robot's own-map
    /// filter in a decentral team).
    pub backend_ms: f64,
    /// Landmarks in the robot's map after the frame.
    pub landmarks: u64,
    /// Of those, the ones linked to the robot (SEIF/ESEIF active set; all of them for the EKF).
    pub active: u64,
}

impl TableRow for FrameTimingRow {
    const ORDER: TimeOrder = TimeOrder::StrictlyIncreasing;

    fn header() -> &'static str {
        "#timestamp [ns],frontend_ms,association_ms,backend_ms,landmarks,active"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        let ms = |f: &mut Fields<'_>| f64_where(f, ">= 0", |v| v >= 0.0);
        Ok(Self {
            timestamp: f.nanos()?,
            frontend_ms: ms(f)?,
            association_ms: ms(f)?,
            backend_ms: ms(f)?,
            landmarks: f.u64()?,
            active: f.u64()?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.f64s([self.frontend_ms, self.association_ms, self.backend_ms])?;
        out.u64(self.landmarks);
        out.u64(self.active);
        Ok(())
    }
}

/// `<robot>/covariance.csv`: the pose covariance at one camera frame.
#[derive(Clone, Debug, PartialEq)]
pub struct CovarianceRow {
    /// Frame time.
    pub timestamp: Nanos,
    /// 6x6 covariance of the pose error [position in W (m); rotation right-perturbation in B
    /// (rad)], written row-major as `c00,c01,...,c55`.
    pub covariance: Matrix6<f64>,
}

impl TableRow for CovarianceRow {
    const ORDER: TimeOrder = TimeOrder::StrictlyIncreasing;

    fn header() -> &'static str {
        "#timestamp [ns],\
         c00,c01,c02,c03,c04,c05,c10,c11,c12,c13,c14,c15,c20,c21,c22,c23,c24,c25,\
         c30,c31,c32,c33,c34,c35,c40,c41,c42,c43,c44,c45,c50,c51,c52,c53,c54,c55"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        let timestamp = f.nanos()?;
        let mut covariance = Matrix6::zeros();
        for row in 0..6 {
            for col in 0..6 {
                covariance[(row, col)] = f.f64()?;
            }
        }
        Ok(Self {
            timestamp,
            covariance,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        // nalgebra stores column-major; the file is row-major.
        out.f64s(self.covariance.transpose().iter().copied())
    }
}

/// `<robot>/detections.csv`: one tag detection of the front-end.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectionRow {
    /// Frame time (several detections share it).
    pub timestamp: Nanos,
    /// Index of the detection within its frame.
    pub detection: u32,
    /// Decoded tag id.
    pub tag_id: TagId,
    /// Refined pixel corners, apriltag order.
    pub corners: [Vector2<f64>; 4],
    /// apriltag's decision margin.
    pub decision_margin: f64,
    /// Number of corrected bits.
    pub hamming: u32,
}

impl TableRow for DetectionRow {
    const ORDER: TimeOrder = TimeOrder::NonDecreasing;

    fn header() -> &'static str {
        "#timestamp [ns],detection,tag_id,c0x,c0y,c1x,c1y,c2x,c2y,c3x,c3y,decision_margin,hamming"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            timestamp: f.nanos()?,
            detection: f.u32()?,
            tag_id: f.tag_id()?,
            corners: f.corners()?,
            decision_margin: f.f64()?,
            hamming: f.u32()?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.u64(self.detection.into());
        out.u64(self.tag_id.0.into());
        out.corners(&self.corners)?;
        out.f64(self.decision_margin)?;
        out.u64(self.hamming.into());
        Ok(())
    }
}

/// `<robot>/associations.csv`: what one detection was associated with.
#[derive(Clone, Debug, PartialEq)]
pub struct AssociationRow {
    /// Frame time.
    pub timestamp: Nanos,
    /// The detection's index within its frame (as in `detections.csv`).
    pub detection: u32,
    /// Existing landmark, `new:<k>`, or `reject`.
    pub landmark_key: AssociationTarget,
    /// How the association was decided (free word, e.g. `id`, `pose`, `mahalanobis`).
    pub method: String,
    /// The method's score (its meaning depends on the method).
    pub score: f64,
}

impl TableRow for AssociationRow {
    const ORDER: TimeOrder = TimeOrder::NonDecreasing;

    fn header() -> &'static str {
        "#timestamp [ns],detection,landmark_key,method,score"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            timestamp: f.nanos()?,
            detection: f.u32()?,
            landmark_key: f.parse_with()?,
            method: f.str()?.to_string(),
            score: f.f64()?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.u64(self.detection.into());
        out.display(&self.landmark_key)?;
        out.str(&self.method)?;
        out.f64(self.score)
    }
}

/// `<robot>/predictions.csv` (written on request: `nekton run --predictions`): one landmark
/// the associator predicted for a frame, before the frame's detections were associated.
#[derive(Clone, Debug, PartialEq)]
pub struct PredictionRow {
    /// Frame time (several predictions share it).
    pub timestamp: Nanos,
    /// The landmark's key, named as `associations.csv` names it.
    pub landmark_key: LandmarkKey,
    /// The tag id it carries.
    pub tag_id: TagId,
    /// Predicted pixel corners (distorted), apriltag order.
    pub corners: [Vector2<f64>; 4],
    /// The innovation covariance the gate uses, `S = H Σ Hᵀ + σ² I` (px², corners stacked
    /// `c0x c0y … c3x c3y`), symmetric; written as its upper triangle row by row
    /// (`s00,s01,…,s07,s11,…,s77`: 36 values).
    pub innovation_covariance: SMatrix<f64, 8, 8>,
}

/// `s00,…,s77`: the upper triangle of the 8×8 innovation covariance, row by row.
fn upper_triangle_names() -> String {
    let mut names = Vec::with_capacity(36);
    for i in 0..8 {
        for j in i..8 {
            names.push(format!("s{i}{j}"));
        }
    }
    names.join(",")
}

impl TableRow for PredictionRow {
    const ORDER: TimeOrder = TimeOrder::NonDecreasing;

    fn header() -> &'static str {
        static HEADER: std::sync::OnceLock<String> = std::sync::OnceLock::new();
        HEADER.get_or_init(|| {
            format!(
                "#timestamp [ns],landmark_key,tag_id,c0x,c0y,c1x,c1y,c2x,c2y,c3x,c3y,{}",
                upper_triangle_names()
            )
        })
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        let timestamp = f.nanos()?;
        let landmark_key = f.parse_with()?;
        let tag_id = f.tag_id()?;
        let corners = f.corners()?;
        let mut s = SMatrix::<f64, 8, 8>::zeros();
        for i in 0..8 {
            for j in i..8 {
                let v = if i == j {
                    f64_where(f, "≥ 0 (a variance)", |v| v >= 0.0)?
                } else {
                    f.f64()?
                };
                s[(i, j)] = v;
                s[(j, i)] = v;
            }
        }
        Ok(Self {
            timestamp,
            landmark_key,
            tag_id,
            corners,
            innovation_covariance: s,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.display(&self.landmark_key)?;
        out.u64(self.tag_id.0.into());
        out.corners(&self.corners)?;
        let s = &self.innovation_covariance;
        out.f64s((0..8).flat_map(|i| (i..8).map(move |j| s[(i, j)])))
    }
}

/// `map/landmarks.csv`: one landmark of the fused map after the last merge.
#[derive(Clone, Debug, PartialEq)]
pub struct MapLandmarkRow {
    /// The landmark's key.
    pub landmark_key: LandmarkKey,
    /// Its tag id.
    pub tag_id: TagId,
    /// Estimated `T_W_T`: `x,y,z,qw,qx,qy,qz`.
    pub world_from_tag: Isometry3<f64>,
    /// `sxx,syy,szz`: the diagonal of the position covariance in W, m² (each ≥ 0).
    pub position_variance: Vector3<f64>,
}

impl TableRow for MapLandmarkRow {
    fn header() -> &'static str {
        "#landmark_key,tag_id,x,y,z,qw,qx,qy,qz,sxx,syy,szz"
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        let landmark_key = f.parse_with()?;
        let tag_id = f.tag_id()?;
        let world_from_tag = f.pose_wxyz()?;
        let non_negative = |v: f64| v >= 0.0;
        let position_variance = Vector3::new(
            f64_where(f, "≥ 0", non_negative)?,
            f64_where(f, "≥ 0", non_negative)?,
            f64_where(f, "≥ 0", non_negative)?,
        );
        Ok(Self {
            landmark_key,
            tag_id,
            world_from_tag,
            position_variance,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.display(&self.landmark_key)?;
        out.u64(self.tag_id.0.into());
        out.pose_wxyz(&self.world_from_tag)?;
        out.f64s(self.position_variance.iter().copied())
    }
}

#[cfg(test)]
mod tests {
    use std::fs;

    use super::*;
    use crate::csv::read_rows;
    use crate::rows::test_util::{pose, round_trip, vector};

    #[test]
    fn frame_timing_round_trips_and_rejects_negative_times() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<FrameTimingRow> = (0..3u64)
            .map(|i| FrameTimingRow {
                timestamp: Nanos(100_000_000 * i),
                frontend_ms: 23.5 + i as f64,
                association_ms: 0.25,
                backend_ms: 1.0 / 3.0,
                landmarks: 10 * i,
                active: i,
            })
            .collect();
        round_trip(dir.path(), "auv0/timing.csv", &rows);
        let path = dir.path().join("auv0/timing.csv");
        let text = fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with(
                "#timestamp [ns],frontend_ms,association_ms,backend_ms,landmarks,active\n"
            ),
            "{text}"
        );
        fs::write(
            &path,
            format!("{}\n5,1,-0.5,2,3,1\n", FrameTimingRow::header()),
        )
        .unwrap();
        let msg = read_rows::<FrameTimingRow>(&path).unwrap_err().to_string();
        assert!(
            msg.contains("timing.csv:2:3: field `association_ms` = -0.5"),
            "{msg}"
        );
    }

    #[test]
    fn covariance_round_trip_row_major() {
        let dir = tempfile::tempdir().unwrap();
        let covariance = Matrix6::from_fn(|r, c| (r * 6 + c) as f64 + 0.1);
        let rows = [
            CovarianceRow {
                timestamp: Nanos(1),
                covariance,
            },
            CovarianceRow {
                timestamp: Nanos(2),
                covariance: covariance * 1e-7,
            },
        ];
        round_trip(dir.path(), "auv0/covariance.csv", &rows);
        let text = fs::read_to_string(dir.path().join("auv0/covariance.csv")).unwrap();
        let first = text.lines().nth(1).unwrap();
        assert!(
            first.starts_with("1,0.1,1.1,2.1,3.1,4.1,5.1,6.1,"),
            "{first}"
        );
        assert_eq!(text.lines().next().unwrap().split(',').count(), 37);
    }

    #[test]
    fn detections_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<DetectionRow> = [(5u64, 0u32), (5, 1), (9, 0)]
            .iter()
            .map(|&(t, d)| DetectionRow {
                timestamp: Nanos(t),
                detection: d,
                tag_id: TagId(586),
                corners: [Vector2::new(1.25, 2.0); 4],
                decision_margin: 71.33333333333333,
                hamming: d,
            })
            .collect();
        round_trip(dir.path(), "detections.csv", &rows);
    }

    #[test]
    fn associations_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let key = LandmarkKey {
            robot: "auv0".into(),
            index: 3,
        };
        let targets = [
            AssociationTarget::Existing(key),
            AssociationTarget::New(4),
            AssociationTarget::Reject,
        ];
        let rows: Vec<AssociationRow> = targets
            .into_iter()
            .enumerate()
            .map(|(i, landmark_key)| AssociationRow {
                timestamp: Nanos(10),
                detection: u32::try_from(i).unwrap(),
                landmark_key,
                method: "mahalanobis".into(),
                score: 0.5 / (i as f64 + 1.0),
            })
            .collect();
        round_trip(dir.path(), "associations.csv", &rows);
        let text = fs::read_to_string(dir.path().join("associations.csv")).unwrap();
        assert!(
            text.contains("\n10,0,auv0:3,mahalanobis,0.5\n10,1,new:4,"),
            "{text}"
        );
    }

    #[test]
    fn associations_reject_bad_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("associations.csv");
        let header = AssociationRow::header();
        fs::write(&path, format!("{header}\n1,0,auv0,id,1\n")).unwrap();
        let msg = read_rows::<AssociationRow>(&path).unwrap_err().to_string();
        assert!(
            msg.contains("associations.csv:2:3: field `landmark_key`"),
            "{msg}"
        );
    }

    #[test]
    fn predictions_round_trip_symmetric_and_reject_a_negative_variance() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = SMatrix::<f64, 8, 8>::zeros();
        for i in 0..8 {
            for j in 0..8 {
                s[(i, j)] = if i == j {
                    2.0 + i as f64 / 3.0
                } else {
                    -0.0 - 1e-7 * (i + j) as f64
                };
            }
        }
        let rows = vec![PredictionRow {
            timestamp: Nanos(7),
            landmark_key: LandmarkKey {
                robot: "auv1".into(),
                index: 12,
            },
            tag_id: TagId(5),
            corners: [
                Vector2::new(1.0, 2.5),
                Vector2::new(-3.25, 4.0),
                Vector2::new(5.0, 1e-300),
                Vector2::new(639.5, 479.5),
            ],
            innovation_covariance: s,
        }];
        round_trip(dir.path(), "predictions.csv", &rows);
        let path = dir.path().join("predictions.csv");
        let text = fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap();
        assert!(
            header.starts_with("#timestamp [ns],landmark_key,tag_id,c0x,c0y,")
                && header.ends_with(",s66,s67,s77")
                && header.contains(",c3y,s00,s01,"),
            "{header}"
        );
        assert_eq!(header.split(',').count(), 3 + 8 + 36);
        let row = lines.next().unwrap();
        assert!(row.starts_with("7,auv1:12,5,1,2.5,-3.25,4,"), "{row}");
        let bad = row.replacen(",2,", ",-2,", 1);
        assert_ne!(bad, row, "s00 is 2");
        fs::write(&path, format!("{header}\n{bad}\n")).unwrap();
        let msg = read_rows::<PredictionRow>(&path).unwrap_err().to_string();
        assert!(
            msg.contains("predictions.csv:2:12: field `s00` = -2: must be ≥ 0"),
            "{msg}"
        );
    }

    #[test]
    fn map_landmarks_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<MapLandmarkRow> = (0..3)
            .map(|i| MapLandmarkRow {
                landmark_key: LandmarkKey {
                    robot: format!("auv{i}"),
                    index: i,
                },
                tag_id: TagId(i),
                world_from_tag: pose(f64::from(i)),
                position_variance: vector(f64::from(i)).abs(),
            })
            .collect();
        round_trip(dir.path(), "map/landmarks.csv", &rows);
    }
}
