//! What an evaluation runs: suites, spaces, scenarios, trials and methods.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::named::by_name;
use crate::{EvalError, Method};

/// The paper's three scenarios per space; a perturbation's obstacles are in the world file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "&'static str", try_from = "String")]
pub enum Scenario {
    None,
    Perturbation1,
    Perturbation2,
}

impl Scenario {
    pub const ALL: [Scenario; 3] = [
        Scenario::None,
        Scenario::Perturbation1,
        Scenario::Perturbation2,
    ];

    /// The name on the command line and in results; also the simulator's `--perturbation`.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::None => "none",
            Scenario::Perturbation1 => "perturbation-1",
            Scenario::Perturbation2 => "perturbation-2",
        }
    }
}

by_name!(Scenario, option = "--scenarios", what = "scenario");

/// `paper`: both spaces, three scenarios, three trials, every method. `short`: Space 1,
/// perturbation 1, one trial, PixelNav and the blind baseline (what CI runs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Suite {
    Paper,
    Short,
}

impl FromStr for Suite {
    type Err = EvalError;

    fn from_str(s: &str) -> Result<Suite, EvalError> {
        match s {
            "paper" => Ok(Suite::Paper),
            "short" => Ok(Suite::Short),
            other => Err(EvalError::UnknownSuite(other.to_string())),
        }
    }
}

/// Choices that narrow or widen a suite (the command's `--spaces`, `--scenarios`, `--trials`,
/// `--methods`): comma-separated lists, `None` for the suite's own.
#[derive(Debug, Clone, Default)]
pub struct Selection {
    pub spaces: Option<String>,
    pub scenarios: Option<String>,
    pub trials: Option<usize>,
    pub methods: Option<String>,
}

/// The runs of an evaluation: every space x scenario x trial x method.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// World names (config/worlds/NAME.toml).
    pub spaces: Vec<String>,
    pub scenarios: Vec<Scenario>,
    pub trials: usize,
    pub methods: Vec<Method>,
}

impl Plan {
    pub fn new(suite: Suite, choice: &Selection) -> Result<Plan, EvalError> {
        let (spaces, scenarios, trials, methods): (&[&str], &[Scenario], usize, &[Method]) =
            match suite {
                Suite::Paper => (&["space1", "space2"], &Scenario::ALL, 3, &Method::ALL),
                Suite::Short => (
                    &["space1"],
                    &[Scenario::Perturbation1],
                    1,
                    &[Method::PixelNav, Method::Blind],
                ),
            };
        // Methods are checked first, as the command always did.
        let methods = parse_list(choice.methods.as_deref(), methods)?;
        let scenarios = parse_list(choice.scenarios.as_deref(), scenarios)?;
        Ok(Plan {
            spaces: match &choice.spaces {
                Some(list) => items(list).map(str::to_string).collect(),
                None => spaces.iter().map(|s| s.to_string()).collect(),
            },
            scenarios,
            trials: choice.trials.unwrap_or(trials),
            methods,
        })
    }

    pub fn total_runs(&self) -> usize {
        self.spaces.len() * self.scenarios.len() * self.trials * self.methods.len()
    }
}

fn items(list: &str) -> impl Iterator<Item = &str> {
    list.split(',').map(str::trim).filter(|x| !x.is_empty())
}

fn parse_list<T: FromStr<Err = EvalError> + Copy>(
    list: Option<&str>,
    default: &[T],
) -> Result<Vec<T>, EvalError> {
    match list {
        Some(list) => items(list).map(str::parse).collect(),
        None => Ok(default.to_vec()),
    }
}

/// One run to do, and the folder its files go to.
#[derive(Debug, Clone)]
pub struct RunSpec {
    pub space: String,
    pub scenario: Scenario,
    pub trial: usize,
    pub method: Method,
    pub dir: PathBuf,
}

impl RunSpec {
    /// `<out>/<space>/<scenario>/trial<N>/<method>`.
    pub fn in_suite(
        out: &Path,
        space: &str,
        scenario: Scenario,
        trial: usize,
        method: Method,
    ) -> RunSpec {
        RunSpec {
            space: space.to_string(),
            scenario,
            trial,
            method,
            dir: out.join(RunSpec::suite_path(space, scenario, trial, method)),
        }
    }

    /// `<space>/<scenario>/trial<N>/<method>`: where a run of a suite lives under its folder.
    fn suite_path(space: &str, scenario: Scenario, trial: usize, method: Method) -> PathBuf {
        Path::new(space)
            .join(scenario.name())
            .join(format!("trial{trial}"))
            .join(method.name())
    }

    /// [`RunSpec::suite_path`] of this run (its recordings' folder under `eval --record DIR`).
    pub fn relative_dir(&self) -> PathBuf {
        RunSpec::suite_path(&self.space, self.scenario, self.trial, self.method)
    }

    /// "space1 perturbation-1 trial 1 pixelnav" (picture titles).
    pub fn title(&self) -> String {
        format!(
            "{} {} trial {} {}",
            self.space, self.scenario, self.trial, self.method
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suites_have_their_defaults_and_choices_narrow_them() {
        let short = Plan::new(Suite::Short, &Selection::default()).unwrap();
        assert_eq!(short.spaces, ["space1"]);
        assert_eq!(short.scenarios, [Scenario::Perturbation1]);
        assert_eq!(short.methods, [Method::PixelNav, Method::Blind]);
        assert_eq!(short.total_runs(), 2);
        let paper = Plan::new(
            Suite::Paper,
            &Selection {
                methods: Some("blind, paper-cost,".into()),
                trials: Some(2),
                ..Selection::default()
            },
        )
        .unwrap();
        assert_eq!(paper.methods, [Method::Blind, Method::PaperCost]);
        assert_eq!(paper.total_runs(), 2 * 3 * 2 * 2);
        let e = Plan::new(
            Suite::Paper,
            &Selection {
                scenarios: Some("perturbation-3".into()),
                ..Selection::default()
            },
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "--scenarios: unknown scenario \"perturbation-3\"; scenarios: none, perturbation-1, \
             perturbation-2"
        );
        assert_eq!(
            "full".parse::<Suite>().unwrap_err().to_string(),
            "--suite \"full\": use paper or short"
        );
    }
}
