//! The simulator settings of one trial: config/sim.toml, with what the evaluation protocol
//! changes laid over its `[sim]` table as typed values, checked by the simulator's own types.

use std::path::Path;

use pixelnav_sim::appearance::Appearance;
use pixelnav_sim::episode::EpisodeConfig;
use pixelnav_sim::service::SimSettings;
use serde::{Deserialize, Serialize};

use crate::{EvalError, Method};

/// What the evaluation sets in `[sim]`; everything else (pacing, the startup wait, `[episode]`,
/// lockstep unless set here) is config/sim.toml's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialConditions {
    /// How long a lockstep step waits for its command: 60 s, not config/sim.toml's 2 s. In step
    /// (every stage waits for frame N's inputs) a run is a function of its seed only while every
    /// step is answered within this; a loaded machine (a CI job beside it) must slow the run,
    /// not change it. A stage that dies is restarted by the supervisor well within it.
    pub step_timeout_s: f64,
    pub truth_as_mask: bool,
    /// Start pose jitter (standard deviations).
    pub start_jitter_m: f64,
    pub start_jitter_deg: f64,
    pub seed: u64,
    /// Wheel odometry error.
    pub odometry_scale_error: f64,
    pub odometry_yaw_drift_rad_per_m: f64,
    /// A lighting change, as 12-24 h after teaching.
    pub appearance: Appearance,
    /// Set: overrides the file's lockstep (chaos runs the world in real time).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lockstep: Option<bool>,
}

/// [`TrialConditions::step_timeout_s`].
pub const STEP_TIMEOUT_S: f64 = 60.0;

/// Lighting per trial (brightness, temperature shift K, noise sigma), cycled.
const LIGHTS: [(f64, f64, f64); 4] = [
    (0.85, -800.0, 2.0),
    (1.15, 800.0, 3.0),
    (0.95, -1500.0, 4.0),
    (1.05, 1200.0, 2.5),
];

impl TrialConditions {
    /// Trial `trial` (from 1) of an evaluation seeded with `seed`: the seed drives the world's
    /// random choices (start jitter, sensor noise, odometry error) and shifts the cycle of
    /// lightings (seed 1 starts it at the first). The method's own seeds (MPPI's samples,
    /// RANSAC's) are the method file's.
    pub fn for_trial(trial: usize, seed: u64, method: Method) -> TrialConditions {
        let shift = (seed.max(1) - 1) as usize;
        let (brightness, temperature_shift_k, noise_sigma) =
            LIGHTS[(trial.max(1) - 1 + shift) % LIGHTS.len()];
        TrialConditions {
            step_timeout_s: STEP_TIMEOUT_S,
            truth_as_mask: method.truth_as_mask(),
            start_jitter_m: 0.1,
            start_jitter_deg: 3.0,
            seed: seed * 1000 + trial as u64,
            odometry_scale_error: 0.02,
            odometry_yaw_drift_rad_per_m: 0.01,
            appearance: Appearance {
                brightness,
                temperature_shift_k,
                noise_sigma,
            },
            lockstep: None,
        }
    }

    /// config/sim.toml (`base`, with its own `base` if any) with these conditions in `[sim]`, as
    /// the table a run's settings file holds; refused when the simulator could not read it.
    pub fn settings_table(&self, base: &Path) -> Result<toml::Table, EvalError> {
        let mut table = pixelnav_config::load_table(base)?;
        let sim = table
            .entry("sim")
            .or_insert_with(|| toml::Table::new().into());
        let Some(sim) = sim.as_table_mut() else {
            return Err(pixelnav_config::ConfigError::new(base, "sim: must be a table").into());
        };
        let conditions = toml::Table::try_from(self).map_err(|source| EvalError::Toml {
            path: base.to_path_buf(),
            source,
        })?;
        // Each key replaces the file's (appearance as a whole: the trial sets all of it).
        sim.extend(conditions);
        read_back(base, &table)?;
        Ok(table)
    }
}

/// The settings as the simulator reads them: `[sim]` and `[episode]`.
pub fn read_back(
    file: &Path,
    table: &toml::Table,
) -> Result<(SimSettings, EpisodeConfig), EvalError> {
    let section = |name: &str| {
        table
            .get(name)
            .cloned()
            .unwrap_or_else(|| toml::Table::new().into())
    };
    let bad = |name: &str, e: toml::de::Error| {
        pixelnav_config::ConfigError::new(file, format!("in [{name}]: {}", e.message()))
    };
    let sim = SimSettings::deserialize(section("sim")).map_err(|e| bad("sim", e))?;
    let episode = EpisodeConfig::deserialize(section("episode")).map_err(|e| bad("episode", e))?;
    Ok((sim, episode))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped_sim_toml() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim.toml")
    }

    #[test]
    fn a_trial_changes_only_its_conditions_in_the_shipped_settings() {
        let base = shipped_sim_toml();
        let (file_sim, file_episode) =
            read_back(&base, &pixelnav_config::load_table(&base).unwrap()).unwrap();
        let trial = TrialConditions::for_trial(2, 1, Method::GtTraversability);
        let table = trial.settings_table(&base).unwrap();
        let (sim, episode) = read_back(&base, &table).unwrap();
        assert_eq!(episode, file_episode, "[episode] is the file's");
        assert_eq!(
            (sim.lockstep, sim.min_step_wall_s, sim.startup_timeout_s),
            (
                file_sim.lockstep,
                file_sim.min_step_wall_s,
                file_sim.startup_timeout_s
            )
        );
        assert_eq!(sim.step_timeout_s, STEP_TIMEOUT_S);
        assert_eq!(file_sim.step_timeout_s, 2.0, "the interactive pipeline's");
        assert!(sim.truth_as_mask);
        assert_eq!((sim.start_jitter_m, sim.start_jitter_deg), (0.1, 3.0));
        assert_eq!(sim.seed, 1002);
        assert_eq!(
            (sim.odometry_scale_error, sim.odometry_yaw_drift_rad_per_m),
            (0.02, 0.01)
        );
        assert_eq!(
            sim.appearance,
            Appearance {
                brightness: 1.15,
                temperature_shift_k: 800.0,
                noise_sigma: 3.0
            }
        );
        // The lights cycle after four trials; PixelNav reads the learned mask.
        let fifth = TrialConditions::for_trial(5, 1, Method::PixelNav);
        assert_eq!(fifth.appearance.brightness, 0.85);
        assert!(!fifth.truth_as_mask);
        assert_eq!(fifth.seed, 1005);
        // Another seed: other random draws and another light for the same trial.
        let other = TrialConditions::for_trial(1, 2, Method::PixelNav);
        assert_eq!(other.seed, 2001);
        assert_eq!(other.appearance.brightness, 1.15);
    }

    #[test]
    fn settings_the_simulator_would_refuse_are_refused_with_the_file() {
        let dir = pixelnav_files::scratch_dir("eval-sim").unwrap();
        let bad = dir.join("sim.toml");
        std::fs::write(&bad, "[sim]\nlockstep = 3\n").unwrap();
        let e = TrialConditions::for_trial(1, 1, Method::PixelNav)
            .settings_table(&bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("sim.toml") && e.contains("[sim]"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_trial_under_the_realistic_file_keeps_its_camera_and_wheels() {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim-realistic.toml");
        let table = TrialConditions::for_trial(1, 1, Method::PixelNav)
            .settings_table(&file)
            .unwrap();
        let (sim, _) = read_back(&file, &table).unwrap();
        assert_eq!(
            (sim.camera.shake_pitch_deg, sim.camera.exposure_s),
            (0.8, 0.008)
        );
        assert_eq!((sim.wheels.slip, sim.wheels.turn_error), (0.05, 0.03));
        assert!(!sim.lockstep, "a real robot's clock runs free");
        assert_eq!(sim.odometry_scale_error, 0.02, "the trial's");
        let (ideal, _) = read_back(
            &shipped_sim_toml(),
            &pixelnav_config::load_table(shipped_sim_toml()).unwrap(),
        )
        .unwrap();
        assert_eq!(
            ideal.wheels,
            pixelnav_sim::odometry::WheelOdometry::default()
        );
    }
}
