//! The seeded short evaluation suite, end to end: teach, graph, then PixelNav and the blind
//! baseline as supervised multi-process pipelines on Space 1 with its first target obstacle.

mod common;

use std::time::Duration;

use common::{Proc, pixelnav};
use pixelnav_eval::Method;

#[test]
fn short_suite_runs_and_pixelnav_hits_the_target_no_more_than_the_blind_baseline() {
    let out = std::env::temp_dir().join(format!("pixelnav-eval-short-{}", std::process::id()));
    let mut c = pixelnav();
    c.args(["eval", "--suite", "short", "--quiet", "--out"])
        .arg(&out);
    let mut p = Proc::spawn(c);
    let (_, status) = p.finish(Duration::from_secs(1200));
    assert!(status.success(), "eval failed: {:?}", p.seen);
    let results = pixelnav_eval::Results::load(&out.join("results.json")).unwrap();
    let get = |method: Method| results.row("space1", method).unwrap().metrics.clone();
    let pixelnav = get(Method::PixelNav);
    let blind = get(Method::Blind);
    assert_eq!(pixelnav.runs, 1);
    assert_eq!(blind.runs, 1);
    assert!(
        pixelnav.tdcr <= blind.tdcr,
        "pixelnav {pixelnav:?} blind {blind:?}"
    );
    for run in &results.runs {
        assert!(run.picture.is_file(), "{run:?}");
        // Every freeze is put down to a cause; PixelNav's from its navigation record.
        assert_eq!(run.freeze_causes.len() as u32, run.freezes, "{run:?}");
        if run.method == Method::PixelNav {
            assert!(
                run.freeze_causes.iter().all(|c| c != "no record"),
                "{run:?}"
            );
            // The navigation record says where the ray was drawn and what pulled it.
            let episode: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(run.picture.with_file_name("episode.json")).unwrap(),
            )
            .unwrap();
            let samples = episode["navigation"].as_array().unwrap();
            for key in ["steer", "pixel", "bearing", "bearing_node"] {
                assert!(
                    samples.iter().any(|n| !n[key].is_null()),
                    "no sample has {key}"
                );
            }
            // The localizer's lag is read off the navigation record; the blind baseline has none.
            assert!(run.localizer_lag_p90_m.is_some(), "{run:?}");
        } else {
            assert!(run.localizer_lag_p90_m.is_none(), "{run:?}");
        }
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("Freezes by the subgoal pixel's status"), "{md}");
    assert!(md.contains("Localizer lag"), "{md}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn an_unknown_scenario_is_named_with_the_known_ones() {
    let mut c = pixelnav();
    c.args(["eval", "--scenarios", "perturbation-3", "--quiet", "--out"])
        .arg(std::env::temp_dir().join("pixelnav-eval-never-written"));
    let out = c.output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--scenarios: unknown scenario \"perturbation-3\"")
            && err.contains("none, perturbation-1, perturbation-2"),
        "{err}"
    );
}
