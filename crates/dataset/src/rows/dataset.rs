//! Rows of the DATASET/ tables (what `nekton generate` writes).

use nalgebra::{Isometry3, Vector2, Vector3};

use super::{f64_where, robot};
use crate::csv::{Fields, RowWriter, TableRow, TimeOrder};
use crate::error::Result;
use crate::types::{LandmarkId, Nanos, TagId};

/// `world/landmarks.csv`: the true pose of each physical tag.
#[derive(Clone, Debug, PartialEq)]
pub struct LandmarkRow {
    /// The physical landmark.
    pub landmark: LandmarkId,
    /// Its tag id (ids may repeat).
    pub tag_id: TagId,
    /// Edge length of the tag's black border, metres (> 0).
    pub size_m: f64,
    /// `T_W_T`: columns `x,y,z,qw,qx,qy,qz`.
    pub world_from_tag: Isometry3<f64>,
}

impl TableRow for LandmarkRow {
    fn header() -> &'static str {
        "#landmark,tag_id,size_m,x,y,z,qw,qx,qy,qz"
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            landmark: LandmarkId(f.u32()?),
            tag_id: f.tag_id()?,
            size_m: f64_where(f, "positive", |v| v > 0.0)?,
            world_from_tag: f.pose_wxyz()?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.u64(self.landmark.0.into());
        out.u64(self.tag_id.0.into());
        out.f64(self.size_m)?;
        out.pose_wxyz(&self.world_from_tag)
    }
}

/// `comm/links.csv`: the acoustic link between two robots in one comm slot.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkRow {
    /// Slot time (several rows, one per robot pair, share it).
    pub timestamp: Nanos,
    /// Sending robot.
    pub from: String,
    /// Receiving robot.
    pub to: String,
    /// Distance between the robots, metres.
    pub range_m: f64,
    /// Link strength D ∈ [0, 1].
    pub strength: f64,
    /// Whether the slot's packet got through (adjacency A), written 0|1.
    pub delivered: bool,
}

impl TableRow for LinkRow {
    const ORDER: TimeOrder = TimeOrder::NonDecreasing;

    fn header() -> &'static str {
        "#timestamp [ns],from,to,range_m,strength,delivered"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            timestamp: f.nanos()?,
            from: robot(f)?,
            to: robot(f)?,
            range_m: f.f64()?,
            strength: f.f64()?,
            delivered: f.bool01()?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.str(&self.from)?;
        out.str(&self.to)?;
        out.f64s([self.range_m, self.strength])?;
        out.bool01(self.delivered);
        Ok(())
    }
}

/// `<robot>/cam0/data.csv`: one camera frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CameraFrameRow {
    /// Exposure time.
    pub timestamp: Nanos,
    /// Image file name inside `cam0/data/` (`<ns>.png`).
    pub filename: String,
}

impl TableRow for CameraFrameRow {
    const ORDER: TimeOrder = TimeOrder::StrictlyIncreasing;

    fn header() -> &'static str {
        "#timestamp [ns],filename"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            timestamp: f.nanos()?,
            filename: f.str()?.to_string(),
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.str(&self.filename)
    }
}

/// `<robot>/imu0/data.csv`: one IMU sample, in the sensor frame S (= B).
#[derive(Clone, Debug, PartialEq)]
pub struct ImuRow {
    /// Sample time.
    pub timestamp: Nanos,
    /// Angular velocity `w_RS_S`, rad/s.
    pub gyro: Vector3<f64>,
    /// Specific force `a_RS_S`, m/s².
    pub accel: Vector3<f64>,
}

impl TableRow for ImuRow {
    const ORDER: TimeOrder = TimeOrder::StrictlyIncreasing;

    fn header() -> &'static str {
        "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],\
         a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            timestamp: f.nanos()?,
            gyro: f.vector3()?,
            accel: f.vector3()?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.f64s(self.gyro.iter().chain(self.accel.iter()).copied())
    }
}

/// `<robot>/depth0/data.csv`: one pressure-depth sample.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthRow {
    /// Sample time.
    pub timestamp: Nanos,
    /// Depth below the surface, metres, positive down.
    pub depth_m: f64,
}

impl TableRow for DepthRow {
    const ORDER: TimeOrder = TimeOrder::StrictlyIncreasing;

    fn header() -> &'static str {
        "#timestamp [ns],depth [m]"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            timestamp: f.nanos()?,
            depth_m: f.f64()?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.f64(self.depth_m)
    }
}

/// `<robot>/groundtruth/data.csv`: the true state (EuRoC's 17 columns; R = W, S = B).
#[derive(Clone, Debug, PartialEq)]
pub struct GroundTruthRow {
    /// State time.
    pub timestamp: Nanos,
    /// `T_W_B`: `p_RS_R` and `q_RS` (w first).
    pub world_from_body: Isometry3<f64>,
    /// `v_RS_R`: velocity in W, m/s.
    pub velocity: Vector3<f64>,
    /// `b_w_RS_S`: gyroscope bias, rad/s.
    pub gyro_bias: Vector3<f64>,
    /// `b_a_RS_S`: accelerometer bias, m/s².
    pub accel_bias: Vector3<f64>,
}

impl TableRow for GroundTruthRow {
    const ORDER: TimeOrder = TimeOrder::StrictlyIncreasing;

    fn header() -> &'static str {
        "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],\
         q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z [],\
         v_RS_R_x [m s^-1],v_RS_R_y [m s^-1],v_RS_R_z [m s^-1],\
         b_w_RS_S_x [rad s^-1],b_w_RS_S_y [rad s^-1],b_w_RS_S_z [rad s^-1],\
         b_a_RS_S_x [m s^-2],b_a_RS_S_y [m s^-2],b_a_RS_S_z [m s^-2]"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            timestamp: f.nanos()?,
            world_from_body: f.pose_wxyz()?,
            velocity: f.vector3()?,
            gyro_bias: f.vector3()?,
            accel_bias: f.vector3()?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.pose_wxyz(&self.world_from_body)?;
        let vectors = [&self.velocity, &self.gyro_bias, &self.accel_bias];
        out.f64s(vectors.into_iter().flat_map(|v| v.iter().copied()))
    }
}

/// `<robot>/labels/visible.csv`: a tag the camera sees in one frame (exact, from the renderer).
#[derive(Clone, Debug, PartialEq)]
pub struct VisibleRow {
    /// Frame time (several tags share it).
    pub timestamp: Nanos,
    /// The physical landmark.
    pub landmark: LandmarkId,
    /// Its tag id.
    pub tag_id: TagId,
    /// Distorted pixel coordinates of the 4 outer border corners, apriltag order.
    pub corners: [Vector2<f64>; 4],
    /// Camera-to-tag-centre distance, metres.
    pub distance_m: f64,
    /// Fraction of the tag's area unoccluded and inside the image, in [0, 1].
    pub visible_fraction: f64,
    /// Fraction of the tag's projected area inside the image, in (0, 1]; exactly 1 when all of
    /// its outline is (then all four corners are in `corners`' image). Format version 2; a
    /// version-1 dataset reads as 1 (it listed only such tags).
    pub in_image_fraction: f64,
}

impl VisibleRow {
    /// The whole black square is inside the image (all four corners seen).
    pub fn is_whole_in_image(&self) -> bool {
        self.in_image_fraction >= 1.0
    }

    fn parse_v1(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            timestamp: f.nanos()?,
            landmark: LandmarkId(f.u32()?),
            tag_id: f.tag_id()?,
            corners: f.corners()?,
            distance_m: f.f64()?,
            visible_fraction: f.f64()?,
            in_image_fraction: 1.0,
        })
    }
}

impl TableRow for VisibleRow {
    const ORDER: TimeOrder = TimeOrder::NonDecreasing;

    fn header() -> &'static str {
        "#timestamp [ns],landmark,tag_id,c0x,c0y,c1x,c1y,c2x,c2y,c3x,c3y,distance_m,\
         visible_fraction,in_image_fraction"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        let mut row = Self::parse_v1(f)?;
        row.in_image_fraction = f64_where(f, "in (0, 1]", |v| v > 0.0 && v <= 1.0)?;
        Ok(row)
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.u64(self.landmark.0.into());
        out.u64(self.tag_id.0.into());
        out.corners(&self.corners)?;
        out.f64s([
            self.distance_m,
            self.visible_fraction,
            self.in_image_fraction,
        ])
    }
}

/// `labels/visible.csv` of a format-version-1 dataset (no `in_image_fraction`; only tags wholly
/// inside the image were listed). Written only by tests that make an old dataset.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct VisibleRowV1(pub VisibleRow);

impl TableRow for VisibleRowV1 {
    const ORDER: TimeOrder = TimeOrder::NonDecreasing;

    fn header() -> &'static str {
        "#timestamp [ns],landmark,tag_id,c0x,c0y,c1x,c1y,c2x,c2y,c3x,c3y,distance_m,\
         visible_fraction"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.0.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        VisibleRow::parse_v1(f).map(Self)
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        let r = &self.0;
        out.nanos(r.timestamp);
        out.u64(r.landmark.0.into());
        out.u64(r.tag_id.0.into());
        out.corners(&r.corners)?;
        out.f64s([r.distance_m, r.visible_fraction])
    }
}

#[cfg(test)]
mod tests {
    use std::fs;

    use nalgebra::UnitQuaternion;
    use proptest::prelude::*;

    use super::*;
    use crate::csv::read_rows;
    use crate::rows::test_util::{finite, pose, round_trip, vector};

    #[test]
    fn headers_are_the_contract() {
        assert_eq!(ImuRow::header().split(',').count(), 7);
        assert_eq!(GroundTruthRow::header().split(',').count(), 17);
        assert!(!ImuRow::header().contains(", "));
        assert!(!GroundTruthRow::header().contains(", "));
        assert!(GroundTruthRow::header().contains(",q_RS_w [],q_RS_x [],"));
    }

    #[test]
    fn landmarks_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<LandmarkRow> = (0..3)
            .map(|i| LandmarkRow {
                landmark: LandmarkId(i),
                tag_id: TagId(i % 2),
                size_m: 0.25,
                world_from_tag: pose(f64::from(i)),
            })
            .collect();
        round_trip(dir.path(), "world/landmarks.csv", &rows);
    }

    #[test]
    fn links_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let link = |t: u64, from: &str, to: &str, delivered: bool| LinkRow {
            timestamp: Nanos(t),
            from: from.into(),
            to: to.into(),
            range_m: 12.345678901234567,
            strength: 0.1 + 0.2,
            delivered,
        };
        let rows = [
            link(0, "auv0", "auv1", true),
            link(0, "auv1", "auv0", false),
            link(1_000_000_000, "auv0", "auv1", false),
        ];
        round_trip(dir.path(), "comm/links.csv", &rows);
    }

    #[test]
    fn links_reject_bad_flag_and_robot() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("links.csv");
        let header = LinkRow::header();
        fs::write(&path, format!("{header}\n0,auv0,auv1,1,0.5,2\n")).unwrap();
        let msg = read_rows::<LinkRow>(&path).unwrap_err().to_string();
        assert!(
            msg.contains("links.csv:2:6: field `delivered`: expected 0 or 1"),
            "{msg}"
        );
        fs::write(&path, format!("{header}\n0,auv0,a b,1,0.5,1\n")).unwrap();
        let msg = read_rows::<LinkRow>(&path).unwrap_err().to_string();
        assert!(msg.contains("links.csv:2:3: robot name"), "{msg}");
    }

    #[test]
    fn camera_frames_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<CameraFrameRow> = [100u64, 200, 300]
            .iter()
            .map(|&t| CameraFrameRow {
                timestamp: Nanos(t),
                filename: format!("{t}.png"),
            })
            .collect();
        round_trip(dir.path(), "cam0/data.csv", &rows);
    }

    #[test]
    fn imu_and_depth_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let imu: Vec<ImuRow> = (0..4)
            .map(|i| ImuRow {
                timestamp: Nanos(5_000_000 * i),
                gyro: vector(i as f64),
                accel: Vector3::new(1e-310, -9.81, f64::MAX),
            })
            .collect();
        round_trip(dir.path(), "imu0/data.csv", &imu);
        let depth: Vec<DepthRow> = (0..4)
            .map(|i| DepthRow {
                timestamp: Nanos(u64::MAX - 4 + i),
                depth_m: 7.5 + 1.0 / (i as f64 + 3.0),
            })
            .collect();
        round_trip(dir.path(), "depth0/data.csv", &depth);
    }

    #[test]
    fn groundtruth_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<GroundTruthRow> = (0..3)
            .map(|i| GroundTruthRow {
                timestamp: Nanos(1_403_636_579_763_555_584 + i),
                world_from_body: pose(i as f64),
                velocity: vector(1.0 + i as f64),
                gyro_bias: Vector3::new(1.9e-5, -0.0, 0.0),
                accel_bias: vector(2.0),
            })
            .collect();
        round_trip(dir.path(), "groundtruth/data.csv", &rows);
    }

    #[test]
    fn rejects_non_unit_quaternion() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("world").join("landmarks.csv");
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        let header = LandmarkRow::header();
        fs::write(
            &path,
            format!("{header}\n0,3,0.25,1,2,3,1,0,0,0\n1,3,0.25,1,2,3,0.9,0,0,0\n"),
        )
        .unwrap();
        let msg = read_rows::<LandmarkRow>(&path).unwrap_err().to_string();
        assert!(
            msg.contains("landmarks.csv:3:7: quaternion (qw,qx,qy,qz) has norm 0.9"),
            "{msg}"
        );
    }

    #[test]
    fn nearly_unit_quaternion_is_normalised() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("landmarks.csv");
        let header = LandmarkRow::header();
        fs::write(&path, format!("{header}\n0,3,0.25,1,2,3,1.0000005,0,0,0\n")).unwrap();
        let rows = read_rows::<LandmarkRow>(&path).unwrap();
        assert_eq!(rows[0].world_from_tag.rotation, UnitQuaternion::identity());
    }

    #[test]
    fn rejects_non_positive_tag_size() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("landmarks.csv");
        let header = LandmarkRow::header();
        fs::write(&path, format!("{header}\n0,3,0,1,2,3,1,0,0,0\n")).unwrap();
        let msg = read_rows::<LandmarkRow>(&path).unwrap_err().to_string();
        assert!(
            msg.contains("landmarks.csv:2:3: field `size_m` = 0: must be positive"),
            "{msg}"
        );
    }

    #[test]
    fn visible_labels_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let corners = [
            Vector2::new(10.5, 20.25),
            Vector2::new(-3.0, 1.0 / 7.0),
            Vector2::new(639.999, 0.0),
            Vector2::new(1e-9, 479.5),
        ];
        let rows: Vec<VisibleRow> = [(7u64, 0u32), (7, 1), (8, 0)]
            .iter()
            .map(|&(t, l)| VisibleRow {
                timestamp: Nanos(t),
                landmark: LandmarkId(l),
                tag_id: TagId(l + 10),
                corners,
                distance_m: 2.5,
                visible_fraction: 0.75,
                in_image_fraction: 0.8 + f64::from(l) * 0.2,
            })
            .collect();
        round_trip(dir.path(), "labels/visible.csv", &rows);
    }

    #[test]
    fn rejects_in_image_fraction_outside_0_1() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("visible.csv");
        let header = VisibleRow::header();
        for bad in ["0", "1.5", "-0.1"] {
            fs::write(
                &path,
                format!("{header}\n7,0,3,1,1,2,1,2,2,1,2,2.5,0.5,{bad}\n"),
            )
            .unwrap();
            let msg = read_rows::<VisibleRow>(&path).unwrap_err().to_string();
            assert!(
                msg.contains("visible.csv:2:14: field `in_image_fraction`"),
                "{bad}: {msg}"
            );
        }
    }

    proptest! {
        #[test]
        fn imu_rows_round_trip_bit_identical(
            samples in prop::collection::vec((0u64..1_000_000, prop::array::uniform6(finite())), 1..20)
        ) {
            let dir = tempfile::tempdir().unwrap();
            let mut t = 0u64;
            let rows: Vec<ImuRow> = samples.iter().map(|(dt, v)| {
                t += dt + 1;
                ImuRow {
                    timestamp: Nanos(t),
                    gyro: Vector3::new(v[0], v[1], v[2]),
                    accel: Vector3::new(v[3], v[4], v[5]),
                }
            }).collect();
            round_trip(dir.path(), "imu0/data.csv", &rows);
        }

    }
}
