//! The pipeline split across two hosts on one computer: two domains, each under its own
//! supervisor, joined by `pixelnav service link` over zenoh on 127.0.0.1. The simulator and the
//! controller run in the robot's domain, traversability, features, localizer and subgoal in the
//! perception host's; nothing else joins them. Needs the `link` feature.

mod common;

use std::time::Duration;

use common::{Proc, pixelnav};

#[test]
fn the_demo_split_over_the_link_reaches_the_goal() {
    let out = std::env::temp_dir().join(format!("pixelnav-demo-split-{}", std::process::id()));
    let mut c = pixelnav();
    c.args(["demo", "--split", "--quiet", "--out"]).arg(&out);
    let mut p = Proc::spawn(c);
    let (_, status) = p.finish(Duration::from_secs(1200));
    let stdout = p.seen.join("\n");
    assert!(status.success(), "demo --split failed:\n{stdout}");
    assert!(
        stdout.contains("metrics: outcome GoalReached"),
        "the robot did not reach the goal over the link:\n{stdout}"
    );
    let run = out.join("run");
    let robot = pixelnav_link::LinkReport::load(&run.join("link-robot.json")).unwrap();
    let perception = pixelnav_link::LinkReport::load(&run.join("link-perception.json")).unwrap();
    // The two halves were apart: each half's supervisor ran only its own services.
    let robot_cfg = std::fs::read_to_string(run.join("robot.toml")).unwrap();
    let perception_cfg = std::fs::read_to_string(run.join("perception.toml")).unwrap();
    assert!(!robot_cfg.contains("\"traversability\""), "{robot_cfg}");
    assert!(
        !perception_cfg.contains("\"controller\""),
        "{perception_cfg}"
    );
    assert_ne!(robot.domain, perception.domain);
    // What one side sent, the other received: every frame and mask across (the lockstep world
    // waits for each command, so nothing is skipped at the source), hops timed.
    for (from, to, topic) in [
        (&robot, &perception, "frame"),
        (&robot, &perception, "odometry"),
        (&perception, &robot, "mask"),
        (&perception, &robot, "subgoal_pixel"),
    ] {
        let sent = from.topic("out", topic).unwrap();
        let got = to.topic("in", topic).unwrap();
        assert!(sent.samples > 100, "{topic}: {sent:?}");
        assert!(
            got.samples + 2 >= sent.samples,
            "{topic}: sent {} arrived {}",
            sent.samples,
            got.samples
        );
        assert!(got.hop_p50_us.unwrap() > 0.0, "{topic}: {got:?}");
    }
    assert_eq!(robot.inbox_drops, Some(0));
    assert_eq!(perception.inbox_drops, Some(0));
    assert!(stdout.contains("link hops"), "{stdout}");
    let _ = std::fs::remove_dir_all(&out);
}
