//! The pipeline split across two hosts on one computer: two domains, each under its own
//! supervisor, joined by `pixelnav service link` over zenoh on 127.0.0.1. The simulator and the
//! controller run in the robot's domain, traversability, features, localizer and subgoal in the
//! perception host's; nothing else joins them. Needs the `link` feature.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::{Proc, pixelnav};

/// Both halves of the story in one test, so that Space 1 is taught once: the demo split over
/// the link reaches the goal; then, on the shipped split files with the demo's graph, killing the
/// robot's link stops the robot in time and the restarted link resumes it, and a link slower
/// than the controller's input age keeps the robot standing.
#[test]
fn the_split_pipeline_reaches_the_goal_and_stops_safely_when_its_link_dies_or_lags() {
    let out = std::env::temp_dir().join(format!("pixelnav-demo-split-{}", std::process::id()));
    demo_split_reaches_the_goal(&out);
    let graph = out.join("space1/graph.pnvg");
    killing_the_robots_link_stops_the_robot_in_time_and_the_restarted_link_resumes_it(&graph);
    a_link_slower_than_the_input_age_stops_the_robot(&graph);
    let _ = std::fs::remove_dir_all(&out);
}

fn demo_split_reaches_the_goal(out: &Path) {
    let mut c = pixelnav();
    c.args(["demo", "--split", "--quiet", "--out"]).arg(out);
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
}

fn monotonic_ns() -> u64 {
    pixelnav_types::monotonic_ns()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// One line of the simulated base's record of what it executed.
#[derive(Debug, Clone, Copy)]
struct Step {
    executed_ns: u64,
    issued_ns: u64,
    valid_until_ns: u64,
    v: f64,
    w: f64,
}

impl Step {
    fn moving(&self) -> bool {
        self.v.abs() > 1e-6 || self.w.abs() > 1e-6
    }
}

fn steps(executed: &Path) -> Vec<Step> {
    let text = std::fs::read_to_string(executed).unwrap_or_default();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f.len() == 7).then(|| Step {
                executed_ns: f[0].parse().unwrap(),
                issued_ns: f[2].parse().unwrap(),
                valid_until_ns: f[3].parse().unwrap(),
                v: f[4].parse().unwrap(),
                w: f[5].parse().unwrap(),
            })
        })
        .collect()
}

/// The pids of the links started from pipeline file `config`.
fn link_pids(config: &Path) -> Vec<i32> {
    let out = std::process::Command::new("pgrep")
        .args(["-f", &format!("service link --config {}", config.display())])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect()
}

/// Waits until `cond` holds, polling; false after `timeout`.
fn eventually(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    false
}

/// The shipped split files, the robot's with the base's record of what it executed, the world
/// free-running (a lockstep world would wait for commands; on a robot a dead link costs motion).
fn split_files(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let root = common::root();
    let robot = std::fs::read_to_string(root.join("config/split-robot.toml")).unwrap();
    let with_record = robot.replace(
        r#""--settings", "{sim_settings}"]"#,
        r#""--settings", "{sim_settings}", "--executed-out", "{executed_out}"]"#,
    );
    assert_ne!(
        robot, with_record,
        "the sim's args changed: update this test"
    );
    // The link's restart a second after its death (shipped: 50 ms, and zenoh reconnects within
    // half a second, inside the base's command timeout): long enough to see the robot stand.
    let fast = "backoff = { initial_s = 0.05, factor = 2.0, max_s = 1.0 }";
    assert!(with_record.find(fast) < with_record.find("name = \"sim\""));
    let with_record = with_record.replacen(
        fast,
        "backoff = { initial_s = 1.0, factor = 2.0, max_s = 1.0 }",
        1,
    );
    let robot_file = dir.join("split-robot.toml");
    std::fs::write(&robot_file, with_record).unwrap();
    let perception_file = dir.join("split-perception.toml");
    std::fs::copy(root.join("config/split-perception.toml"), &perception_file).unwrap();
    let sim = std::fs::read_to_string(root.join("config/sim.toml")).unwrap();
    let free = sim.replace("lockstep = true", "lockstep = false");
    assert_ne!(sim, free);
    let sim_file = dir.join("sim-free-running.toml");
    std::fs::write(&sim_file, free).unwrap();
    (robot_file, perception_file, sim_file)
}

/// Both halves of the shipped split running on the demo's graph, the robot's half from
/// `robot_file` (see [`split_files`]); the base's record goes to `executed`.
fn start_split(
    graph: &Path,
    robot_file: &Path,
    perception_file: &Path,
    sim_file: &Path,
    executed: &Path,
) -> (Proc, Proc, String) {
    let pipeline = common::unique_pipeline("split");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let set = |c: &mut std::process::Command, kv: String| {
        c.args(["--set", &kv]);
    };
    let mut perception = pixelnav();
    perception.args(["up", "--config"]).arg(perception_file);
    set(&mut perception, format!("pipeline={pipeline}"));
    set(&mut perception, format!("robot={endpoint}"));
    set(&mut perception, format!("graph={}", graph.display()));
    let perception = Proc::spawn(perception);
    let mut robot = pixelnav();
    robot.args(["up", "--config"]).arg(robot_file);
    set(&mut robot, format!("pipeline={pipeline}"));
    set(&mut robot, format!("listen={endpoint}"));
    set(&mut robot, format!("sim_settings={}", sim_file.display()));
    set(&mut robot, format!("executed_out={}", executed.display()));
    (Proc::spawn(robot), perception, pipeline)
}

/// `pixelnav ARGS` run as a tool on the robot's host (its domain); its stdout.
fn on_the_robot(args: &[&str]) -> String {
    let out = pixelnav()
        .env("PIXELNAV_DOMAIN", "robot")
        .args(args)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "pixelnav {args:?}: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// Stops both halves with SIGINT and checks that each supervisor ended cleanly.
fn stop_split(robot: &mut Proc, perception: &mut Proc) {
    robot.signal(libc::SIGINT);
    perception.signal(libc::SIGINT);
    assert!(
        robot.finish(Duration::from_secs(30)).1.success(),
        "{:?}",
        robot.seen
    );
    assert!(
        perception.finish(Duration::from_secs(30)).1.success(),
        "{:?}",
        perception.seen
    );
}

fn killing_the_robots_link_stops_the_robot_in_time_and_the_restarted_link_resumes_it(graph: &Path) {
    let dir = std::env::temp_dir().join(format!("pixelnav-link-kill-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (robot_file, perception_file, sim_file) = split_files(&dir);
    let executed = dir.join("executed.csv");
    let (mut robot, mut perception, pipeline) =
        start_split(graph, &robot_file, &perception_file, &sim_file, &executed);

    // Driving on the perception host's masks and subgoal pixels, which only the link brings.
    assert!(
        eventually(Duration::from_secs(180), || {
            steps(&executed).iter().filter(|s| s.moving()).count() >= 30
        }),
        "the robot never drove over the link; robot: {:?}, perception: {:?}",
        robot.seen,
        perception.seen
    );
    // The robot's tools see the perception host through the links' host reports: its services in
    // `status`, the hops both ways in `latency`.
    let status = on_the_robot(&["status", "--pipeline", &pipeline]);
    let peer = status.split("peer host").nth(1).unwrap_or_default();
    assert!(
        peer.contains("(domain perception)") && peer.contains("traversability"),
        "{status}"
    );
    let latency = on_the_robot(&["latency", "--pipeline", &pipeline, "--duration-s", "2"]);
    let hops = latency.split("link hops").nth(1).unwrap_or_default();
    for topic in ["frame", "mask", "subgoal_pixel"] {
        assert!(
            hops.lines()
                .any(|l| l.trim_start().starts_with(topic) && l.contains("->")),
            "{topic}: {latency}"
        );
    }
    assert!(hops.contains("clock offset"), "{latency}");
    eprintln!("{status}{latency}");

    let before = link_pids(&robot_file);
    assert_eq!(before.len(), 1, "{before:?}");
    let killed_ns = monotonic_ns();
    // SAFETY: a signal to a process this test started (through its supervisor).
    unsafe { libc::kill(before[0], libc::SIGKILL) };

    // The supervisor starts another link, and the robot drives again on fresh commands.
    assert!(
        eventually(Duration::from_secs(60), || {
            let now = link_pids(&robot_file);
            now.len() == 1 && now != before
        }),
        "the supervisor did not restart the link"
    );
    assert!(
        eventually(Duration::from_secs(60), || {
            steps(&executed)
                .iter()
                .any(|s| s.moving() && s.issued_ns > killed_ns + 200_000_000)
        }),
        "the robot did not drive again after the link came back"
    );
    stop_split(&mut robot, &mut perception);

    let steps = steps(&executed);
    // The base never moved on a command past its deadline ...
    for s in &steps {
        assert!(
            !s.moving() || s.executed_ns <= s.valid_until_ns,
            "moved on a stale command: {s:?}"
        );
    }
    // ... so, with no fresh command while the link was down, it stood still from its command
    // timeout (three control periods of config/robot.toml) after the kill until the first
    // command issued after the link came back.
    let stop_by = killed_ns + 300_000_000;
    let fresh = steps
        .iter()
        .find(|s| s.moving() && s.issued_ns > killed_ns + 200_000_000)
        .expect("no fresh command after the kill")
        .executed_ns;
    let down: Vec<&Step> = (steps.iter())
        .filter(|s| s.executed_ns >= stop_by && s.executed_ns < fresh)
        .collect();
    assert!(
        !down.is_empty(),
        "the link came back within the command timeout ({} ms after the kill): this run shows nothing about stopping",
        (fresh - killed_ns) / 1_000_000
    );
    assert!(
        down.iter().all(|s| !s.moving()),
        "moved while the link was down: {down:?}"
    );
    eprintln!(
        "link killed: the robot stood still {} steps; fresh commands {} ms after the kill",
        down.len(),
        (fresh - killed_ns) / 1_000_000
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The robot's link holds everything from the perception host 800 ms (`[link] inject_delay_ms`),
/// longer than the controller's `max_input_age_ms` of the shipped robot file (500 ms): masks and
/// subgoal pixels keep arriving, every one too old, and the robot stands still on stop commands.
fn a_link_slower_than_the_input_age_stops_the_robot(graph: &Path) {
    let dir = std::env::temp_dir().join(format!("pixelnav-link-delay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (robot_file, perception_file, sim_file) = split_files(&dir);
    let text = std::fs::read_to_string(&robot_file).unwrap();
    assert!(text.contains(r#"max_input_age_ms = "500""#), "{text}");
    let listen = r#"listen = ["{listen}"]"#;
    assert!(
        text.contains(listen),
        "the robot's [link] changed: update this test"
    );
    let report = dir.join("link-robot.json");
    let link_args = r#""--set", "listen={listen}"]"#;
    assert!(
        text.contains(link_args),
        "the robot's link args changed: update this test"
    );
    let slow = text
        .replacen(listen, &format!("{listen}\ninject_delay_ms = 800"), 1)
        .replacen(
            link_args,
            &format!(
                r#""--set", "listen={{listen}}", "--report-out", "{}"]"#,
                report.display()
            ),
            1,
        );
    std::fs::write(&robot_file, slow).unwrap();
    let executed = dir.join("executed.csv");
    let (mut robot, mut perception, _) =
        start_split(graph, &robot_file, &perception_file, &sim_file, &executed);

    // The controller answers every late mask with a stop: commands keep coming, none moves.
    let answered = eventually(Duration::from_secs(180), || {
        steps(&executed).iter().filter(|s| s.issued_ns > 0).count() >= 40
    });
    stop_split(&mut robot, &mut perception);
    assert!(answered, "no commands came while the link was slow");
    let steps = steps(&executed);
    let moving: Vec<&Step> = steps.iter().filter(|s| s.moving()).collect();
    assert!(moving.is_empty(), "moved on late inputs: {moving:?}");
    // Masks did cross, each held the injected 800 ms.
    let link = pixelnav_link::LinkReport::load(&report).unwrap();
    let masks = link.topic("in", "mask").unwrap();
    let hop_ms = masks.hop_min_us.unwrap() / 1e3;
    assert!(masks.samples >= 20, "{masks:?}");
    assert!(hop_ms >= 800.0, "masks crossed in {hop_ms} ms: {masks:?}");
    eprintln!(
        "link delayed 800 ms: {} masks crossed (fastest {hop_ms:.0} ms), {} steps on commands, none moving",
        masks.samples,
        steps.iter().filter(|s| s.issued_ns > 0).count()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
