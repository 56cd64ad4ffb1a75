//! The seeded short evaluation suite, end to end: teach, graph, then PixelNav and the blind
//! baseline as supervised multi-process pipelines on Space 1 with its first target obstacle.

mod common;

use std::time::Duration;

use common::{Proc, pixelnav};

#[test]
fn short_suite_runs_and_pixelnav_hits_the_target_no_more_than_the_blind_baseline() {
    let out = std::env::temp_dir().join(format!("pixelnav-eval-short-{}", std::process::id()));
    let mut c = pixelnav();
    c.args(["eval", "--suite", "short", "--quiet", "--out"])
        .arg(&out);
    let mut p = Proc::spawn(c);
    let (_, status) = p.finish(Duration::from_secs(1200));
    assert!(status.success(), "eval failed: {:?}", p.seen);
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let rows = results["space1"].as_array().unwrap();
    let get = |label: &str| {
        rows.iter()
            .find(|r| r["method"].as_str().unwrap().starts_with(label))
            .unwrap()["metrics"]
            .clone()
    };
    let pixelnav = get("PixelNav");
    let blind = get("Blind");
    assert_eq!(pixelnav["runs"], 1);
    assert_eq!(blind["runs"], 1);
    assert!(
        pixelnav["tdcr"].as_f64().unwrap() <= blind["tdcr"].as_f64().unwrap(),
        "pixelnav {pixelnav} blind {blind}"
    );
    for run in results["runs"].as_array().unwrap() {
        assert!(
            std::path::Path::new(run["picture"].as_str().unwrap()).is_file(),
            "{run}"
        );
        // Every freeze is put down to a cause; PixelNav's from its navigation record.
        let causes = run["freeze_causes"].as_array().unwrap();
        assert_eq!(
            causes.len() as u64,
            run["freezes"].as_u64().unwrap(),
            "{run}"
        );
        if run["method"] == "pixelnav" {
            assert!(causes.iter().all(|c| c != "no record"), "{run}");
            // The navigation record says where the ray was drawn and what pulled it.
            let picture = std::path::Path::new(run["picture"].as_str().unwrap());
            let episode: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(picture.with_file_name("episode.json")).unwrap(),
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
            assert!(run["localizer_lag_p90_m"].as_f64().is_some(), "{run}");
        } else {
            assert!(run["localizer_lag_p90_m"].is_null(), "{run}");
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
