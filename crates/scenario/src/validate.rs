//! Range and cross-field checks, and filling in defaults that depend on other fields.
//!
//! Every error names the field as a TOML path (`camera.hfov_deg`, `robot[1].start`) and says
//! what is allowed, e.g. `camera.hfov_deg = 190: must be in (10, 170)`.

use crate::ScenarioError;
use crate::schema::{Jerlov, Layout, PathKind, Robot, Scenario};

/// Names a robot may not take: they are directories of DATASET/ and RESULTS/.
const RESERVED_NAMES: [&str; 3] = ["world", "comm", "map"];

/// Largest area fraction that Poisson-disc dart throwing reliably fills with discs of
/// diameter `min_spacing_m` (random sequential adsorption jams at ≈ 0.547; samplers with a
/// bounded number of tries stop earlier).
const RANDOM_PACKING_FRACTION: f64 = 0.4;

/// Outer side of a tag including its white border ring, as a multiple of the black square
/// (tag36h11: 10 cells of which 8 are inside the black border).
const TAG_OUTER_OVER_BLACK: f64 = 10.0 / 8.0;

fn invalid(field: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}

/// Bounds of an interval; `true` = closed at that end.
#[derive(Clone, Copy)]
struct Interval {
    lo: f64,
    lo_closed: bool,
    hi: f64,
    hi_closed: bool,
}

impl Interval {
    const fn open(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            lo_closed: false,
            hi,
            hi_closed: false,
        }
    }
    const fn closed(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            lo_closed: true,
            hi,
            hi_closed: true,
        }
    }
    const fn open_closed(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            lo_closed: false,
            hi,
            hi_closed: true,
        }
    }
    const fn closed_open(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            lo_closed: true,
            hi,
            hi_closed: false,
        }
    }
    /// False for NaN.
    fn contains(self, v: f64) -> bool {
        let above = if self.lo_closed {
            v >= self.lo
        } else {
            v > self.lo
        };
        let below = if self.hi_closed {
            v <= self.hi
        } else {
            v < self.hi
        };
        above && below
    }
    fn describe(self) -> String {
        format!(
            "{}{}, {}{}",
            if self.lo_closed { '[' } else { '(' },
            self.lo,
            self.hi,
            if self.hi_closed { ']' } else { ')' }
        )
    }
}

fn check(field: &str, value: f64, range: Interval) -> Result<(), ScenarioError> {
    if range.contains(value) {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("= {value}: must be in {}", range.describe()),
        ))
    }
}

fn check_each<const N: usize>(
    field: &str,
    values: [f64; N],
    range: Interval,
) -> Result<(), ScenarioError> {
    for (i, v) in values.into_iter().enumerate() {
        check(&format!("{field}[{i}]"), v, range)?;
    }
    Ok(())
}

fn check_u32(field: &str, value: u32, lo: u32, hi: u32) -> Result<(), ScenarioError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("= {value}: must be in [{lo}, {hi}]"),
        ))
    }
}

/// Fills the defaults that depend on other fields, then checks everything.
pub(crate) fn resolve_and_validate(s: &mut Scenario) -> Result<(), ScenarioError> {
    resolve(s);
    validate(s)
}

fn resolve(s: &mut Scenario) {
    let w = &mut s.water;
    if w.jerlov.is_none()
        && w.attenuation_per_m.is_none()
        && w.backscatter_per_m.is_none()
        && w.veiling_light.is_none()
    {
        w.jerlov = Some(Jerlov::II);
    }
    if let Some(first) = s.robots.first().map(|r| r.start) {
        for r in &mut s.robots {
            if r.formation_offset_m.is_none() {
                r.formation_offset_m = Some([
                    r.start[0] - first[0],
                    r.start[1] - first[1],
                    r.start[2] - first[2],
                ]);
            }
        }
    }
}

fn validate(s: &Scenario) -> Result<(), ScenarioError> {
    check(
        "duration_s",
        s.duration_s,
        Interval::open_closed(0.0, 3600.0),
    )?;
    validate_seabed(s)?;
    validate_water(s)?;
    validate_camera(s)?;
    validate_imu_depth(s)?;
    validate_tags(s)?;
    validate_comm(s)?;
    check(
        "formation.gain",
        s.formation.gain,
        Interval::closed(0.0, 10.0),
    )?;
    check(
        "disturbance.current_mps",
        s.disturbance.current_mps,
        Interval::closed(0.0, 2.0),
    )?;
    check(
        "disturbance.roll_pitch_deg",
        s.disturbance.roll_pitch_deg,
        Interval::closed(0.0, 20.0),
    )?;
    validate_effects(s)?;
    validate_robots(s)
}

fn validate_effects(s: &Scenario) -> Result<(), ScenarioError> {
    let e = &s.effects;
    if let Some(m) = &e.marine_snow {
        check(
            "effects.marine_snow.per_litre",
            m.per_litre,
            Interval::closed(0.0, 1000.0),
        )?;
        check_each(
            "effects.marine_snow.diameter_mm",
            m.diameter_mm,
            Interval::open_closed(0.0, 50.0),
        )?;
        if m.diameter_mm[0] > m.diameter_mm[1] {
            return Err(invalid(
                "effects.marine_snow.diameter_mm",
                format!(
                    "= {:?}: the smallest must not exceed the largest",
                    m.diameter_mm
                ),
            ));
        }
        check(
            "effects.marine_snow.slope",
            m.slope,
            Interval::open_closed(1.0, 6.0),
        )?;
        check(
            "effects.marine_snow.albedo",
            m.albedo,
            Interval::open_closed(0.0, 1.0),
        )?;
    }
    if let Some(b) = &e.motion_blur {
        let period_ms = 1000.0 / s.camera.rate_hz;
        check(
            "effects.motion_blur.exposure_ms",
            b.exposure_ms,
            Interval::open_closed(0.0, period_ms.min(500.0)),
        )?;
        check_u32("effects.motion_blur.samples", b.samples, 3, 15)?;
        if b.samples % 2 == 0 {
            return Err(invalid(
                "effects.motion_blur.samples",
                format!(
                    "= {}: must be odd (the middle sample is the frame's pose)",
                    b.samples
                ),
            ));
        }
    }
    if let Some(c) = &e.caustics {
        check(
            "effects.caustics.sun_elevation_deg",
            c.sun_elevation_deg,
            Interval::closed(10.0, 90.0),
        )?;
        check(
            "effects.caustics.wavelength_m",
            c.wavelength_m,
            Interval::open_closed(0.0, 200.0),
        )?;
        check(
            "effects.caustics.wave_amplitude_m",
            c.wave_amplitude_m,
            Interval::closed(0.0, c.wavelength_m / 10.0),
        )?;
    }
    if let Some(f) = &e.fouling {
        check(
            "effects.fouling.tag_share",
            f.tag_share,
            Interval::closed(0.0, 1.0),
        )?;
        check(
            "effects.fouling.max_fraction",
            f.max_fraction,
            Interval::open_closed(0.0, 1.0),
        )?;
    }
    if let Some(a) = &e.auto_exposure {
        check(
            "effects.auto_exposure.reference_range_m",
            a.reference_range_m,
            Interval::open_closed(0.0, 100.0),
        )?;
        check(
            "effects.auto_exposure.max_gain",
            a.max_gain,
            Interval::closed(1.0, 64.0),
        )?;
    }
    Ok(())
}

fn validate_seabed(s: &Scenario) -> Result<(), ScenarioError> {
    let b = &s.seabed;
    check_each(
        "seabed.size_m",
        b.size_m,
        Interval::open_closed(0.0, 10000.0),
    )?;
    check(
        "seabed.depth_m",
        b.depth_m,
        Interval::open_closed(0.0, 11000.0),
    )?;
    check(
        "seabed.relief_m",
        b.relief_m,
        Interval::closed_open(0.0, b.depth_m),
    )
}

fn validate_water(s: &Scenario) -> Result<(), ScenarioError> {
    let w = &s.water;
    let explicit = [
        (
            "water.attenuation_per_m",
            w.attenuation_per_m,
            Interval::open_closed(0.0, 10.0),
        ),
        (
            "water.backscatter_per_m",
            w.backscatter_per_m,
            Interval::open_closed(0.0, 10.0),
        ),
        (
            "water.veiling_light",
            w.veiling_light,
            Interval::closed(0.0, 1.0),
        ),
    ];
    let given = explicit.iter().filter(|(_, v, _)| v.is_some()).count();
    if given == 0 {
        return Ok(());
    }
    if w.jerlov.is_some() {
        return Err(invalid(
            "water.jerlov",
            "is given together with explicit coefficients: use one or the other",
        ));
    }
    for (field, value, range) in explicit {
        match value {
            Some(v) => check_each(field, v, range)?,
            None => {
                return Err(invalid(
                    field,
                    "is missing: explicit water needs attenuation_per_m, backscatter_per_m \
                     and veiling_light",
                ));
            }
        }
    }
    Ok(())
}

fn validate_camera(s: &Scenario) -> Result<(), ScenarioError> {
    let c = &s.camera;
    check_u32("camera.width", c.width, 16, 8192)?;
    check_u32("camera.height", c.height, 16, 8192)?;
    check("camera.hfov_deg", c.hfov_deg, Interval::open(10.0, 170.0))?;
    check(
        "camera.rate_hz",
        c.rate_hz,
        Interval::open_closed(0.0, 100.0),
    )?;
    let [k1, k2, p1, p2] = c.distortion;
    check("camera.distortion[0]", k1, Interval::open(-1.0, 1.0))?;
    check("camera.distortion[1]", k2, Interval::open(-1.0, 1.0))?;
    check("camera.distortion[2]", p1, Interval::open(-0.05, 0.05))?;
    check("camera.distortion[3]", p2, Interval::open(-0.05, 0.05))?;
    // The radial map r ↦ r (1 + k1 r² + k2 r⁴) must stay monotonic out to the image corner
    // (with a margin), or distortion folds the image back onto itself and cannot be inverted.
    let f = f64::from(c.width) / 2.0 / (c.hfov_deg.to_radians() / 2.0).tan();
    let r_corner = (f64::from(c.width).hypot(f64::from(c.height)) / 2.0) / f;
    let r_max = 1.2 * r_corner;
    let steps = 200;
    for i in 1..=steps {
        let r = r_max * f64::from(i) / f64::from(steps);
        let slope = 1.0 + 3.0 * k1 * r * r + 5.0 * k2 * r.powi(4);
        if slope <= 0.05 {
            return Err(invalid(
                "camera.distortion",
                format!(
                    "= {:?}: radial distortion folds back inside the image (d r_d / d r = {slope:.3} \
                     at normalised radius {r:.3}; the corner is at {r_corner:.3})",
                    c.distortion
                ),
            ));
        }
    }
    check("camera.lamp_w", c.lamp_w, Interval::closed(0.0, 10000.0))?;
    check(
        "camera.noise_std",
        c.noise_std,
        Interval::closed_open(0.0, 64.0),
    )?;
    check_each("camera.offset_m", c.offset_m, Interval::closed(-5.0, 5.0))?;
    check(
        "camera.min_visible_fraction",
        c.min_visible_fraction,
        Interval::closed(0.0, 1.0),
    )
}

fn validate_imu_depth(s: &Scenario) -> Result<(), ScenarioError> {
    let i = &s.imu;
    check(
        "imu.rate_hz",
        i.rate_hz,
        Interval::closed(s.camera.rate_hz, 2000.0),
    )?;
    let unit = Interval::closed_open(0.0, 1.0);
    check("imu.gyro_noise", i.gyro_noise, unit)?;
    check("imu.accel_noise", i.accel_noise, unit)?;
    check("imu.gyro_walk", i.gyro_walk, unit)?;
    check("imu.accel_walk", i.accel_walk, unit)?;
    check("imu.gyro_bias_init", i.gyro_bias_init, unit)?;
    check("imu.accel_bias_init", i.accel_bias_init, unit)?;
    check(
        "depth.rate_hz",
        s.depth.rate_hz,
        Interval::open_closed(0.0, 1000.0),
    )?;
    check(
        "depth.noise_m",
        s.depth.noise_m,
        Interval::closed_open(0.0, 10.0),
    )
}

/// The grid layout's columns and rows: the seabed `size_m` at `pitch`, each tag at least
/// `pitch / 2` inside its edge (the one definition `nekton generate` lays the grid out by and
/// `validate` counts the capacity with).
// Saturating float-to-int casts: huge seabeds just give a huge grid.
#[allow(clippy::cast_possible_truncation)]
pub fn grid_shape(size_m: [f64; 2], pitch: f64) -> (u64, u64) {
    let n = |side: f64| (side / pitch).floor().max(0.0) as u64;
    (n(size_m[0]), n(size_m[1]))
}

/// The most tags that fit on the seabed at the minimum spacing for the layout.
// Saturating float-to-int casts are the intent (below).
#[allow(clippy::cast_possible_truncation)]
pub fn tag_capacity(s: &Scenario) -> u64 {
    let [sx, sy] = s.seabed.size_m;
    let d = s.tags.min_spacing_m;
    match s.tags.layout {
        Layout::Grid => {
            let (nx, ny) = grid_shape(s.seabed.size_m, d);
            nx.saturating_mul(ny)
        }
        Layout::Random => {
            let disc = std::f64::consts::PI * d * d / 4.0;
            (RANDOM_PACKING_FRACTION * sx * sy / disc).floor() as u64
        }
    }
}

fn validate_tags(s: &Scenario) -> Result<(), ScenarioError> {
    let t = &s.tags;
    check("tags.size_m", t.size_m, Interval::closed(0.02, 5.0))?;
    check_u32("tags.count", t.count, 0, 10000)?;
    check_u32("tags.id_pool", t.id_pool, 1, t.family.code_count())?;
    let min_spacing = std::f64::consts::SQRT_2 * TAG_OUTER_OVER_BLACK * t.size_m;
    if t.min_spacing_m.is_nan() || t.min_spacing_m < min_spacing || t.min_spacing_m.is_infinite() {
        return Err(invalid(
            "tags.min_spacing_m",
            format!(
                "= {}: must be at least {min_spacing:.4} (√2 × the tag's outer size) so tags \
                 never overlap",
                t.min_spacing_m
            ),
        ));
    }
    check(
        "tags.yaw_jitter_deg",
        t.yaw_jitter_deg,
        Interval::closed(0.0, 180.0),
    )?;
    let capacity = tag_capacity(s);
    if u64::from(t.count) > capacity {
        return Err(invalid(
            "tags.count",
            format!(
                "= {}: more tags than fit at tags.min_spacing_m = {} on a {} x {} m seabed (at \
                 most {capacity} for layout {:?})",
                t.count, t.min_spacing_m, s.seabed.size_m[0], s.seabed.size_m[1], t.layout
            ),
        ));
    }
    Ok(())
}

fn validate_comm(s: &Scenario) -> Result<(), ScenarioError> {
    let c = &s.comm;
    check(
        "comm.range_m",
        c.range_m,
        Interval::open_closed(0.0, 100_000.0),
    )?;
    check(
        "comm.falloff_m",
        c.falloff_m,
        Interval::open_closed(0.0, c.range_m),
    )?;
    check(
        "comm.packet_loss",
        c.packet_loss,
        Interval::closed_open(0.0, 1.0),
    )?;
    check(
        "comm.bandwidth_bps",
        c.bandwidth_bps,
        Interval::open_closed(0.0, 1e9),
    )?;
    check_u32("comm.max_message_bytes", c.max_message_bytes, 16, 65535)?;
    check(
        "comm.slot_s",
        c.slot_s,
        Interval::open_closed(0.0, s.duration_s),
    )
}

fn validate_robots(s: &Scenario) -> Result<(), ScenarioError> {
    if s.robots.is_empty() {
        return Err(invalid(
            "robot",
            "is missing: a scenario needs at least one [[robot]]",
        ));
    }
    if s.robots.len() > 64 {
        return Err(invalid(
            "robot",
            format!("has {} entries: at most 64", s.robots.len()),
        ));
    }
    for (k, r) in s.robots.iter().enumerate() {
        validate_robot(s, k, r)?;
        if let Some(j) = s.robots[..k].iter().position(|o| o.name == r.name) {
            return Err(invalid(
                format!("robot[{k}].name"),
                format!("= {:?}: already used by robot[{j}]", r.name),
            ));
        }
    }
    Ok(())
}

/// The seabed's horizontal extent and the depth range a robot may occupy.
struct Water3d {
    half_x: f64,
    half_y: f64,
    /// Highest the seabed can reach: −depth + relief.
    floor_top: f64,
}

impl Water3d {
    fn of(s: &Scenario) -> Self {
        Self {
            half_x: s.seabed.size_m[0] / 2.0,
            half_y: s.seabed.size_m[1] / 2.0,
            floor_top: -s.seabed.depth_m + s.seabed.relief_m,
        }
    }

    fn check_xy(&self, field: &str, what: &str, x: f64, y: f64) -> Result<(), ScenarioError> {
        if x.abs() <= self.half_x && y.abs() <= self.half_y {
            Ok(())
        } else {
            Err(invalid(
                field,
                format!(
                    "{what} ({x:.3}, {y:.3}) is outside the seabed (x in ±{}, y in ±{})",
                    self.half_x, self.half_y
                ),
            ))
        }
    }

    fn check_z(&self, field: &str, z: f64) -> Result<(), ScenarioError> {
        if z > 0.0 {
            Err(invalid(
                field,
                format!("z = {z}: above the water surface (z = 0)"),
            ))
        } else if z.is_nan() || z <= self.floor_top {
            Err(invalid(
                field,
                format!(
                    "z = {z}: at or below the seabed (it reaches up to z = {} = -depth_m + relief_m)",
                    self.floor_top
                ),
            ))
        } else {
            Ok(())
        }
    }
}

fn validate_robot(s: &Scenario, k: usize, r: &Robot) -> Result<(), ScenarioError> {
    let f = |key: &str| format!("robot[{k}].{key}");
    let name_ok = (1..=32).contains(&r.name.len())
        && r.name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        && !RESERVED_NAMES.contains(&r.name.as_str());
    if !name_ok {
        return Err(invalid(
            f("name"),
            format!(
                "= {:?}: must be 1-32 characters of [A-Za-z0-9_-] and not one of {RESERVED_NAMES:?}",
                r.name
            ),
        ));
    }
    let w = Water3d::of(s);
    let [x, y, z, yaw_deg] = r.start;
    if !r.start.iter().all(|v| v.is_finite()) {
        return Err(invalid(
            f("start"),
            format!("= {:?}: must be finite", r.start),
        ));
    }
    w.check_xy(&f("start"), "start", x, y)?;
    w.check_z(&f("start"), z)?;
    check(
        &f("speed_mps"),
        r.speed_mps,
        Interval::open_closed(0.0, 5.0),
    )?;
    check(
        &f("altitude_m"),
        r.altitude_m,
        Interval::closed_open(0.3, -w.floor_top),
    )?;
    check(
        &f("lane_length_m"),
        r.lane_length_m,
        Interval::open_closed(0.0, 10000.0),
    )?;
    check(
        &f("lane_spacing_m"),
        r.lane_spacing_m,
        Interval::open_closed(0.0, 1000.0),
    )?;
    check_u32(&f("lanes"), r.lanes, 1, 1000)?;
    check(
        &f("radius_m"),
        r.radius_m,
        Interval::open_closed(0.0, 10000.0),
    )?;
    if let Some(off) = r.formation_offset_m {
        check_each(&f("formation_offset_m"), off, Interval::closed(-1e4, 1e4))?;
    }
    let (c, si) = (yaw_deg.to_radians().cos(), yaw_deg.to_radians().sin());
    // Forward (c, si) and left (−si, c) of the start heading.
    let at = |fwd: f64, left: f64| (x + fwd * c - left * si, y + fwd * si + left * c);
    match (r.path, &r.waypoints) {
        (PathKind::Waypoints, None) => {
            return Err(invalid(
                f("waypoints"),
                "is missing: required for path = \"waypoints\"",
            ));
        }
        (PathKind::Waypoints, Some(wps)) if wps.is_empty() => {
            return Err(invalid(
                f("waypoints"),
                "is empty: give at least one [x, y, z]",
            ));
        }
        (PathKind::Waypoints, Some(wps)) => {
            for (i, p) in wps.iter().enumerate() {
                let field = format!("robot[{k}].waypoints[{i}]");
                if !p.iter().all(|v| v.is_finite()) {
                    return Err(invalid(field, format!("= {p:?}: must be finite")));
                }
                w.check_xy(&field, "waypoint", p[0], p[1])?;
                w.check_z(&field, p[2])?;
            }
        }
        (_, Some(_)) => {
            return Err(invalid(
                f("waypoints"),
                format!(
                    "is only allowed with path = \"waypoints\" (path is {:?})",
                    r.path
                ),
            ));
        }
        (PathKind::Lawnmower, None) => {
            let width = r.lane_spacing_m * f64::from(r.lanes - 1);
            for (fwd, left) in [
                (0.0, 0.0),
                (r.lane_length_m, 0.0),
                (0.0, width),
                (r.lane_length_m, width),
            ] {
                let (px, py) = at(fwd, left);
                w.check_xy(&f("path"), "the lawnmower area reaches", px, py)?;
            }
        }
        (PathKind::Circle, None) => {
            let (cx, cy) = at(0.0, r.radius_m);
            if cx.abs() + r.radius_m > w.half_x || cy.abs() + r.radius_m > w.half_y {
                return Err(invalid(
                    f("radius_m"),
                    format!(
                        "= {}: the circle around ({cx:.3}, {cy:.3}) leaves the seabed (x in ±{}, y in ±{})",
                        r.radius_m, w.half_x, w.half_y
                    ),
                ));
            }
        }
    }
    Ok(())
}
