//! The supervisor with real processes and real signals: restarts after SIGKILL, permanent failure
//! and safe-stop, the base watchdog under a stalled controller, hung-service detection, a
//! make-before-break swap while frames stream, the supervisor's own death (kill -9) and what the
//! next `up` cleans, two pipelines side by side, and systemd's watchdog on a hung supervisor.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use common::{Proc, json, pixelnav, run_failing, run_ok, scratch, unique_pipeline};

/// The tests in this file share the two cores; one pipeline at a time keeps timing honest.
static SERIAL: Mutex<()> = Mutex::new(());

fn repo(p: &str) -> String {
    common::root().join(p).display().to_string()
}

struct Pipeline {
    name: String,
    dir: PathBuf,
    supervisor: Proc,
}

/// A straight taught trajectory (TUM, camera convention) for the blind controller: 8 m ahead.
fn straight_path(dir: &Path) -> String {
    let mut s = String::new();
    for i in 0..=80 {
        s += &format!("{:.1} 0 0 {:.2} 0 0 0 1\n", i as f64 * 0.1, i as f64 * 0.1);
    }
    let p = dir.join("straight.tum");
    std::fs::write(&p, s).unwrap();
    p.display().to_string()
}

fn start(tag: &str, extra_services: &str, liveness_s: f64) -> Pipeline {
    let (name, dir) = pipeline_and_folder(tag);
    let cfg = write_pipeline(&name, &dir, extra_services, liveness_s, true);
    up(name, dir, &cfg)
}

/// The simulator's command line: the world, in real time, on the pipeline `name`.
fn sim_args(name: &str, dir: &Path) -> Vec<String> {
    let settings = dir.join("sim.toml");
    std::fs::write(
        &settings,
        "[sim]\nlockstep = false\ntruth_as_mask = false\n[sim.appearance]\nbrightness = 1.0\n",
    )
    .unwrap();
    [
        "service",
        "sim",
        "--pipeline",
        name,
        "--world",
        &repo("config/worlds/space1.toml"),
        "--robot",
        &repo("config/robot.toml"),
        "--settings",
        &settings.display().to_string(),
    ]
    .map(String::from)
    .to_vec()
}

/// traversability and the blind controller, and the simulator with them if `with_sim` (else the
/// test runs the world itself, so that it outlives the supervisor).
fn write_pipeline(
    name: &str,
    dir: &Path,
    extra_services: &str,
    liveness_s: f64,
    with_sim: bool,
) -> PathBuf {
    let exe = env!("CARGO_BIN_EXE_pixelnav");
    let path = straight_path(dir);
    let robot = repo("config/robot.toml");
    let method = repo("config/method.toml");
    let quoted = |args: Vec<String>| {
        args.iter()
            .map(|a| format!("{a:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let sim = if with_sim {
        format!(
            r#"[[service]]
name = "sim"
stage = "camera"
command = "{exe}"
args = [{args}]
backoff = {{ initial_s = 0.05, factor = 2.0, max_s = 1.0 }}
liveness_timeout_s = {liveness_s}
"#,
            args = quoted(sim_args(name, dir))
        )
    } else {
        String::new()
    };
    let toml = format!(
        r#"pipeline = "{name}"
{sim}[[service]]
name = "traversability"
command = "{exe}"
args = ["service", "traversability", "--pipeline", "{name}", "--method", "{method}"]
backoff = {{ initial_s = 0.05, factor = 2.0, max_s = 1.0 }}
liveness_timeout_s = {liveness_s}
[[service]]
name = "controller"
command = "{exe}"
args = ["service", "teach-repeat", "--pipeline", "{name}", "--path", "{path}", "--robot", "{robot}"]
backoff = {{ initial_s = 0.05, factor = 2.0, max_s = 1.0 }}
liveness_timeout_s = {liveness_s}
{extra_services}
"#,
    );
    let cfg = dir.join("pipeline.toml");
    std::fs::write(&cfg, toml).unwrap();
    cfg
}

/// A service that never says READY and ignores SIGTERM and SIGHUP: a process stuck where no
/// signal handler runs, which only SIGKILL ends.
const STUCK: &str = r#"
[[service]]
name = "stuck"
command = "sh"
args = ["-c", "trap '' TERM HUP; while :; do sleep 0.1; done"]
ready_timeout_s = 3600
liveness_timeout_s = 0
critical = false
"#;

/// `pixelnav up --config CFG`, returned once every service runs (the stuck one: once started).
fn up(name: String, dir: PathBuf, cfg: &Path) -> Pipeline {
    let mut c = pixelnav();
    c.args(["up", "--config"]).arg(cfg);
    let supervisor = Proc::spawn(c);
    let p = Pipeline {
        name,
        dir,
        supervisor,
    };
    // Running when every service is running.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(s) = p.status()
            && s["services"]
                .as_array()
                .unwrap()
                .iter()
                .all(|x| x["state"] == "running" || (x["name"] == "stuck" && x["pid"].is_i64()))
        {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "pipeline {} did not come up",
            p.name
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    p
}

impl Pipeline {
    fn status(&self) -> Option<serde_json::Value> {
        let out = pixelnav()
            .args(["status", "--json", "--pipeline", &self.name])
            .output()
            .ok()?;
        out.status
            .success()
            .then(|| json(String::from_utf8_lossy(&out.stdout).trim()))
    }

    /// The service's pid, `None` while it is between runs (backoff).
    fn pid(&self, service: &str) -> Option<i32> {
        let s = self.status()?;
        s["services"]
            .as_array()?
            .iter()
            .find(|x| x["name"] == service)?["pid"]
            .as_i64()
            .map(|pid| pid as i32)
    }

    /// Waits until the service is running and returns its pid.
    fn running_pid(&self, service: &str) -> i32 {
        let deadline = Instant::now() + Duration::from_secs(15);
        loop {
            if let Some(pid) = self.pid(service) {
                return pid;
            }
            assert!(Instant::now() < deadline, "{service} is not running");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn watch(&self, topic: &str, seconds: f64) -> Proc {
        let mut c = pixelnav();
        c.args([
            "bus",
            "watch",
            "--pipeline",
            &self.name,
            "--topic",
            topic,
            "--duration-s",
            &seconds.to_string(),
        ]);
        let mut w = Proc::spawn(c);
        w.wait_for(Duration::from_secs(20), |l| l == "ready");
        w
    }

    /// `pixelnav down`, then: nothing of the pipeline is left in shared memory.
    fn down(mut self) {
        run_ok(&["down", "--pipeline", &self.name]);
        let (_, status) = self.supervisor.finish(Duration::from_secs(30));
        assert!(status.success(), "the supervisor exits 0 after down");
        let left = run_ok(&["bus", "services", "--pipeline", &self.name]);
        let left = String::from_utf8_lossy(&left.stdout);
        assert!(left.trim().is_empty(), "stale services after down: {left}");
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Ends a watcher cleanly (SIGTERM), so that it releases its ports before the pipeline is checked.
fn stop(mut w: Proc) {
    w.signal(libc::SIGTERM);
    let _ = w.finish(Duration::from_secs(10));
}

fn signal(pid: i32, sig: i32) {
    // SAFETY: a signal to a process of this test.
    unsafe {
        libc::kill(pid, sig);
    }
}

/// (frame id, receive ns, publisher pid) of a `bus watch` line.
fn parse(line: &str) -> Option<(u64, u64, i32)> {
    let f: Vec<&str> = line.split_whitespace().collect();
    Some((
        f.get(1)?.parse().ok()?,
        f.get(2)?.parse().ok()?,
        f.get(3)?.parse().ok()?,
    ))
}

fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A unique pipeline name and a fresh folder for its files.
fn pipeline_and_folder(tag: &str) -> (String, PathBuf) {
    let name = unique_pipeline(tag);
    let dir = scratch(&format!("pixelnav-sup-{name}"));
    (name, dir)
}

#[test]
fn sigkill_of_any_service_restarts_it_and_consumers_resume() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let p = start("kill", "", 5.0);
    for (service, topic) in [
        ("traversability", "mask"),
        ("controller", "command"),
        ("sim", "mask"),
    ] {
        let mut w = p.watch(topic, 20.0);
        let old = p.running_pid(service);
        w.wait_for(Duration::from_secs(10), |l| l.starts_with(topic));
        let killed = now_ns();
        signal(old, libc::SIGKILL);
        // The first message after the kill that a (new) process made.
        let line = w.wait_for(Duration::from_secs(10), |l| {
            parse(l).is_some_and(|(_, t, pid)| t > killed && (service == "sim" || pid != old))
        });
        let (_, t, _) = parse(&line).unwrap();
        let gap = (t - killed) as f64 / 1e9;
        println!("{service}: SIGKILL -> {topic} published again after {gap:.3} s");
        assert!(gap < 1.0, "{service} took {gap:.3} s to publish again");
        assert_ne!(p.running_pid(service), old, "a new process");
        stop(w);
    }
    let s = p.status().unwrap();
    assert!(
        s["services"]
            .as_array()
            .unwrap()
            .iter()
            .all(|x| x["restarts"].as_u64().unwrap() >= 1),
        "{s}"
    );
    p.down();
}

#[test]
fn a_service_that_crashes_at_start_backs_off_fails_for_good_and_safe_stops() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (name, dir) = pipeline_and_folder("crash");
    let exe = env!("CARGO_BIN_EXE_pixelnav");
    let cfg = dir.join("pipeline.toml");
    std::fs::write(
        &cfg,
        format!(
            r#"pipeline = "{name}"
[[service]]
name = "controller"
command = "{exe}"
args = ["service", "controller", "--pipeline", "{name}", "--robot", "/nonexistent/robot.toml"]
backoff = {{ initial_s = 0.05, factor = 2.0, max_s = 0.5 }}
intensity = {{ restarts = 3, window_s = 30 }}
"#
        ),
    )
    .unwrap();
    let (code, err) = run_failing(&["up", "--config", &cfg.display().to_string()]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.matches("-> backoff").count() >= 3, "backed off: {err}");
    assert!(
        err.contains("SAFE-STOP") && err.contains("critical service 'controller' failed"),
        "{err}"
    );
    assert!(err.contains("more than 3 restarts in 30 s"), "{err}");
    assert!(
        err.contains("/nonexistent/robot.toml"),
        "the last stderr lines name the cause: {err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_stalled_controller_is_stopped_by_the_base_watchdog_then_restarted_as_hung() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let p = start("stall", "", 1.5);
    let mut truth = p.watch("sim_truth", 30.0);
    truth.wait_for(Duration::from_secs(15), driving);
    let controller = p.running_pid("controller");
    let stopped = now_ns();
    signal(controller, libc::SIGSTOP);
    let line = truth.wait_for(Duration::from_secs(5), |l| l.contains("watchdog=true"));
    let (_, t, _) = parse(&line).unwrap();
    let delay = (t - stopped) as f64 / 1e9;
    println!("controller stalled: the base commanded zero velocity after {delay:.3} s");
    assert!(delay < 1.0, "watchdog after {delay:.3} s");
    // The supervisor sees no heartbeat and replaces the hung controller.
    let deadline = Instant::now() + Duration::from_secs(15);
    while p.pid("controller").is_none_or(|pid| pid == controller) {
        assert!(
            Instant::now() < deadline,
            "the hung controller was not restarted"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    signal(controller, libc::SIGCONT);
    truth.wait_for(Duration::from_secs(15), |l| l.contains("watchdog=false"));
    stop(truth);
    p.down();
}

#[test]
fn swapping_traversability_while_frames_stream_misses_at_most_one_mask() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let p = start("swap", "", 5.0);
    let mut masks = p.watch("mask", 30.0);
    masks.wait_for(Duration::from_secs(10), |l| l.starts_with("mask"));
    let old = p.running_pid("traversability");
    let exe = env!("CARGO_BIN_EXE_pixelnav");
    let method = repo("config/method.toml");
    run_ok(&[
        "swap",
        "traversability",
        "--pipeline",
        &p.name,
        "--",
        exe,
        "service",
        "traversability",
        "--pipeline",
        &p.name,
        "--method",
        &method,
        "--name",
        "traversability-2",
    ]);
    let new = p.running_pid("traversability");
    assert_ne!(new, old);
    // Two more seconds of masks from the new publisher, then count the frames nobody covered.
    let until = now_ns() + 2_000_000_000;
    while now_ns() < until {
        masks.next_line(Duration::from_millis(200));
    }
    let frames: Vec<(u64, i32)> = masks
        .seen
        .iter()
        .filter_map(|l| parse(l))
        .map(|(f, _, pid)| (f, pid))
        .collect();
    let first_new = frames
        .iter()
        .position(|(_, pid)| *pid == new)
        .expect("masks from the replacement");
    let window: std::collections::BTreeSet<u64> = frames.iter().map(|(f, _)| *f).collect();
    let (lo, hi) = (
        frames[first_new.saturating_sub(20)].0,
        frames.last().unwrap().0,
    );
    let missed = (lo..=hi).filter(|f| !window.contains(f)).count();
    println!("swap of traversability: {missed} mask(s) missed at the consumer around the swap");
    assert!(missed <= 1, "{missed} masks missed");
    stop(masks);
    p.down();
}

/// Under systemd (Type=notify, WatchdogSec=): READY=1 once every service runs, WATCHDOG=1 pings
/// at half the watchdog period, STOPPING=1 on the way down. systemd is played by a datagram socket.
#[test]
fn the_supervisor_speaks_the_systemd_notify_protocol() {
    use std::os::unix::net::UnixDatagram;
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (name, dir) = pipeline_and_folder("notify");
    let sock = dir.join("notify.sock");
    let systemd = UnixDatagram::bind(&sock).unwrap();
    systemd
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let exe = env!("CARGO_BIN_EXE_pixelnav");
    let cfg = dir.join("pipeline.toml");
    std::fs::write(
        &cfg,
        format!(
            "pipeline = \"{name}\"\n[[service]]\nname = \"monitor\"\ncommand = \"{exe}\"\n\
             args = [\"service\", \"monitor\", \"--pipeline\", \"{name}\"]\n"
        ),
    )
    .unwrap();
    let mut c = pixelnav();
    c.args(["up", "--config"])
        .arg(&cfg)
        .env("NOTIFY_SOCKET", &sock)
        .env("WATCHDOG_USEC", "200000");
    let mut supervisor = Proc::spawn(c);
    let recv = || {
        let mut buf = [0u8; 512];
        let n = systemd.recv(&mut buf).expect("a notification");
        String::from_utf8_lossy(&buf[..n]).into_owned()
    };
    let mut seen = Vec::new();
    while !seen.iter().any(|m: &String| m.starts_with("READY=1")) {
        seen.push(recv());
    }
    assert!(
        seen.last().unwrap().contains("STATUS=1 services running"),
        "{seen:?}"
    );
    let pings = (0..3).map(|_| recv()).filter(|m| m == "WATCHDOG=1").count();
    assert_eq!(pings, 3, "watchdog pings keep coming");
    // A hung supervisor stops pinging: systemd restarts it after WatchdogSec (0.2 s here).
    supervisor.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(50));
    systemd.set_nonblocking(true).unwrap();
    while systemd.recv(&mut [0u8; 512]).is_ok() {}
    std::thread::sleep(Duration::from_millis(1000));
    assert!(
        systemd.recv(&mut [0u8; 512]).is_err(),
        "no ping in 5 watchdog periods while hung"
    );
    systemd.set_nonblocking(false).unwrap();
    supervisor.signal(libc::SIGCONT);
    assert_eq!(recv(), "WATCHDOG=1", "pings again once it runs");
    run_ok(&["down", "--pipeline", &name]);
    while !recv().starts_with("STOPPING=1") {}
    let (_, status) = supervisor.finish(Duration::from_secs(30));
    assert!(status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The process's state letter (R, S, T, Z, ...), None when it is gone.
fn state(pid: i32) -> Option<char> {
    pixelnav_supervisor::leftovers::ProcStat::read(pid).map(|s| s.state)
}

/// The process exists and is not a zombie (a dead child of a dead parent may wait to be reaped).
fn alive(pid: i32) -> bool {
    !matches!(state(pid), Some('Z') | Some('X') | None)
}

fn wait_until(what: &str, seconds: u64, cond: impl Fn() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(seconds);
    while !cond() {
        assert!(Instant::now() < deadline, "{what} within {seconds} s");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Every message the watcher saw came from one of `pids`.
fn published_by(w: &Proc, pids: &[i32]) -> bool {
    w.seen
        .iter()
        .filter_map(|l| parse(l))
        .all(|(_, _, pid)| pids.contains(&pid))
}

/// A `bus watch sim_truth` line of a robot driving faster than 0.1 m/s.
fn driving(line: &str) -> bool {
    line.split_whitespace().any(|f| {
        f.strip_prefix("v=")
            .and_then(|v| v.parse::<f64>().ok())
            .is_some_and(|v| v > 0.1)
    })
}

/// kill -9 of the supervisor while the robot drives: its services get their parent-death signal
/// and end, a stopped (SIGSTOP) one too (the kernel sends SIGHUP and SIGCONT to an orphaned
/// process group with a stopped member), the robot stops on its command deadline; what is left
/// (a process stuck past every signal handler, the dead ones' shared memory) the next `up`
/// removes before it starts.
#[test]
fn a_killed_supervisor_stops_its_services_and_the_robot_and_the_next_up_cleans_up() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (name, dir) = pipeline_and_folder("orphan");
    let cfg = write_pipeline(&name, &dir, STUCK, 5.0, false);
    let executed = dir.join("executed.csv");
    // The world outlives the supervisor, as a robot's motors do.
    let mut sim = pixelnav();
    sim.args(sim_args(&name, &dir))
        .arg("--executed-out")
        .arg(&executed);
    let mut world = Proc::spawn(sim);
    let first = up(name.clone(), dir.clone(), &cfg);
    let mut truth = first.watch("sim_truth", 90.0);
    truth.wait_for(Duration::from_secs(20), driving);
    let controller = first.running_pid("controller");
    let stuck = first.running_pid("stuck");
    let stopped = first.running_pid("traversability");
    signal(stopped, libc::SIGSTOP);
    wait_until("the SIGSTOP takes effect", 5, || {
        state(stopped) == Some('T')
    });
    let killed = now_ns();
    first.supervisor.signal(libc::SIGKILL);

    let line = truth.wait_for(Duration::from_secs(5), |l| l.contains("watchdog=true"));
    let (_, t, _) = parse(&line).unwrap();
    let delay = (t - killed) as f64 / 1e9;
    println!("supervisor killed: the base stopped on its command deadline after {delay:.3} s");
    assert!(delay < 1.0, "the robot stopped {delay:.3} s after the kill");
    wait_until("the controller ends on its parent-death signal", 5, || {
        !alive(controller)
    });
    wait_until("the stopped service ends as an orphan", 5, || {
        !alive(stopped)
    });
    std::thread::sleep(Duration::from_millis(500));
    assert!(alive(stuck), "a process past every handler is left");
    let left = run_ok(&["bus", "services", "--pipeline", &name]);
    assert!(
        !String::from_utf8_lossy(&left.stdout).trim().is_empty(),
        "the dead leave shared memory"
    );
    let record = pixelnav_supervisor::leftovers::record_path(&name);
    assert!(record.is_file(), "{} kept", record.display());
    drop(first);

    let second = up(name.clone(), dir.clone(), &cfg);
    assert!(!alive(stuck), "the next up killed the leftover");
    assert_ne!(second.running_pid("stuck"), stuck);
    truth.wait_for(Duration::from_secs(20), |l| {
        l.contains("watchdog=false") && driving(l)
    });
    stop(truth);
    world.signal(libc::SIGTERM);
    let _ = world.finish(Duration::from_secs(10));
    let record = pixelnav_sim::executed::summarize(&executed, 0.1).unwrap();
    println!("executed commands: {record:?}");
    assert!(record.watchdog_steps > 0, "{record:?}");
    assert_eq!(
        record.stale_moving_s, 0.0,
        "never a step on a stale command"
    );
    second.down();
}

/// Two pipelines on one machine: each sees only its own services and messages, and a kill -9
/// of one's supervisor (all of it going down) leaves the other running undisturbed.
#[test]
fn two_pipelines_side_by_side_do_not_see_or_disturb_each_other() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let a = start("side-a", "", 5.0);
    let b = start("side-b", "", 5.0);
    let pids = |p: &Pipeline| -> Vec<i32> {
        ["sim", "traversability", "controller"]
            .iter()
            .map(|s| p.running_pid(s))
            .collect()
    };
    let (pids_a, pids_b) = (pids(&a), pids(&b));
    let services = |p: &Pipeline| {
        String::from_utf8_lossy(&run_ok(&["bus", "services", "--pipeline", &p.name]).stdout)
            .into_owned()
    };
    let listed_b = services(&b);
    assert!(!listed_b.trim().is_empty());
    assert!(
        !listed_b.contains(&a.name),
        "b lists only its own services: {listed_b}"
    );
    let mut masks_b = b.watch("mask", 60.0);
    masks_b.wait_for(Duration::from_secs(10), |l| l.starts_with("mask"));
    let mut masks_a = a.watch("mask", 60.0);
    for _ in 0..10 {
        masks_a.wait_for(Duration::from_secs(10), |l| l.starts_with("mask"));
    }
    assert!(
        published_by(&masks_a, &pids_a),
        "a's watcher saw only a's publishers"
    );
    stop(masks_a);

    let killed = now_ns();
    a.supervisor.signal(libc::SIGKILL);
    for pid in &pids_a {
        wait_until("a's services end with their supervisor", 10, || {
            !alive(*pid)
        });
    }
    // Three seconds of b after a's end, then a's shared memory removed under b's feet.
    let until = killed + 3_000_000_000;
    while now_ns() < until {
        masks_b.next_line(Duration::from_millis(200));
    }
    run_ok(&["bus", "cleanup"]);
    let after_cleanup = now_ns() + 1_000_000_000;
    while now_ns() < after_cleanup {
        masks_b.next_line(Duration::from_millis(200));
    }
    let after: Vec<(u64, u64)> = masks_b
        .seen
        .iter()
        .filter_map(|l| parse(l))
        .filter(|(_, t, _)| *t > killed)
        .map(|(f, t, _)| (f, t))
        .collect();
    println!(
        "b published {} masks in the 4 s after a's supervisor was killed",
        after.len()
    );
    assert!(
        after.len() >= 10,
        "b kept publishing: {} masks",
        after.len()
    );
    assert!(
        after.windows(2).all(|w| w[1].0 > w[0].0),
        "b's frames go on in order"
    );
    assert!(
        published_by(&masks_b, &pids_b),
        "b's watcher saw only b's publishers"
    );
    assert_eq!(pids(&b), pids_b, "b's services were not restarted");
    let s = b.status().unwrap();
    assert!(
        s["services"]
            .as_array()
            .unwrap()
            .iter()
            .all(|x| x["restarts"] == 0 && x["state"] == "running"),
        "{s}"
    );
    let listed_a = services(&a);
    assert!(
        listed_a.trim().is_empty(),
        "a's shared memory is gone: {listed_a}"
    );
    let _ = std::fs::remove_file(pixelnav_supervisor::leftovers::record_path(&a.name));
    let _ = std::fs::remove_dir_all(&a.dir);
    stop(masks_b);
    b.down();
}
