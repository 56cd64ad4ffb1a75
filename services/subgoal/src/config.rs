//! `[subgoal]`: the paper's keys at the top level, each extension in its own table with an
//! `enabled` flag (`[subgoal.fallback]`, `[subgoal.bearing]`, `[subgoal.hold]`,
//! `[subgoal.detour]`, `[subgoal.rotation_only]`, `[subgoal.guided]`,
//! `[subgoal.rotation_prior]`). All off, the stage is the paper's.

use std::path::Path;

use serde::de::{DeserializeOwned, Error as _};
use serde::{Deserialize, Deserializer, Serialize};

use crate::SubgoalError;
use crate::bearing::BearingConfig;
use crate::detour::DetourConfig;
use crate::fallback::FallbackConfig;
use crate::hold::HoldConfig;
use crate::paper::PaperConfig;
use crate::prior::RotationPriorConfig;
use pixelnav_twoview::RotationOnlyConfig;
use pixelnav_twoview::guided::GuidedConfig;

/// The `[subgoal]` section.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SubgoalConfig {
    #[serde(flatten)]
    pub paper: PaperConfig,
    pub fallback: FallbackConfig,
    pub bearing: BearingConfig,
    pub hold: HoldConfig,
    pub detour: DetourConfig,
    pub rotation_only: RotationOnlyConfig,
    pub guided: GuidedConfig,
    pub rotation_prior: RotationPriorConfig,
}

impl SubgoalConfig {
    /// The settings for `robot`: a detour's ray clearance not set in the file is the robot's
    /// clearance (its footprint plus the safety margin, as the controller's collision radius).
    pub fn for_robot(mut self, robot: &pixelnav_config::RobotConfig) -> SubgoalConfig {
        self.detour
            .ray_clearance_m
            .get_or_insert_with(|| robot.clearance_m());
        self.paper.two_view.camera_pitch_rad = robot.camera.pitch_deg.to_radians();
        self
    }

    /// The same settings with every pixel threshold on keypoints (the two-view steps') given for
    /// keypoints `scale` image pixels apart per extractor pixel: the thresholds are meant in the
    /// extractor's pixels, where keypoint precision lives (a 640x480 camera with a 320x240 model
    /// doubles them).
    pub fn at_keypoint_scale(&self, scale: f64) -> SubgoalConfig {
        let mut c = *self;
        c.paper.two_view.threshold_px *= scale;
        c.rotation_only.threshold_px *= scale;
        c.rotation_only.sigma_px *= scale;
        c.guided.threshold_px *= scale;
        c.rotation_prior.threshold_px *= scale;
        c
    }

    /// The same settings with every extension off: the paper's stage.
    pub fn paper_only(&self) -> SubgoalConfig {
        SubgoalConfig {
            paper: self.paper,
            fallback: FallbackConfig {
                enabled: false,
                ..self.fallback
            },
            bearing: BearingConfig {
                enabled: false,
                ..self.bearing
            },
            hold: HoldConfig {
                enabled: false,
                ..self.hold
            },
            detour: DetourConfig {
                enabled: false,
                ..self.detour
            },
            rotation_only: RotationOnlyConfig {
                enabled: false,
                ..self.rotation_only
            },
            guided: GuidedConfig {
                enabled: false,
                ..self.guided
            },
            rotation_prior: RotationPriorConfig {
                enabled: false,
                ..self.rotation_prior
            },
        }
    }
}

/// Keys of the flat `[subgoal]` of before, and where each went: (old key, table, new key).
const MOVED: [(&str, &str, &str); 12] = [
    ("fallback_nodes", "fallback", "nodes"),
    ("bearing_gain", "bearing", "gain"),
    ("bearing_lookahead_m", "bearing", "lookahead_m"),
    ("bearing_tries", "bearing", "tries"),
    ("bearing_after_detour_m", "bearing", "after_detour_m"),
    ("hold_alpha_s", "hold", "max_age_s"),
    ("detour_deg", "detour", "max_deg"),
    ("detour_step_deg", "detour", "step_deg"),
    ("detour_min_depth_m", "detour", "min_depth_m"),
    ("detour_keep_side", "detour", "keep_side"),
    ("detour_past_m", "detour", "past_m"),
    ("ray_clearance_m", "detour", "ray_clearance_m"),
];

impl<'de> Deserialize<'de> for SubgoalConfig {
    /// The paper's keys from the top level of the table, each extension from its own table; an
    /// old flat key is refused with where it moved.
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut table = toml::Table::deserialize(d)?;
        if let Some((old, section, key)) = MOVED.iter().find(|m| table.contains_key(m.0)) {
            return Err(D::Error::custom(format!(
                "subgoal.{old} moved to [subgoal.{section}] {key} (with enabled = true)"
            )));
        }
        Ok(SubgoalConfig {
            fallback: extension(&mut table, "fallback").map_err(D::Error::custom)?,
            bearing: extension(&mut table, "bearing").map_err(D::Error::custom)?,
            hold: extension(&mut table, "hold").map_err(D::Error::custom)?,
            detour: extension(&mut table, "detour").map_err(D::Error::custom)?,
            rotation_only: extension(&mut table, "rotation_only").map_err(D::Error::custom)?,
            guided: extension(&mut table, "guided").map_err(D::Error::custom)?,
            rotation_prior: extension(&mut table, "rotation_prior").map_err(D::Error::custom)?,
            paper: PaperConfig::deserialize(toml::Value::Table(table))
                .map_err(|e| D::Error::custom(e.message()))?,
        })
    }
}

/// Takes `[subgoal.<name>]` out of `table` (its defaults when absent).
fn extension<T: DeserializeOwned + Default>(
    table: &mut toml::Table,
    name: &str,
) -> Result<T, pixelnav_config::FieldError> {
    match table.remove(name) {
        None => Ok(T::default()),
        Some(v) => T::deserialize(v).map_err(|e| {
            pixelnav_config::FieldError::new(format!("[subgoal.{name}]"), e.message())
        }),
    }
}

impl pixelnav_config::Section for SubgoalConfig {
    const NAME: &'static str = "subgoal";

    /// Values the selection cannot work with, named by their key (`subgoal.bearing.gain`).
    fn validate(&self) -> Result<(), pixelnav_config::FieldError> {
        self.paper.validate()?;
        self.bearing.validate()?;
        self.hold.validate()?;
        self.detour.validate()?;
        self.rotation_only.validate()?;
        self.guided.validate()?;
        self.rotation_prior.validate()
    }
}

/// `[subgoal]` of a method file (with its `base`), validated.
pub fn load_config(path: impl AsRef<Path>) -> Result<SubgoalConfig, SubgoalError> {
    Ok(pixelnav_config::load_validated(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use pixelnav_config::Section;

    fn shipped(name: &str) -> std::path::PathBuf {
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../config")
            .join(name)
    }

    /// A method file of `text` in a fresh temporary folder, and its `[subgoal]` as loaded.
    fn load_text(tag: &str, text: &str) -> Result<SubgoalConfig, SubgoalError> {
        let dir = pixelnav_files::scratch_dir(&format!("subgoal-{tag}")).unwrap();
        let file = dir.join("method.toml");
        std::fs::write(&file, text).unwrap();
        let out = load_config(&file);
        let _ = std::fs::remove_dir_all(&dir);
        out
    }

    #[test]
    fn validation_names_the_key_and_the_shipped_values_pass() {
        assert_eq!(SubgoalConfig::default().validate(), Ok(()));
        assert!(load_config(shipped("method.toml")).is_ok());
        assert!(load_config(shipped("method-tight-gaps.toml")).is_ok());
        assert!(load_config(shipped("method-xfeat.toml")).is_ok());
        assert!(load_config(shipped("method-robust-matching.toml")).is_ok());
        assert!(load_config(shipped("method-aliked-t16.toml")).is_ok());
        let bad = |f: fn(&mut SubgoalConfig)| {
            let mut c = SubgoalConfig::default();
            f(&mut c);
            c.validate().unwrap_err().to_string()
        };
        assert!(bad(|c| c.bearing.gain = 1.5).starts_with("subgoal.bearing.gain:"));
        assert!(bad(|c| c.bearing.lookahead_m = -1.0).starts_with("subgoal.bearing.lookahead_m:"));
        assert!(bad(|c| c.paper.fraction = f64::NAN).starts_with("subgoal.fraction:"));
        assert!(bad(|c| c.paper.max_alpha_deg = 90.0).starts_with("subgoal.max_alpha_deg:"));
        assert!(bad(|c| c.hold.max_age_s = -1.0).starts_with("subgoal.hold.max_age_s:"));
        assert!(bad(|c| c.detour.step_deg = 0.0).starts_with("subgoal.detour.step_deg:"));
        assert!(
            bad(|c| c.rotation_only.threshold_px = -1.0)
                .starts_with("subgoal.rotation_only.threshold_px:")
        );
        assert!(bad(|c| c.guided.ratio = 1.5).starts_with("subgoal.guided.ratio:"));
        assert!(
            bad(|c| {
                c.bearing.lookahead_m = 1.5;
                c.bearing.tries = 0;
            })
            .starts_with("subgoal.bearing.tries:")
        );
    }

    #[test]
    fn keypoint_thresholds_are_in_the_extractors_pixels() {
        let c = SubgoalConfig::default();
        let twice = c.at_keypoint_scale(2.0);
        assert_eq!(
            twice.paper.two_view.threshold_px,
            2.0 * c.paper.two_view.threshold_px
        );
        assert_eq!(
            (
                twice.rotation_only.threshold_px,
                twice.rotation_only.sigma_px
            ),
            (
                2.0 * c.rotation_only.threshold_px,
                2.0 * c.rotation_only.sigma_px
            )
        );
        assert_eq!(twice.guided.threshold_px, 2.0 * c.guided.threshold_px);
        assert_eq!(c.at_keypoint_scale(1.0), c);
    }

    #[test]
    fn the_shipped_files_keep_their_values_in_the_new_tables() {
        let m = load_config(shipped("method.toml")).unwrap();
        assert!(m.fallback.enabled && m.bearing.enabled && m.hold.enabled && m.detour.enabled);
        assert_eq!(m.fallback.nodes, 2);
        assert_eq!(
            (
                m.bearing.gain,
                m.bearing.lookahead_m,
                m.bearing.tries,
                m.bearing.after_detour_m
            ),
            (0.7, 1.5, 3, 1.0)
        );
        assert_eq!(m.hold.max_age_s, 3.0);
        let d = m.detour;
        assert_eq!(
            (
                d.max_deg,
                d.step_deg,
                d.min_depth_m,
                d.keep_side,
                d.past_m,
                d.ray_clearance_m
            ),
            (35.0, 5.0, 1.2, false, 0.0, None)
        );
        let robot = pixelnav_config::RobotConfig::load(shipped("robot.toml")).unwrap();
        let for_robot = m.for_robot(&robot).detour.ray_clearance_m.unwrap();
        assert!((for_robot - 0.38).abs() < 1e-12, "{for_robot}");
        assert_eq!((m.paper.min_matches, m.paper.max_alpha_deg), (20, 60.0));
        let t = load_config(shipped("method-tight-gaps.toml")).unwrap();
        let expect = SubgoalConfig {
            detour: DetourConfig {
                ray_clearance_m: Some(0.35),
                keep_side: true,
                past_m: 1.0,
                ..m.detour
            },
            ..m
        };
        assert_eq!(t, expect, "the variant changes the detour alone");
    }

    #[test]
    fn an_old_flat_key_says_where_it_moved_and_unknown_keys_are_refused() {
        let err = load_text("moved", "[subgoal]\nbearing_gain = 0.7\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("method.toml")
                && err.contains("subgoal.bearing_gain moved to [subgoal.bearing] gain"),
            "{err}"
        );
        let err = load_text("moved2", "[subgoal]\nray_clearance_m = 0.3\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("moved to [subgoal.detour] ray_clearance_m"),
            "{err}"
        );
        let err = load_text("unknown", "[subgoal.hold]\nenabled = true\nmax_age = 3.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("[subgoal.hold]") && err.contains("max_age"),
            "{err}"
        );
        let err = load_text("top", "[subgoal]\nfractoin = 0.5\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("fractoin"), "{err}");
        let err = load_text("range", "[subgoal.bearing]\nenabled = true\ngain = 2.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("subgoal.bearing.gain") && err.contains("[0, 1]"),
            "{err}"
        );
    }

    #[test]
    fn every_extension_is_off_by_default_and_paper_only_turns_them_off() {
        let d = SubgoalConfig::default();
        assert!(!d.fallback.enabled && !d.bearing.enabled && !d.hold.enabled && !d.detour.enabled);
        let m = load_config(shipped("method.toml")).unwrap();
        let p = m.paper_only();
        assert!(!p.fallback.enabled && !p.bearing.enabled && !p.hold.enabled && !p.detour.enabled);
        assert_eq!((p.paper, p.bearing.gain), (m.paper, m.bearing.gain));
    }
}
