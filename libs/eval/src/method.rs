//! The methods the evaluation compares: PixelNav, its ablations and the blind baseline, by the
//! names the command line and results.json use.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::named::by_name;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(into = "&'static str", try_from = "String")]
pub enum Method {
    PixelNav,
    /// The simulator's ground-truth mask instead of the traversability service (upper bound).
    GtTraversability,
    /// The paper's MPPI cost alone (config/methods/paper-cost.toml).
    PaperCost,
    /// No obstacle cost at all (config/methods/no-obstacle-cost.toml).
    NoObstacleCost,
    /// Teach-and-repeat along the taught odometry, blind to obstacles.
    Blind,
}

impl Method {
    /// Every method, in the order the paper suite runs and reports them.
    pub const ALL: [Method; 5] = [
        Method::PixelNav,
        Method::GtTraversability,
        Method::PaperCost,
        Method::NoObstacleCost,
        Method::Blind,
    ];

    /// The name on the command line, in run folders and in results.json's runs.
    pub fn name(self) -> &'static str {
        match self {
            Method::PixelNav => "pixelnav",
            Method::GtTraversability => "gt-traversability",
            Method::PaperCost => "paper-cost",
            Method::NoObstacleCost => "no-obstacle-cost",
            Method::Blind => "blind",
        }
    }

    /// The row label of the results tables.
    pub fn label(self) -> &'static str {
        match self {
            Method::PixelNav => "PixelNav",
            Method::GtTraversability => "PixelNav, ground-truth traversability",
            Method::PaperCost => "PixelNav, the paper's cost only",
            Method::NoObstacleCost => "PixelNav without obstacle cost",
            Method::Blind => "Blind teach-and-repeat",
        }
    }

    /// The method file of an ablation that changes method parameters, relative to the
    /// repository's `config/`: `methods/<name>.toml`, naming only what it changes over
    /// `method.toml`.
    pub fn ablation_file(self, config_dir: &Path) -> Option<PathBuf> {
        match self {
            Method::PaperCost | Method::NoObstacleCost => Some(
                config_dir
                    .join("methods")
                    .join(format!("{}.toml", self.name())),
            ),
            Method::PixelNav | Method::GtTraversability | Method::Blind => None,
        }
    }

    /// The simulator publishes its ground-truth mask (and no traversability service runs).
    pub fn truth_as_mask(self) -> bool {
        self == Method::GtTraversability
    }

    /// Whether this method's pipeline runs `service` (a name of config/pipeline-eval.toml).
    pub fn runs_service(self, service: &str) -> bool {
        const EVERY_METHOD: [&str; 2] = ["sim", "monitor"];
        if EVERY_METHOD.contains(&service) {
            return true;
        }
        match self {
            Method::Blind => service == "teach-repeat",
            Method::GtTraversability => service != "teach-repeat" && service != "traversability",
            Method::PixelNav | Method::PaperCost | Method::NoObstacleCost => {
                service != "teach-repeat"
            }
        }
    }
}

by_name!(Method, option = "--methods", what = "method");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_unknown_ones_list_the_known() {
        for m in Method::ALL {
            assert_eq!(m.name().parse::<Method>().unwrap(), m);
        }
        let e = "pixelnav2".parse::<Method>().unwrap_err().to_string();
        assert_eq!(
            e,
            "--methods: unknown method \"pixelnav2\"; methods: pixelnav, gt-traversability, \
             paper-cost, no-obstacle-cost, blind"
        );
    }

    #[test]
    fn each_method_runs_the_services_it_did_as_a_hand_written_pipeline() {
        let services = [
            "sim",
            "monitor",
            "teach-repeat",
            "traversability",
            "features",
            "localizer",
            "subgoal",
            "controller",
        ];
        let run = |m: Method| {
            services
                .iter()
                .filter(|s| m.runs_service(s))
                .copied()
                .collect::<Vec<_>>()
        };
        assert_eq!(run(Method::Blind), ["sim", "monitor", "teach-repeat"]);
        assert_eq!(
            run(Method::GtTraversability),
            [
                "sim",
                "monitor",
                "features",
                "localizer",
                "subgoal",
                "controller"
            ]
        );
        for m in [Method::PixelNav, Method::PaperCost, Method::NoObstacleCost] {
            assert_eq!(run(m), crate::method::PIXELNAV_SERVICES);
        }
    }
}

/// The services of a PixelNav run, in the order the eval pipeline starts them.
#[cfg(test)]
pub(crate) const PIXELNAV_SERVICES: [&str; 7] = [
    "sim",
    "monitor",
    "traversability",
    "features",
    "localizer",
    "subgoal",
    "controller",
];

#[cfg(test)]
mod shipped_files {
    use super::*;

    fn config_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config")
    }

    /// `a.b.c = value` for every value that is not a table.
    fn leaves(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(inner) => leaves(&key, inner, out),
                v => out.push((key, v.clone())),
            }
        }
    }

    fn leaf_map(t: &toml::Table) -> std::collections::BTreeMap<String, toml::Value> {
        let mut v = Vec::new();
        leaves("", t, &mut v);
        v.into_iter().collect()
    }

    #[test]
    fn every_ablation_file_is_method_toml_except_the_keys_it_names() {
        let dir = config_dir();
        let method = leaf_map(&pixelnav_config::load_table(dir.join("method.toml")).unwrap());
        let mut shipped: Vec<PathBuf> = std::fs::read_dir(dir.join("methods"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        shipped.sort();
        let mut expected: Vec<PathBuf> = Method::ALL
            .iter()
            .filter_map(|m| m.ablation_file(&dir))
            .collect();
        expected.sort();
        assert_eq!(
            shipped, expected,
            "one file per ablation of method parameters"
        );
        for file in shipped {
            let mut own: toml::Table = pixelnav_config::load(&file).unwrap();
            assert_eq!(
                own.remove("base")
                    .and_then(|b| b.as_str().map(str::to_string)),
                Some("../method.toml".to_string()),
                "{}",
                file.display()
            );
            let named = leaf_map(&own);
            assert!(!named.is_empty(), "{} names no change", file.display());
            let resolved = leaf_map(&pixelnav_config::load_table(&file).unwrap());
            for (key, value) in &named {
                assert!(
                    method.contains_key(key),
                    "{}: {key} is not a key of method.toml",
                    file.display()
                );
                assert_ne!(
                    &method[key],
                    value,
                    "{}: {key} changes nothing",
                    file.display()
                );
                assert_eq!(&resolved[key], value, "{}: {key}", file.display());
            }
            for (key, value) in &method {
                if !named.contains_key(key) {
                    assert_eq!(resolved.get(key), Some(value), "{}: {key}", file.display());
                }
            }
            assert_eq!(resolved.len(), method.len(), "{}", file.display());
        }
    }
}
