//! The supervisor with real processes and real signals: restarts after SIGKILL, permanent failure
//! and safe-stop, the base watchdog under a stalled controller, hung-service detection, and a
//! make-before-break swap while frames stream.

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
    let settings = dir.join("sim.toml");
    std::fs::write(
        &settings,
        "[sim]\nlockstep = false\ntruth_as_mask = false\n[sim.appearance]\nbrightness = 1.0\n",
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_pixelnav");
    let path = straight_path(&dir);
    let robot = repo("config/robot.toml");
    let method = repo("config/method.toml");
    let toml = format!(
        r#"pipeline = "{name}"
[[service]]
name = "sim"
stage = "camera"
command = "{exe}"
args = ["service", "sim", "--pipeline", "{name}", "--world", "{world}", "--robot", "{robot}", "--settings", "{settings}"]
backoff = {{ initial_s = 0.05, factor = 2.0, max_s = 1.0 }}
liveness_timeout_s = {liveness_s}
[[service]]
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
        world = repo("config/worlds/space1.toml"),
        settings = settings.display(),
    );
    let cfg = dir.join("pipeline.toml");
    std::fs::write(&cfg, toml).unwrap();
    let mut c = pixelnav();
    c.args(["up", "--config"]).arg(&cfg);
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
                .all(|x| x["state"] == "running")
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
    truth.wait_for(Duration::from_secs(15), |l| {
        l.split_whitespace().any(|f| {
            f.strip_prefix("v=")
                .and_then(|v| v.parse::<f64>().ok())
                .is_some_and(|v| v > 0.1)
        })
    });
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
    run_ok(&["down", "--pipeline", &name]);
    while !recv().starts_with("STOPPING=1") {}
    let (_, status) = supervisor.finish(Duration::from_secs(30));
    assert!(status.success());
    let _ = std::fs::remove_dir_all(&dir);
}
