//! Recorded sessions in MCAP, opened by an independent reader (the `mcap` Python package and its
//! ROS 2 decoder, set up by scripts/setup-mcap-env.sh): the demo's recording holds exactly what
//! its publishers sent, and a recorder killed with SIGKILL leaves a file that reads back up to
//! its last complete chunk.

mod common;

use std::process::Stdio;
use std::time::Duration;

use common::{pixelnav, python_check, recorded_demo, scratch, start_recorder, unique_pipeline};

/// The independent reader's account of `file` (scripts/record/check_mcap.py).
fn check_mcap(file: &std::path::Path) -> serde_json::Value {
    python_check(
        "scripts/setup-mcap-env.sh",
        ".venv-mcap",
        "scripts/record/check_mcap.py",
        file,
    )
}

#[test]
fn the_demos_mcap_file_holds_every_message_its_publishers_sent() {
    let (dir, session, sent) = recorded_demo("pixelnav-record-demo", &[]);
    let file = session.join("session.mcap");
    let report = check_mcap(&file);
    println!("sent {sent:?}\n{report:#}");
    assert_eq!(report["ended"], "complete", "{report}");
    let topics = ["frame", "mask", "subgoal_pixel", "command", "odometry"];
    for topic in topics.into_iter().chain(["matches", "rollouts"]) {
        let channel = format!("/pixelnav/{topic}");
        let n = sent[topic];
        assert!(n > 100, "{topic}: only {n} sent");
        assert_eq!(report["channels"][&channel]["messages"], n, "{channel}");
        assert_eq!(report["summary_counts"][&channel], n, "{channel}");
    }
    let frame = &report["channels"]["/pixelnav/frame"]["sample"];
    assert_eq!(
        (
            &frame["type"],
            &frame["encoding"],
            &frame["width"],
            &frame["bytes"]
        ),
        (
            &"Image".into(),
            &"rgb8".into(),
            &320.into(),
            &(320 * 240 * 3).into()
        ),
        "{frame}"
    );
    for (channel, field) in [("matches", "matches"), ("rollouts", "sampled")] {
        let sample = &report["channels"][format!("/pixelnav/{channel}")]["sample"];
        assert!(
            sample.as_array().unwrap().contains(&field.into()),
            "{sample}"
        );
    }
    let mask = &report["channels"]["/pixelnav/mask"]["sample"];
    assert_eq!(mask["encoding"], "mono8", "{mask}");
    let command = &report["channels"]["/pixelnav/command"];
    assert_eq!(command["schema"], "geometry_msgs/msg/TwistStamped");
    assert_eq!(
        report["channels"]["/pixelnav/odometry"]["sample"]["type"],
        "Odometry"
    );
    // The camera replays the file: every recorded frame.
    let replay =
        pixelnav_camera_driver::replay::Replay::open_mcap(&file, None, 1.0, false).unwrap();
    assert_eq!(replay.len() as u64, sent["frame"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_recorder_killed_mid_run_leaves_an_mcap_file_readable_to_its_last_complete_chunk() {
    let name = unique_pipeline("kill9");
    let dir = scratch(&format!("pixelnav-kill9-{name}"));
    let session = dir.join("session");
    let mut recorder = start_recorder(&name, &session, &[], Stdio::null());
    std::thread::sleep(Duration::from_millis(1000));
    // 10 s of VGA frames at 20 Hz; the recorder dies 5 s in.
    let mut publisher = pixelnav()
        .args(["bus", "publish-test", "--pipeline", &name])
        .args(["--count", "200", "--rate", "20"])
        .args(["--width", "640", "--height", "480"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(5));
    recorder.kill().unwrap(); // SIGKILL
    recorder.wait().unwrap();
    assert!(publisher.wait().unwrap().success());
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(session.join("session.json")).unwrap())
            .unwrap();
    let report = check_mcap(&session.join("session.mcap"));
    println!("{manifest:#}\n{report:#}");
    assert!(
        report["summary_counts"].is_null(),
        "a killed writer wrote no summary"
    );
    let ended = report["ended"].as_str().unwrap();
    assert!(!ended.to_lowercase().contains("crc"), "{ended}");
    let frames = report["channels"]["/pixelnav/frame"]["messages"]
        .as_u64()
        .unwrap();
    // The manifest is rewritten every 2 s and the open chunk written every 1 s (checked every
    // 250 ms): the file holds at least the frames of the last manifest but 1.25 s of them.
    let in_manifest = manifest["frames_recorded"].as_u64().unwrap();
    assert!(in_manifest >= 20, "killed mid-run: {manifest}");
    assert!(
        frames + 25 >= in_manifest && frames <= 110,
        "{frames} frames in the file, {in_manifest} in the last manifest"
    );
    let sample = &report["channels"]["/pixelnav/frame"]["sample"];
    assert_eq!(sample["bytes"], 640 * 480 * 3, "{sample}");
    // Our own reader (the camera's replay) reads the same frames.
    let replay = pixelnav_camera_driver::replay::Replay::open_mcap(
        &session.join("session.mcap"),
        None,
        1.0,
        false,
    )
    .unwrap();
    assert_eq!(replay.len() as u64, frames);
    let _ = std::fs::remove_dir_all(&dir);
}
