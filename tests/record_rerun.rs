//! Rerun recordings, opened by the rerun tools of the pinned version (`rerun rrd verify` and
//! `rerun rrd print` from the rerun-sdk wheel, set up by scripts/setup-rerun-env.sh). With the
//! `rerun` feature (`cargo test --release -p pixelnav --features rerun --test record_rerun`): the
//! demo's `session.rrd` holds one image, mask, command, pose, subgoal-pixel fit, belief, set of
//! keypoint matches and set of MPPI rollouts per message its publishers sent, and a folder session
//! converts to one. Without it: the rerun flags are refused with the way to get them, before
//! anything runs.

mod common;

#[cfg(feature = "rerun")]
mod with_rerun {
    use std::process::Stdio;
    use std::time::Duration;

    use super::common::{
        pixelnav, python_check, recorded_demo, scratch, start_recorder_with, unique_pipeline,
    };

    /// A recorder (with `args`) hears 30 frames of `bus publish-test` and stops on SIGTERM;
    /// returns the session folder.
    fn record_30_frames(tag: &str, args: &[&str]) -> std::path::PathBuf {
        let name = unique_pipeline(tag);
        let dir = scratch(&format!("pixelnav-{tag}-{name}"));
        let session = dir.join("session");
        let mut recorder = start_recorder_with(&name, &session, args, &[], Stdio::inherit());
        std::thread::sleep(Duration::from_millis(1000));
        let status = pixelnav()
            .args(["bus", "publish-test", "--pipeline", &name])
            .args(["--count", "30", "--rate", "30"])
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success());
        std::thread::sleep(Duration::from_millis(1500));
        // SAFETY: a signal to our own child.
        unsafe { libc::kill(recorder.id() as i32, libc::SIGTERM) };
        assert!(recorder.wait().unwrap().success());
        session
    }

    fn manifest(session: &std::path::Path) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(session.join("session.json")).unwrap())
            .unwrap()
    }

    fn check_rrd(file: &std::path::Path) -> serde_json::Value {
        python_check(
            "scripts/setup-rerun-env.sh",
            ".venv-rerun",
            "scripts/record/check_rrd.py",
            file,
        )
    }

    #[test]
    fn the_demos_rrd_holds_one_entry_per_message_its_publishers_sent() {
        let (dir, session, sent) = recorded_demo("pixelnav-rerun-demo", &["--rerun"]);
        let report = check_rrd(&session.join("session.rrd"));
        println!("sent {sent:?}\n{report:#}");
        assert_eq!(report["verified"], true, "{report}");
        assert_eq!(report["written_by"], "0.36.3");
        let e = &report["entities"];
        for (topic, entity, archetype) in [
            ("frame", "/camera/image", "Image"),
            ("mask", "/camera/mask", "SegmentationImage"),
            ("command", "/command/v", "Scalars"),
            ("odometry", "/top/robot", "Arrows2D"),
            ("subgoal_pixel", "/matching/inliers", "Scalars"),
            ("subgoal", "/belief/confidence", "Scalars"),
            ("subgoal", "/graph/localized", "Points2D"),
            ("matches", "/camera/matches", "LineStrips2D"),
            ("rollouts", "/top/rollouts/chosen", "LineStrips2D"),
            ("rollouts", "/top/rollouts/sampled", "LineStrips2D"),
        ] {
            let n = sent[topic];
            assert!(n > 50, "{topic}: only {n} sent");
            assert_eq!(e[entity][archetype], n, "{entity} against {topic}");
        }
        // Every valid subgoal pixel is drawn with its ray; the others clear them.
        let pixels = &e["/camera/subgoal_pixel"];
        assert!(pixels["Points2D"].as_u64().unwrap() > sent["subgoal_pixel"] / 2);
        assert_eq!(
            pixels["Points2D"], e["/camera/subgoal_ray"]["LineStrips2D"],
            "{pixels}"
        );
        assert_eq!(e["/camera"]["AnnotationContext"], 1, "the mask's classes");
        assert_eq!(e["/graph/nodes"]["Points2D"], 1, "the taught graph, static");
        // The robot's path on the graph grows as the localizer moves along the taught route.
        let trail = e["/graph/localized_trail"]["LineStrips2D"]
            .as_u64()
            .unwrap();
        assert!((10..=sent["subgoal"]).contains(&trail), "{trail}");
        for stage in ["camera", "traversability", "controller", "end_to_end"] {
            // Commands without a trace of the stage (the stop at start-up) have no entry.
            let latency = e[format!("/latency/command/{stage}")]["Scalars"]
                .as_u64()
                .unwrap();
            assert!(
                latency <= sent["command"] && latency + 2 >= sent["command"],
                "{stage}: {latency}"
            );
        }
        let manifest = manifest(&session);
        assert_eq!(manifest["rerun"], "session.rrd");
        assert_eq!(manifest["rerun_messages"]["frame"], sent["frame"]);
        assert!(manifest.get("rerun_dropped").is_none(), "{manifest}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_folder_session_converts_to_rrd() {
        let session = record_30_frames("rrd-convert", &[]);
        let out = pixelnav()
            .args(["record", "convert", "--to", "rrd", "--quiet"])
            .arg(&session)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report = check_rrd(&session.join("session.rrd"));
        assert_eq!(report["verified"], true, "{report}");
        assert_eq!(report["entities"]["/camera/image"]["Image"], 30, "{report}");
        // Never over a file already there.
        let again = pixelnav()
            .args(["record", "convert", "--to", "rrd", "--quiet"])
            .arg(&session)
            .output()
            .unwrap();
        assert!(!again.status.success());
        assert!(String::from_utf8_lossy(&again.stderr).contains("already there"));
        let _ = std::fs::remove_dir_all(session.parent().unwrap());
    }

    #[test]
    fn a_viewer_that_is_not_there_costs_the_session_nothing() {
        // Nothing listens on port 9: the stream cannot be delivered.
        let url = "rerun+http://127.0.0.1:9/proxy";
        let session = record_30_frames("rrd-no-viewer", &["--rerun-connect", url]);
        let m = manifest(&session);
        assert_eq!(m["complete"], true, "{m}");
        assert_eq!(m["frames_recorded"], 30, "{m}");
        assert_eq!(m["mcap_messages"]["/pixelnav/frame"], 30, "{m}");
        assert_eq!(m["rerun_connect"], url, "{m}");
        let _ = std::fs::remove_dir_all(session.parent().unwrap());
    }
}

#[cfg(not(feature = "rerun"))]
#[test]
fn without_the_rerun_feature_its_flags_are_refused_before_anything_runs() {
    let dir = common::scratch("pixelnav-no-rerun");
    let out = dir.join("demo");
    let out_s = out.to_str().unwrap();
    let session = dir.join("session");
    let session_s = session.to_str().unwrap();
    for args in [
        vec!["demo", "--quiet", "--rerun", "--out", out_s],
        vec![
            "service",
            "recorder",
            "--pipeline",
            "p",
            "--out",
            session_s,
            "--rerun",
        ],
        vec!["record", "convert", "--to", "rrd", session_s],
        vec![
            "demo",
            "--quiet",
            "--rerun-connect",
            "rerun+http://127.0.0.1:9876/proxy",
            "--out",
            out_s,
        ],
    ] {
        let err = common::run_err(&args);
        assert!(
            err.contains("built without rerun") && err.contains("--features rerun"),
            "{args:?}: {err}"
        );
        assert!(
            !out.exists() && !session.exists(),
            "{args:?} ran before refusing"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
