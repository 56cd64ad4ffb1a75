//! A taught run replayed through the whole pipeline as a real robot would run it: camera service
//! (replay) -> traversability -> features -> localizer -> subgoal -> controller -> base (UDP sink),
//! plus the recorder, all supervised processes on iceoryx2. The localizer must follow the replay
//! along the graph, the base must receive motion, and when the replay ends the base watchdog must
//! stop the robot. The recorded session must be complete and replayable.

mod common;

use std::net::UdpSocket;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use common::{Proc, json, pixelnav, run_ok, unique_pipeline};
use pixelnav_base::wire::SetPoint;
use pixelnav_bus::Bus;
use pixelnav_types::{PipelineName, topics};

fn repo(p: &str) -> String {
    common::root().join(p).display().to_string()
}

fn service(name: &str, args: &[&str]) -> String {
    let exe = env!("CARGO_BIN_EXE_pixelnav");
    let quoted: Vec<String> = args.iter().map(|a| format!("{a:?}")).collect();
    format!(
        "[[service]]\nname = \"{name}\"\ncommand = \"{exe}\"\nargs = [\"service\", \"{name}\", {}]\n\
         restart = \"on-failure\"\nready_timeout_s = 60\n",
        quoted.join(", ")
    )
}

#[test]
fn a_replayed_run_drives_the_whole_pipeline_and_the_base_stops_when_it_ends() {
    let dir = std::env::temp_dir().join(format!("pixelnav-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let teach = dir.join("teach");
    let graph = dir.join("graph.pnvg");
    let session = dir.join("session");
    let (robot, method) = (repo("config/robot.toml"), repo("config/method.toml"));
    run_ok(&[
        "sim",
        "teach",
        "--world",
        &repo("config/worlds/space1.toml"),
        "--out",
        &teach.display().to_string(),
        "--robot",
        &robot,
        "--quiet",
    ]);
    run_ok(&[
        "graph",
        "build",
        "--teach",
        &teach.display().to_string(),
        "--out",
        &graph.display().to_string(),
        "--method",
        &method,
        "--robot",
        &robot,
        "--quiet",
    ]);
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let name = unique_pipeline("replay");
    let (g, frames, traj) = (
        graph.display().to_string(),
        teach.join("frames").display().to_string(),
        teach.join("trajectory.tum").display().to_string(),
    );
    let target = socket.local_addr().unwrap().to_string();
    let session_s = session.display().to_string();
    let p = name.as_str();
    let toml = [
        format!("pipeline = \"{name}\"\n"),
        service(
            "recorder",
            &["--pipeline", p, "--out", &session_s, "--every", "5"],
        ),
        service(
            "base",
            &[
                "--pipeline",
                p,
                "--robot",
                &robot,
                "--driver",
                "udp",
                "--target",
                &target,
            ],
        ),
        service(
            "controller",
            &["--pipeline", p, "--robot", &robot, "--method", &method],
        ),
        service(
            "subgoal",
            &[
                "--pipeline",
                p,
                "--graph",
                &g,
                "--robot",
                &robot,
                "--method",
                &method,
            ],
        ),
        service(
            "localizer",
            &["--pipeline", p, "--graph", &g, "--method", &method],
        ),
        service("features", &["--pipeline", p, "--method", &method]),
        service("traversability", &["--pipeline", p, "--method", &method]),
    ]
    .concat();
    let cfg = dir.join("pipeline.toml");
    std::fs::write(&cfg, toml).unwrap();
    let mut c = pixelnav();
    c.args(["up", "--config"]).arg(&cfg);
    let mut supervisor = Proc::spawn(c);

    // Everything but the camera runs; then the camera starts replaying (speed 2) as a swap-in
    // would, so no frame is lost to start-up.
    let status = || -> Option<serde_json::Value> {
        let out = pixelnav()
            .args(["status", "--json", "--pipeline", &name])
            .output()
            .ok()?;
        out.status
            .success()
            .then(|| json(String::from_utf8_lossy(&out.stdout).trim()))
    };
    let deadline = Instant::now() + Duration::from_secs(90);
    while !status().is_some_and(|s| {
        s["services"]
            .as_array()
            .unwrap()
            .iter()
            .all(|x| x["state"] == "running")
    }) {
        assert!(Instant::now() < deadline, "pipeline did not come up");
        std::thread::sleep(Duration::from_millis(200));
    }
    let bus = Bus::open(&PipelineName::new(&name).unwrap(), "test-observer").unwrap();
    let subgoals = bus.subscriber(&topics::SUBGOAL).unwrap();
    let mut camera = pixelnav();
    camera.args([
        "service",
        "camera",
        "--pipeline",
        &name,
        "--robot",
        &robot,
        "--replay",
        &frames,
        "--timestamps",
        &traj,
        "--speed",
        "2",
    ]);
    let mut camera = Proc::spawn(camera);

    let graph_file = pixelnav_graph::Graph::load(&graph).unwrap();
    let mut moving = 0usize;
    let mut last_stop_run = 0usize;
    let (mut near, mut localized) = (0usize, 0usize);
    let deadline = Instant::now() + Duration::from_secs(120);
    while camera.child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "replay did not finish");
        let mut buf = [0u8; 64];
        if let Ok(n) = socket.recv(&mut buf) {
            let sp = SetPoint::decode(&buf[..n]).unwrap();
            if sp.stop {
                last_stop_run += 1;
            } else {
                moving += 1;
                last_stop_run = 0;
            }
        }
        while let Some(s) = subgoals.receive().unwrap() {
            let s = *s.payload();
            if s.localized_node as usize >= graph_file.len() {
                continue;
            }
            localized += 1;
            let node_frame = graph_file.nodes[s.localized_node as usize].frame as i64;
            // Within 2 s of route (20 frames at the 10 Hz teach rate).
            if (node_frame - s.trace.frame_id as i64).abs() <= 20 {
                near += 1;
            }
        }
    }
    let (_, status_code) = camera.finish(Duration::from_secs(5));
    assert!(status_code.success(), "the replay exits 0 at its end");
    println!(
        "replay: {moving} moving set-points; localizer within 20 frames on {near}/{localized}"
    );
    assert!(moving > 50, "the base received {moving} moving set-points");
    assert!(localized > 20, "only {localized} subgoals");
    // The replay runs at 2x and the localizer's odometry is the base's dead reckoning of the
    // commands, not the replayed motion, so its belief drifts from the frames; on the 2-core VM
    // the fraction was 0.78 and 0.80 in two quiet runs (2026-12-17): 0.7 leaves room for that and
    // still fails a localizer that loses the route.
    assert!(
        near as f64 >= 0.7 * localized as f64,
        "localizer near the replayed frame on {near}/{localized}"
    );

    // No more frames: the watchdog brings the base to a stop within its timeout and keeps it.
    let quiet_since = Instant::now();
    let mut stops = last_stop_run;
    while stops < 10 {
        assert!(
            quiet_since.elapsed() < Duration::from_secs(3),
            "the base did not stop after the replay ended"
        );
        let mut buf = [0u8; 64];
        if let Ok(n) = socket.recv(&mut buf) {
            if SetPoint::decode(&buf[..n]).unwrap().stop {
                stops += 1;
            } else {
                stops = 0;
            }
        }
    }

    run_ok(&["down", "--pipeline", &name]);
    let (_, st) = supervisor.finish(Duration::from_secs(30));
    assert!(st.success(), "supervisor exit {st}");

    // The recorder's session: complete, consistent, and replayable as a camera source.
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(session.join("session.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["complete"], true, "{manifest}");
    let recorded = manifest["frames_recorded"].as_u64().unwrap() as usize;
    assert!(recorded > 10, "{manifest}");
    let pngs = pixelnav_files::list_images(&session.join("frames")).unwrap();
    assert_eq!(pngs.len(), recorded);
    let csv_rows = std::fs::read_to_string(session.join("frames.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(csv_rows, recorded + 1, "one row per frame plus the header");
    assert!(manifest["commands"].as_u64().unwrap() > 0);
    let replay =
        pixelnav_camera_driver::replay::Replay::open(&session, None, 30.0, 1.0, false).unwrap();
    assert_eq!(replay.len(), recorded);
    let _: PathBuf = session;
    let _ = std::fs::remove_dir_all(&dir);
}
