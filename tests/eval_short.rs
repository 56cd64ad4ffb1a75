//! The seeded short evaluation suite, end to end: teach, graph, then PixelNav and the blind
//! baseline as supervised multi-process pipelines on Space 1 with its first target obstacle.

mod common;

use std::time::Duration;

use common::{Proc, pixelnav};
use pixelnav_eval::Method;

/// One evaluation at a time: they share the two cores, and each is timed by the world's clock.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn short_suite_runs_and_pixelnav_hits_the_target_no_more_than_the_blind_baseline() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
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
        // The base's own record: it moved, and never on a stale command.
        let executed =
            pixelnav_sim::executed::summarize(&run.picture.with_file_name("executed.csv"), 0.1)
                .unwrap();
        assert!(executed.moving_s > 10.0, "{executed:?}");
        assert_eq!(executed.stale_moving_s, 0.0, "{executed:?}");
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

/// Chaos in the loop, bounded: the blind baseline's run with its controller killed or hung every
/// 8-16 s (slower than the supervisor's restart intensity, 5 in 30 s, past which it safe-stops
/// the pipeline by design); every fault is followed to its repair and the base never moves on a
/// stale command.
#[test]
fn under_chaos_every_fault_is_repaired_and_the_robot_never_moves_on_a_stale_command() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = std::env::temp_dir().join(format!("pixelnav-eval-chaos-{}", std::process::id()));
    let mut c = pixelnav();
    c.args([
        "eval",
        "--suite",
        "short",
        "--methods",
        "blind",
        "--chaos",
        "8",
        "--chaos-liveness-s",
        "1.5",
        "--quiet",
        "--out",
    ])
    .arg(&out);
    let mut p = Proc::spawn(c);
    let (_, status) = p.finish(Duration::from_secs(1200));
    assert!(status.success(), "eval failed: {:?}", p.seen);
    let results = pixelnav_eval::Results::load(&out.join("results.json")).unwrap();
    let run = &results.runs[0];
    let chaos = run.chaos.as_ref().expect("a chaos report");
    println!("{chaos:#?}");
    assert!(chaos.kills + chaos.hangs >= 2, "{chaos:?}");
    assert_eq!(chaos.unrecovered, 0, "{chaos:?}");
    assert_eq!(chaos.hangs_detected_late, 0, "{chaos:?}");
    assert!(chaos.executed.moving_s > 10.0, "{chaos:?}");
    assert_eq!(chaos.executed.stale_moving_s, 0.0, "{chaos:?}");
    assert_eq!(
        run.outcome,
        pixelnav_sim::episode::Outcome::GoalReached,
        "{run:?}"
    );
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("### Chaos"), "{md}");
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
