//! Camera calibration files: the ROS `camera_info` YAML (`camera_calibration`, `camera_info_manager`)
//! and OpenCV's FileStorage YAML (`cv::FileStorage`, `%YAML:1.0` with `!!opencv-matrix`). Both give
//! the image size, the 3x3 camera matrix and plumb-bob distortion coefficients.

use yaml_rust2::{Yaml, YamlLoader};

use crate::{CalibrationError, Intrinsics};

/// Parses either format. Errors name the field and the reason; the caller adds the file.
pub fn parse(text: &str) -> Result<Intrinsics, CalibrationError> {
    // OpenCV writes a `%YAML:1.0` directive that YAML 1.2 parsers reject, and a custom tag for
    // matrices; neither carries information we need.
    let cleaned: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("%YAML"))
        .map(|l| l.replace("!!opencv-matrix", ""))
        .collect::<Vec<_>>()
        .join("\n");
    let docs = YamlLoader::load_from_str(&cleaned)
        .map_err(|e| CalibrationError::new("file", format!("not valid YAML: {e}")))?;
    let doc = docs
        .first()
        .ok_or_else(|| CalibrationError::new("file", "the file is empty"))?;
    let size = |key: &str| -> Result<u32, CalibrationError> {
        match &doc[key] {
            Yaml::Integer(i) if *i > 0 && *i <= u32::MAX as i64 => Ok(*i as u32),
            Yaml::BadValue => Err(CalibrationError::new(key, "missing")),
            other => Err(CalibrationError::new(
                key,
                format!("must be a positive integer, got {other:?}"),
            )),
        }
    };
    let (width, height) = (size("image_width")?, size("image_height")?);
    let k = matrix(doc, "camera_matrix", 9)?;
    if k[1] != 0.0 {
        return Err(CalibrationError::new(
            "camera_matrix",
            format!("skew {} is not supported (K[0][1] must be 0)", k[1]),
        ));
    }
    let mut distortion = [0.0; 5];
    if !matches!(doc["distortion_coefficients"], Yaml::BadValue) {
        if let Some(model) = doc["distortion_model"].as_str()
            && model != "plumb_bob"
            && model != "rational_polynomial"
        {
            return Err(CalibrationError::new(
                "distortion_model",
                format!("{model:?} is not supported, use plumb_bob (k1 k2 p1 p2 k3)"),
            ));
        }
        let d = matrix(doc, "distortion_coefficients", 0)?;
        if d.len() < 4 {
            return Err(CalibrationError::new(
                "distortion_coefficients",
                format!(
                    "needs at least 4 values (k1 k2 p1 p2 [k3]), got {}",
                    d.len()
                ),
            ));
        }
        // rational_polynomial's k4..k6 are ignored only if they are zero: otherwise the model
        // would be silently wrong.
        if d.len() > 5 && d[5..].iter().any(|x| *x != 0.0) {
            return Err(CalibrationError::new(
                "distortion_coefficients",
                format!(
                    "{} values with non-zero k4..k6; only plumb_bob (5 values) is supported",
                    d.len()
                ),
            ));
        }
        for (i, v) in d.iter().take(5).enumerate() {
            distortion[i] = *v;
        }
    }
    let intrinsics = Intrinsics {
        width,
        height,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        distortion,
    };
    intrinsics.check()?;
    Ok(intrinsics)
}

/// A matrix field: `{rows, cols, data: [...]}` in both formats. `expected` = 0 accepts any length.
fn matrix(doc: &Yaml, key: &str, expected: usize) -> Result<Vec<f64>, CalibrationError> {
    let m = &doc[key];
    if matches!(m, Yaml::BadValue) {
        return Err(CalibrationError::new(key, "missing"));
    }
    let at = |what: String, reason: String| CalibrationError::new(format!("{key}{what}"), reason);
    let data = m["data"]
        .as_vec()
        .ok_or_else(|| at(".data".into(), "missing or not a list".into()))?;
    let values = data
        .iter()
        .enumerate()
        .map(|(i, v)| match v {
            Yaml::Real(_) => v
                .as_f64()
                .ok_or_else(|| at(format!(".data[{i}]"), "bad number".into())),
            Yaml::Integer(n) => Ok(*n as f64),
            other => Err(at(
                format!(".data[{i}]"),
                format!("not a number: {other:?}"),
            )),
        })
        .collect::<Result<Vec<f64>, CalibrationError>>()?;
    if expected != 0 && values.len() != expected {
        let got = values.len();
        return Err(at(
            ".data".into(),
            format!("expected {expected} values, got {got}"),
        ));
    }
    if let (Some(r), Some(c)) = (m["rows"].as_i64(), m["cols"].as_i64())
        && (r * c) as usize != values.len()
    {
        let n = values.len();
        return Err(at(
            String::new(),
            format!("rows x cols = {r} x {c} but data has {n} values"),
        ));
    }
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROS: &str = "image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [520.5, 0, 321.2, 0, 518.1, 244.9, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.28, 0.07, 0.0012, -0.0005, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [450.1, 0, 320.0, 0, 0, 480.2, 240.0, 0, 0, 0, 1, 0]
";

    const OPENCV: &str = "%YAML:1.0
---
image_width: 1280
image_height: 720
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 9.1e+02, 0., 6.4e+02, 0., 9.2e+02, 3.6e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.1, -0.2, 0., 0., 0.05 ]
";

    #[test]
    fn ros_camera_info_gives_intrinsics_and_distortion() {
        let k = parse(ROS).unwrap();
        assert_eq!((k.width, k.height), (640, 480));
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (520.5, 518.1, 321.2, 244.9));
        assert_eq!(k.distortion, [-0.28, 0.07, 0.0012, -0.0005, 0.0]);
    }

    #[test]
    fn opencv_file_storage_yaml_is_read_too() {
        let k = parse(OPENCV).unwrap();
        assert_eq!((k.width, k.height), (1280, 720));
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (910.0, 920.0, 640.0, 360.0));
        assert_eq!(k.distortion, [0.1, -0.2, 0.0, 0.0, 0.05]);
    }

    #[test]
    fn bad_files_name_the_field_and_reason() {
        let err = |t: &str| parse(t).unwrap_err().to_string();
        assert!(err("image_height: 480\n").contains("image_width: missing"));
        assert!(err(&ROS.replace("[520.5, 0, 321.2,", "[520.5, 0,")).contains("expected 9 values"));
        assert!(err(&ROS.replace("plumb_bob", "equidistant")).contains("equidistant"));
        assert!(err(&ROS.replace("521.2", "x").replace("520.5", "abc")).contains("data[0]"));
        assert!(err("image_width: [").contains("not valid YAML"));
        assert!(err(&ROS.replace("[520.5, 0,", "[520.5, 2,")).contains("skew"));
    }
}
