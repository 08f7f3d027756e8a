//! Where a robot's camera has looked: the negative evidence of a merge. A landmark that another
//! robot's alignment puts where this robot's camera looked, and that this robot never mapped,
//! says the alignment is wrong ([`nekton_merge::team::Member::had_in_view`]).

use std::collections::BTreeMap;

use nalgebra::Vector3;
use nekton_geom::Pose;
use nekton_seif::measure::CameraRig;

/// A view is kept when the camera has moved this far since the last kept one, metres: a
/// fraction of the footprint, so that the kept views cover what the camera saw.
const KEEP_EVERY_M: f64 = 0.25;
/// Or turned this far, radians.
const KEEP_EVERY_RAD: f64 = 0.1;
/// Size of the grid cells the views are filed under by camera x–y, metres.
const CELL_M: f64 = 2.0;
/// A point counts as seen only this far inside the image, as a fraction of the image's width
/// (a tag there lies whole in the image).
const MARGIN_OF_WIDTH: f64 = 0.1;
/// A point counts as seen only up to this multiple of the farthest tag the robot has detected
/// (beyond, the water may have hidden it).
const RANGE_OF_FARTHEST: f64 = 1.1;

/// The camera poses of one robot's frames (its estimates then, in its map frame), thinned to
/// one per [`KEEP_EVERY_M`] of travel, and the farthest tag it detected.
#[derive(Debug, Clone)]
pub(crate) struct ViewLog {
    rig: Option<CameraRig>,
    /// `(frame time ns, T_M_C)`, in time order.
    kept: Vec<(u64, Pose)>,
    /// Indices into `kept` by camera x–y cell.
    cells: BTreeMap<(i64, i64), Vec<usize>>,
    /// The farthest tag detected (camera-frame depth), metres, and the views' largest reach
    /// on the seabed from the camera's x–y.
    farthest_m: f64,
}

impl ViewLog {
    /// A log for a robot with camera `rig` (`None`: no camera, nothing is ever in view).
    pub(crate) fn new(rig: Option<CameraRig>) -> Self {
        Self {
            rig,
            kept: Vec::new(),
            cells: BTreeMap::new(),
            farthest_m: 0.0,
        }
    }

    /// Records frame `t_ns` at body pose `map_from_body`, where the robot detected tags at
    /// camera-frame depths `depths`.
    pub(crate) fn record(
        &mut self,
        t_ns: u64,
        map_from_body: &Pose,
        depths: impl Iterator<Item = f64>,
    ) {
        let Some(rig) = self.rig else {
            return;
        };
        for d in depths {
            if d.is_finite() && d > self.farthest_m {
                self.farthest_m = d;
            }
        }
        let camera = *map_from_body * rig.body_from_camera;
        if let Some((_, last)) = self.kept.last() {
            let moved = (camera.translation - last.translation).norm();
            let turned = last.rotation.angle_to(&camera.rotation);
            if moved < KEEP_EVERY_M && turned < KEEP_EVERY_RAD {
                return;
            }
        }
        let cell = cell_of(&camera.translation);
        self.cells.entry(cell).or_default().push(self.kept.len());
        self.kept.push((t_ns, camera));
    }

    /// Whether some kept view no later than `until_ns` had `p` (map frame) in front of the
    /// camera, within the range of the farthest tag detected, and a tenth of the image's width
    /// inside it. Only views whose camera lies within that range of `p` in x–y are projected.
    pub(crate) fn had_in_view(&self, p: &Vector3<f64>, until_ns: u64) -> bool {
        let Some(rig) = self.rig else {
            return false;
        };
        let range = self.farthest_m * RANGE_OF_FARTHEST;
        if range <= 0.0 {
            return false;
        }
        let margin = f64::from(rig.camera.width) * MARGIN_OF_WIDTH;
        // Cells within `range` of p in x–y; the ratio is a small whole number of cells.
        #[allow(clippy::cast_possible_truncation)]
        let reach = (range / CELL_M).ceil() as i64;
        let (cx, cy) = cell_of(p);
        for dx in -reach..=reach {
            for dy in -reach..=reach {
                for &i in self.cells.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    let (t, camera) = &self.kept[i];
                    if *t > until_ns {
                        continue;
                    }
                    let q = camera.inverse().transform_point(p);
                    if q.z <= 0.05 || q.norm() > range {
                        continue;
                    }
                    if let Some(px) = rig.camera.project(&q)
                        && rig.camera.in_image(&px, margin)
                    {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Views kept so far.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.kept.len()
    }
}

fn cell_of(p: &Vector3<f64>) -> (i64, i64) {
    // A grid cell, not a value: coordinates beyond ±2^63 cells saturate into the edge cell.
    #[allow(clippy::cast_possible_truncation)]
    let c = ((p.x / CELL_M).floor() as i64, (p.y / CELL_M).floor() as i64);
    c
}

#[cfg(test)]
mod tests {
    use nalgebra::UnitQuaternion;
    use nekton_geom::{PinholeRadtan, body_from_camera_down};

    use super::*;

    fn rig() -> CameraRig {
        CameraRig {
            camera: PinholeRadtan::from_hfov(640, 480, 60.0, [0.0; 4]),
            body_from_camera: body_from_camera_down(Vector3::zeros()),
        }
    }

    /// A robot at depth 6 m over a seabed at 10 m (4 m altitude) driving 10 m along x: a point
    /// on the seabed under its track was in view, one 10 m to the side was not, nor one ahead
    /// of where it had got by `until`, nor anything beyond the farthest tag it saw; thinning
    /// keeps a view per quarter metre.
    #[test]
    fn points_under_the_track_were_in_view_and_others_not() {
        let mut log = ViewLog::new(Some(rig()));
        for k in 0..=100u32 {
            let x = 0.1 * f64::from(k);
            let body = Pose::new(UnitQuaternion::identity(), Vector3::new(x, 0.0, -6.0));
            log.record(u64::from(k) * 100, &body, std::iter::once(4.2));
        }
        assert!((33..=35).contains(&log.len()), "{} views", log.len());
        let seabed = |x: f64, y: f64| Vector3::new(x, y, -10.0);
        assert!(log.had_in_view(&seabed(5.0, 0.5), u64::MAX));
        assert!(!log.had_in_view(&seabed(5.0, 10.0), u64::MAX));
        assert!(log.had_in_view(&seabed(2.0, 0.0), 2_000));
        assert!(
            !log.had_in_view(&seabed(8.0, 0.0), 2_000),
            "not there yet by then"
        );
        assert!(
            !log.had_in_view(&Vector3::new(5.0, 0.0, -30.0), u64::MAX),
            "too deep"
        );
        assert!(
            !log.had_in_view(&Vector3::new(5.0, 0.0, -2.0), u64::MAX),
            "behind"
        );
        assert!(!ViewLog::new(None).had_in_view(&seabed(5.0, 0.0), u64::MAX));
    }
}
