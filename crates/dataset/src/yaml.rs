//! `cam0/sensor.yaml` and `imu0/sensor.yaml`, EuRoC/Kalibr style.
//!
//! Written by hand, laid out like EuRoC's own files, so that PyYAML-based tools (Kalibr) read
//! them: floats always carry a `.` (`20.0`, `0.000019`), never an exponent PyYAML would take
//! for a string. Read with serde_yaml_ng (the maintained fork of the archived serde_yaml);
//! unknown keys are ignored (Kalibr adds its own).

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::error::{Error, ErrorKind, Location, Result, one_line_message};
use crate::fsutil::{read_text, write_file};

/// How far `T_BS`'s rotation block may be from orthonormal, and its last row from `0 0 0 1`.
pub const TRANSFORM_TOL: f64 = 1e-6;

/// `<robot>/cam0/sensor.yaml`: a pinhole camera with radial-tangential distortion.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSensor {
    /// Free text (`comment:`).
    pub comment: String,
    /// `T_BS`: camera-to-body transform, as stored (4x4; see [`CameraSensor::body_from_camera`]).
    pub body_from_sensor: Matrix4<f64>,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// `[width, height]`, pixels.
    pub resolution: [u32; 2],
    /// `[fx, fy, cx, cy]`, pixels (`camera_model: pinhole`).
    pub intrinsics: [f64; 4],
    /// `[k1, k2, p1, p2]` (`distortion_model: radtan`).
    pub distortion_coefficients: [f64; 4],
}

impl CameraSensor {
    /// `T_BS` as a rigid transform `T_B_C`.
    pub fn body_from_camera(&self) -> Isometry3<f64> {
        isometry_from_matrix(&self.body_from_sensor)
    }
}

/// `<robot>/imu0/sensor.yaml`: IMU noise model (continuous-time densities, EuRoC names).
#[derive(Clone, Debug, PartialEq)]
pub struct ImuSensor {
    /// Free text (`comment:`).
    pub comment: String,
    /// `T_BS`: IMU-to-body transform (the identity: B is the IMU frame).
    pub body_from_sensor: Matrix4<f64>,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// rad / s / √Hz.
    pub gyroscope_noise_density: f64,
    /// rad / s² / √Hz.
    pub gyroscope_random_walk: f64,
    /// m / s² / √Hz.
    pub accelerometer_noise_density: f64,
    /// m / s³ / √Hz.
    pub accelerometer_random_walk: f64,
    /// Standard deviation of the gyroscope's bias at the start, rad / s (optional,
    /// `gyroscope_bias_init_sigma`; not an EuRoC field).
    pub gyroscope_bias_init_sigma: Option<f64>,
    /// Standard deviation of the accelerometer's bias at the start, m / s² (optional,
    /// `accelerometer_bias_init_sigma`).
    pub accelerometer_bias_init_sigma: Option<f64>,
}

/// `<robot>/depth0/sensor.yaml`: the depth (pressure) sensor's noise (optional file).
#[derive(Clone, Debug, PartialEq)]
pub struct DepthSensor {
    /// Free text (`comment:`).
    pub comment: String,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Standard deviation of one reading's white noise, metres (`noise_std_m`).
    pub noise_std_m: f64,
}

/// A planar wheel odometry's `sensor.yaml` (`odom0/`, optional; format version 3).
#[derive(Debug, Clone, PartialEq)]
pub struct OdometrySensor {
    /// Free text (`comment:`).
    pub comment: String,
    /// White-noise density of the forward velocity, m/s/√Hz (`v_noise_density`).
    pub v_noise_density: f64,
    /// White-noise density of the turn rate, rad/s/√Hz (`w_noise_density`).
    pub w_noise_density: f64,
}

/// A range–bearing sensor's `sensor.yaml` (`rb0/`, optional; format version 3).
#[derive(Debug, Clone, PartialEq)]
pub struct RangeBearingSensor {
    /// Free text (`comment:`).
    pub comment: String,
    /// Standard deviation of a range, metres (`range_noise_std_m`).
    pub range_noise_std_m: f64,
    /// Standard deviation of a bearing, radians (`bearing_noise_std_rad`).
    pub bearing_noise_std_rad: f64,
}

/// Converts a checked homogeneous matrix to an isometry.
pub fn isometry_from_matrix(m: &Matrix4<f64>) -> Isometry3<f64> {
    let rotation = Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
    Isometry3::from_parts(
        Translation3::from(Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)])),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
struct CameraYaml {
    sensor_type: String,
    #[serde(default)]
    comment: String,
    T_BS: MatrixYaml,
    rate_hz: f64,
    resolution: [u32; 2],
    camera_model: String,
    intrinsics: [f64; 4],
    distortion_model: String,
    distortion_coefficients: [f64; 4],
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
struct ImuYaml {
    sensor_type: String,
    #[serde(default)]
    comment: String,
    T_BS: MatrixYaml,
    rate_hz: f64,
    gyroscope_noise_density: f64,
    gyroscope_random_walk: f64,
    accelerometer_noise_density: f64,
    accelerometer_random_walk: f64,
    #[serde(default)]
    gyroscope_bias_init_sigma: Option<f64>,
    #[serde(default)]
    accelerometer_bias_init_sigma: Option<f64>,
}

#[derive(Deserialize)]
struct DepthYaml {
    sensor_type: String,
    #[serde(default)]
    comment: String,
    rate_hz: f64,
    noise_std_m: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OdometryYaml {
    sensor_type: String,
    #[serde(default)]
    comment: String,
    v_noise_density: f64,
    w_noise_density: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RangeBearingYaml {
    sensor_type: String,
    #[serde(default)]
    comment: String,
    range_noise_std_m: f64,
    bearing_noise_std_rad: f64,
}

#[derive(Deserialize)]
struct MatrixYaml {
    cols: usize,
    rows: usize,
    data: Vec<f64>,
}

/// Reads a camera `sensor.yaml`.
pub fn read_camera_sensor(path: impl AsRef<Path>) -> Result<CameraSensor> {
    let path = path.as_ref();
    let text = read_text(path)?;
    let y: CameraYaml = parse_yaml(path, &text)?;
    let doc = Doc { path, text: &text };
    doc.expect_word("sensor_type", &y.sensor_type, "camera")?;
    doc.expect_word("camera_model", &y.camera_model, "pinhole")?;
    doc.expect_word("distortion_model", &y.distortion_model, "radtan")?;
    let sensor = CameraSensor {
        comment: y.comment,
        body_from_sensor: doc.transform(&y.T_BS)?,
        rate_hz: y.rate_hz,
        resolution: y.resolution,
        intrinsics: y.intrinsics,
        distortion_coefficients: y.distortion_coefficients,
    };
    doc.positive("rate_hz", sensor.rate_hz)?;
    if sensor.resolution.contains(&0) {
        return Err(doc.invalid("resolution", "resolution must be positive".to_string()));
    }
    for (name, values) in [
        ("intrinsics", &sensor.intrinsics),
        ("distortion_coefficients", &sensor.distortion_coefficients),
    ] {
        doc.finite(name, values)?;
    }
    doc.positive("intrinsics", sensor.intrinsics[0].min(sensor.intrinsics[1]))?;
    Ok(sensor)
}

/// Reads an IMU `sensor.yaml`.
pub fn read_imu_sensor(path: impl AsRef<Path>) -> Result<ImuSensor> {
    let path = path.as_ref();
    let text = read_text(path)?;
    let y: ImuYaml = parse_yaml(path, &text)?;
    let doc = Doc { path, text: &text };
    doc.expect_word("sensor_type", &y.sensor_type, "imu")?;
    let sensor = ImuSensor {
        comment: y.comment,
        body_from_sensor: doc.transform(&y.T_BS)?,
        rate_hz: y.rate_hz,
        gyroscope_noise_density: y.gyroscope_noise_density,
        gyroscope_random_walk: y.gyroscope_random_walk,
        accelerometer_noise_density: y.accelerometer_noise_density,
        accelerometer_random_walk: y.accelerometer_random_walk,
        gyroscope_bias_init_sigma: y.gyroscope_bias_init_sigma,
        accelerometer_bias_init_sigma: y.accelerometer_bias_init_sigma,
    };
    doc.positive("rate_hz", sensor.rate_hz)?;
    for (name, value) in imu_noise(&sensor).into_iter().chain(imu_bias_init(&sensor)) {
        doc.non_negative(name, value)?;
    }
    Ok(sensor)
}

/// Reads a depth `sensor.yaml`.
pub fn read_depth_sensor(path: impl AsRef<Path>) -> Result<DepthSensor> {
    let path = path.as_ref();
    let text = read_text(path)?;
    let y: DepthYaml = parse_yaml(path, &text)?;
    let doc = Doc { path, text: &text };
    doc.expect_word("sensor_type", &y.sensor_type, "depth")?;
    doc.positive("rate_hz", y.rate_hz)?;
    doc.non_negative("noise_std_m", y.noise_std_m)?;
    Ok(DepthSensor {
        comment: y.comment,
        rate_hz: y.rate_hz,
        noise_std_m: y.noise_std_m,
    })
}

/// Reads an odometry `sensor.yaml` (`sensor_type: odometry`; both densities > 0).
pub fn read_odometry_sensor(path: impl AsRef<Path>) -> Result<OdometrySensor> {
    let path = path.as_ref();
    let text = read_text(path)?;
    let y: OdometryYaml = parse_yaml(path, &text)?;
    let doc = Doc { path, text: &text };
    doc.expect_word("sensor_type", &y.sensor_type, "odometry")?;
    doc.positive("v_noise_density", y.v_noise_density)?;
    doc.positive("w_noise_density", y.w_noise_density)?;
    Ok(OdometrySensor {
        comment: y.comment,
        v_noise_density: y.v_noise_density,
        w_noise_density: y.w_noise_density,
    })
}

/// Reads a range–bearing `sensor.yaml` (`sensor_type: range_bearing`; both σ > 0).
pub fn read_range_bearing_sensor(path: impl AsRef<Path>) -> Result<RangeBearingSensor> {
    let path = path.as_ref();
    let text = read_text(path)?;
    let y: RangeBearingYaml = parse_yaml(path, &text)?;
    let doc = Doc { path, text: &text };
    doc.expect_word("sensor_type", &y.sensor_type, "range_bearing")?;
    doc.positive("range_noise_std_m", y.range_noise_std_m)?;
    doc.positive("bearing_noise_std_rad", y.bearing_noise_std_rad)?;
    Ok(RangeBearingSensor {
        comment: y.comment,
        range_noise_std_m: y.range_noise_std_m,
        bearing_noise_std_rad: y.bearing_noise_std_rad,
    })
}

/// Writes a depth `sensor.yaml` (creating parent directories).
pub fn write_depth_sensor(path: impl AsRef<Path>, sensor: &DepthSensor) -> Result<()> {
    let path = path.as_ref();
    let mut out = header("depth", &sensor.comment);
    out.push_str(&format!(
        "rate_hz: {}\n\n",
        yaml_float(path, "rate_hz", sensor.rate_hz)?
    ));
    out.push_str("# white noise of one reading (standard deviation)\n");
    out.push_str(&format!(
        "noise_std_m: {}\n",
        yaml_float(path, "noise_std_m", sensor.noise_std_m)?
    ));
    write_file(path, out.as_bytes())
}

fn imu_bias_init(s: &ImuSensor) -> Vec<(&'static str, f64)> {
    [
        ("gyroscope_bias_init_sigma", s.gyroscope_bias_init_sigma),
        (
            "accelerometer_bias_init_sigma",
            s.accelerometer_bias_init_sigma,
        ),
    ]
    .into_iter()
    .filter_map(|(n, v)| Some((n, v?)))
    .collect()
}

fn imu_noise(s: &ImuSensor) -> [(&'static str, f64); 4] {
    [
        ("gyroscope_noise_density", s.gyroscope_noise_density),
        ("gyroscope_random_walk", s.gyroscope_random_walk),
        ("accelerometer_noise_density", s.accelerometer_noise_density),
        ("accelerometer_random_walk", s.accelerometer_random_walk),
    ]
}

/// Writes a camera `sensor.yaml` (creating parent directories).
pub fn write_camera_sensor(path: impl AsRef<Path>, sensor: &CameraSensor) -> Result<()> {
    let path = path.as_ref();
    let mut out = header("camera", &sensor.comment);
    write_transform(path, &mut out, &sensor.body_from_sensor)?;
    let [w, h] = sensor.resolution;
    out.push_str("# Camera specific definitions.\n");
    out.push_str(&format!(
        "rate_hz: {}\n",
        yaml_float(path, "rate_hz", sensor.rate_hz)?
    ));
    out.push_str(&format!("resolution: [{w}, {h}]\n"));
    out.push_str("camera_model: pinhole\n");
    let intrinsics = yaml_list(path, "intrinsics", &sensor.intrinsics)?;
    out.push_str(&format!("intrinsics: {intrinsics} # fx, fy, cx, cy\n"));
    out.push_str("distortion_model: radtan\n");
    let coefficients = yaml_list(
        path,
        "distortion_coefficients",
        &sensor.distortion_coefficients,
    )?;
    out.push_str(&format!(
        "distortion_coefficients: {coefficients} # k1, k2, p1, p2\n"
    ));
    write_file(path, out.as_bytes())
}

/// Writes an IMU `sensor.yaml` (creating parent directories).
pub fn write_imu_sensor(path: impl AsRef<Path>, sensor: &ImuSensor) -> Result<()> {
    let path = path.as_ref();
    let mut out = header("imu", &sensor.comment);
    write_transform(path, &mut out, &sensor.body_from_sensor)?;
    out.push_str(&format!(
        "rate_hz: {}\n\n",
        yaml_float(path, "rate_hz", sensor.rate_hz)?
    ));
    out.push_str("# inertial sensor noise model parameters (static)\n");
    for (name, value) in imu_noise(sensor) {
        out.push_str(&format!("{name}: {}\n", yaml_float(path, name, value)?));
    }
    let init = imu_bias_init(sensor);
    if !init.is_empty() {
        out.push_str("\n# standard deviation of the biases at the start\n");
    }
    for (name, value) in init {
        out.push_str(&format!("{name}: {}\n", yaml_float(path, name, value)?));
    }
    write_file(path, out.as_bytes())
}

fn header(sensor_type: &str, comment: &str) -> String {
    // A JSON string is a valid YAML double-quoted scalar, escapes included.
    let comment = serde_json::Value::from(comment).to_string();
    format!("# General sensor definitions.\nsensor_type: {sensor_type}\ncomment: {comment}\n\n")
}

fn write_transform(path: &Path, out: &mut String, m: &Matrix4<f64>) -> Result<()> {
    out.push_str(
        "# Sensor extrinsics wrt. the body-frame.\nT_BS:\n  cols: 4\n  rows: 4\n  data: [",
    );
    for row in 0..4 {
        if row > 0 {
            out.push_str(",\n         ");
        }
        for col in 0..4 {
            if col > 0 {
                out.push_str(", ");
            }
            let _ = write!(out, "{}", yaml_float(path, "T_BS", m[(row, col)])?);
        }
    }
    out.push_str("]\n\n");
    Ok(())
}

/// Rust's shortest round-trip digits in the CSV writer's form (datasets/FORMAT.md, Floats):
/// Display for zero and magnitudes in [1e-4, 1e16), else an exponent. Spelled so that every YAML
/// reader sees a float, PyYAML's 1.1 rules too (a `.` always, and a signed exponent):
/// `1.0`, `0.5`, `-2.220446049250313e-16`, `1.0e+16`.
fn yaml_float(path: &Path, name: &str, value: f64) -> Result<String> {
    if !value.is_finite() {
        let kind = ErrorKind::NonFinite {
            field: name.to_string(),
            text: value.to_string(),
        };
        return Err(Error::file(path, kind));
    }
    let magnitude = value.abs();
    if magnitude == 0.0 || (1e-4..1e16).contains(&magnitude) {
        let text = value.to_string();
        return Ok(if text.contains('.') {
            text
        } else {
            text + ".0"
        });
    }
    let text = format!("{value:e}");
    let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
    let dot = if mantissa.contains('.') { "" } else { ".0" };
    let sign = if exponent.starts_with('-') { "" } else { "+" };
    Ok(format!("{mantissa}{dot}e{sign}{exponent}"))
}

fn yaml_list(path: &Path, name: &str, values: &[f64]) -> Result<String> {
    let items: Vec<String> = values
        .iter()
        .map(|&v| yaml_float(path, name, v))
        .collect::<Result<_>>()?;
    Ok(format!("[{}]", items.join(", ")))
}

fn parse_yaml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T> {
    serde_yaml_ng::from_str(text).map_err(|e| {
        let kind = ErrorKind::Parse(one_line_message(&e.to_string()));
        match e.location() {
            Some(loc) => Error::at(path, loc.line(), loc.column(), kind),
            None => Error::file(path, kind),
        }
    })
}

/// A parsed YAML document, for semantic errors that name the line of the offending key.
struct Doc<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Doc<'_> {
    fn invalid(&self, key: &str, message: String) -> Error {
        let line = self.text.lines().position(|line| {
            line.trim_start()
                .strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with(':'))
        });
        Error {
            path: Some(self.path.to_path_buf()),
            location: line.map(|i| Location {
                line: i + 1,
                column: None,
            }),
            kind: ErrorKind::Invalid(message),
        }
    }

    fn expect_word(&self, key: &str, found: &str, expected: &str) -> Result<()> {
        if found == expected {
            return Ok(());
        }
        Err(self.invalid(
            key,
            format!("{key}: expected {expected:?}, found {found:?} (only {expected} is supported)"),
        ))
    }

    fn finite(&self, key: &str, values: &[f64]) -> Result<()> {
        match values.iter().find(|v| !v.is_finite()) {
            None => Ok(()),
            Some(v) => Err(self.invalid(key, format!("{key}: value {v} is not finite"))),
        }
    }

    fn positive(&self, key: &str, value: f64) -> Result<()> {
        self.finite(key, &[value])?;
        if value > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(key, format!("{key} = {value}: must be positive")))
        }
    }

    fn non_negative(&self, key: &str, value: f64) -> Result<()> {
        self.finite(key, &[value])?;
        if value >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(key, format!("{key} = {value}: must be ≥ 0")))
        }
    }

    /// `T_BS`: 4x4, finite, last row `0 0 0 1`, rotation block orthonormal with det +1.
    fn transform(&self, m: &MatrixYaml) -> Result<Matrix4<f64>> {
        if m.rows != 4 || m.cols != 4 || m.data.len() != 16 {
            return Err(self.invalid(
                "T_BS",
                format!(
                    "T_BS must be 4x4 with 16 values, found rows {}, cols {}, {} values",
                    m.rows,
                    m.cols,
                    m.data.len()
                ),
            ));
        }
        self.finite("T_BS", &m.data)?;
        let matrix = Matrix4::from_row_slice(&m.data);
        let last_row_ok = (0..4).all(|c| {
            let expected = if c == 3 { 1.0 } else { 0.0 };
            (matrix[(3, c)] - expected).abs() <= TRANSFORM_TOL
        });
        let r: Matrix3<f64> = matrix.fixed_view::<3, 3>(0, 0).into_owned();
        let orthonormal = (r.transpose() * r - Matrix3::identity()).amax() <= TRANSFORM_TOL
            && r.determinant() > 0.0;
        if !last_row_ok || !orthonormal {
            return Err(self.invalid(
                "T_BS",
                format!(
                    "T_BS is not a rigid transform within {TRANSFORM_TOL} (last row 0 0 0 1, \
                     rotation orthonormal with determinant +1)"
                ),
            ));
        }
        Ok(matrix)
    }
}

#[cfg(test)]
mod tests {
    use std::fs;

    use super::*;
    use crate::rows::test_util::{assert_bit_identical, pose};

    fn camera() -> CameraSensor {
        CameraSensor {
            comment: "downward camera: \"cam0\"".into(),
            body_from_sensor: pose(1.0).to_homogeneous(),
            rate_hz: 10.0,
            resolution: [640, 480],
            intrinsics: [381.36842, 381.36842, 320.0, 240.0],
            distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05],
        }
    }

    /// Floats a YAML 1.1 reader (PyYAML) takes as floats: a `.` and, with an exponent, a sign;
    /// every spelling parses back to the identical f64.
    #[test]
    fn floats_are_yaml_1_1_floats_and_round_trip() {
        let p = Path::new("sensor.yaml");
        for (value, text) in [
            (1.0, "1.0"),
            (-0.0, "-0.0"),
            (0.5, "0.5"),
            (1.9e-5, "1.9e-5"),
            (-2.220446049250313e-16, "-2.220446049250313e-16"),
            (1e-20, "1.0e-20"),
            (1e16, "1.0e+16"),
            (2.5e300, "2.5e+300"),
        ] {
            let got = yaml_float(p, "x", value).unwrap();
            assert_eq!(got, text);
            assert_eq!(got.parse::<f64>().unwrap().to_bits(), value.to_bits());
            let back: f64 = serde_yaml_ng::from_str(&got).unwrap();
            assert_eq!(back.to_bits(), value.to_bits(), "{got}");
        }
    }

    fn imu() -> ImuSensor {
        ImuSensor {
            comment: String::new(),
            body_from_sensor: Matrix4::identity(),
            rate_hz: 200.0,
            gyroscope_noise_density: 1.7e-4,
            gyroscope_random_walk: 1.9e-5,
            accelerometer_noise_density: 2.0e-3,
            accelerometer_random_walk: 3.0e-3,
            gyroscope_bias_init_sigma: Some(5e-4),
            accelerometer_bias_init_sigma: Some(1e-2),
        }
    }

    #[test]
    fn camera_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cam0/sensor.yaml");
        write_camera_sensor(&path, &camera()).unwrap();
        assert_bit_identical(&read_camera_sensor(&path).unwrap(), &camera());
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.contains("\nrate_hz: 10.0\n"), "{text}");
        assert!(text.contains("\nresolution: [640, 480]\n"), "{text}");
        // With a `.` and a signed exponent, which PyYAML 6 (YAML 1.1) reads as a float; it
        // would read `1e-5` (no dot) as a string.
        assert!(text.contains(" 1.76187114e-5]"), "a YAML 1.1 float: {text}");
        assert!(
            text.contains("T_BS:\n  cols: 4\n  rows: 4\n  data: ["),
            "{text}"
        );
        let iso = camera().body_from_camera();
        assert!((iso.to_homogeneous() - camera().body_from_sensor).amax() < 1e-12);
    }

    #[test]
    fn imu_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("imu0/sensor.yaml");
        write_imu_sensor(&path, &imu()).unwrap();
        assert_bit_identical(&read_imu_sensor(&path).unwrap(), &imu());
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.contains("\ngyroscope_random_walk: 1.9e-5\n"), "{text}");
    }

    #[test]
    fn reads_euroc_style_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sensor.yaml");
        let text = "# General sensor definitions.\nsensor_type: imu\ncomment: VI-Sensor IMU\n\
            T_BS:\n  cols: 4\n  rows: 4\n  data: [1.0, 0.0, 0.0, 0.0,\n         0.0, 1.0, 0.0, 0.0,\n\
            \x20        0.0, 0.0, 1.0, 0.0,\n         0.0, 0.0, 0.0, 1.0]\nrate_hz: 200\n\
            gyroscope_noise_density: 1.6968e-04\ngyroscope_random_walk: 1.9393e-05\n\
            accelerometer_noise_density: 2.0000e-3\naccelerometer_random_walk: 3.0000e-3\n";
        fs::write(&path, text).unwrap();
        let imu = read_imu_sensor(&path).unwrap();
        assert_eq!(imu.rate_hz, 200.0);
        assert_eq!(imu.gyroscope_noise_density, 1.6968e-4);
        // EuRoC has no initial-bias fields: they are optional.
        assert_eq!(imu.gyroscope_bias_init_sigma, None);
        assert_eq!(imu.accelerometer_bias_init_sigma, None);
        // Without them the file written back has none either.
        let back = dir.path().join("back.yaml");
        write_imu_sensor(&back, &imu).unwrap();
        assert!(!fs::read_to_string(&back).unwrap().contains("bias_init"));
    }

    #[test]
    fn depth_round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("depth0/sensor.yaml");
        let sensor = DepthSensor {
            comment: "auv0 pressure depth".into(),
            rate_hz: 10.0,
            noise_std_m: 0.02,
        };
        write_depth_sensor(&path, &sensor).unwrap();
        assert_eq!(read_depth_sensor(&path).unwrap(), sensor);
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.contains("\nsensor_type: depth\n"), "{text}");
        assert!(text.contains("\nnoise_std_m: 0.02\n"), "{text}");
        fs::write(&path, text.replace("0.02", "-0.02")).unwrap();
        let err = read_depth_sensor(&path).unwrap_err().to_string();
        assert!(err.contains("noise_std_m = -0.02: must be ≥ 0"), "{err}");
        assert!(err.contains("sensor.yaml"), "{err}");
        fs::write(&path, "sensor_type: depth\nrate_hz: 10.0\n").unwrap();
        let err = read_depth_sensor(&path).unwrap_err().to_string();
        assert!(err.contains("noise_std_m"), "{err}");
    }

    #[test]
    fn rejects_wrong_model_with_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sensor.yaml");
        write_camera_sensor(&path, &camera()).unwrap();
        let text = fs::read_to_string(&path)
            .unwrap()
            .replace("radtan", "equidistant");
        fs::write(&path, &text).unwrap();
        let line = 1 + text
            .lines()
            .position(|l| l.starts_with("distortion_model"))
            .unwrap();
        let msg = read_camera_sensor(&path).unwrap_err().to_string();
        assert!(
            msg.contains(&format!("sensor.yaml:{line}: distortion_model")),
            "{msg}"
        );
    }

    #[test]
    fn rejects_missing_key_and_bad_transform() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sensor.yaml");
        write_imu_sensor(&path, &imu()).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        let without_rate: String = text
            .lines()
            .filter(|l| !l.starts_with("rate_hz"))
            .map(|l| format!("{l}\n"))
            .collect();
        fs::write(&path, without_rate).unwrap();
        let msg = read_imu_sensor(&path).unwrap_err().to_string();
        assert!(
            msg.contains("sensor.yaml:") && msg.contains("missing field `rate_hz`"),
            "{msg}"
        );
        assert_eq!(msg.lines().count(), 1);

        let mut bad = imu();
        bad.body_from_sensor[(0, 0)] = 2.0;
        write_imu_sensor(&path, &bad).unwrap();
        let msg = read_imu_sensor(&path).unwrap_err().to_string();
        assert!(msg.contains("T_BS is not a rigid transform"), "{msg}");
    }

    #[test]
    fn rejects_nan_on_read_and_write() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sensor.yaml");
        let mut bad = imu();
        bad.gyroscope_noise_density = f64::NAN;
        let msg = write_imu_sensor(&path, &bad).unwrap_err().to_string();
        assert!(
            msg.contains("sensor.yaml: field `gyroscope_noise_density`"),
            "{msg}"
        );
        write_imu_sensor(&path, &imu()).unwrap();
        let text = fs::read_to_string(&path).unwrap().replace(
            "gyroscope_noise_density: 0.00017",
            "gyroscope_noise_density: .nan",
        );
        fs::write(&path, text).unwrap();
        let msg = read_imu_sensor(&path).unwrap_err().to_string();
        assert!(
            msg.contains("gyroscope_noise_density: value NaN is not finite"),
            "{msg}"
        );
    }
}
