//! Helpers for tests that run the real `pixelnav` binary as separate processes.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

/// `pixelnav`, run from the repository's top folder as a user runs it (the default paths of its
/// flags, such as `config/robot.toml`, are relative to it).
pub fn pixelnav() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pixelnav"));
    c.env("RUST_BACKTRACE", "1").current_dir(root());
    c
}

/// The repository's top folder (these tests belong to the package in services/pixelnav).
pub fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("the repository's top folder")
}

/// A path in this repository.
pub fn repo(p: &str) -> std::path::PathBuf {
    root().join(p)
}

/// The features stage as shipped: `[features]` of config/method.toml with the shipped model.
pub fn shipped_extractor() -> pixelnav_features::Extractor {
    pixelnav_inference::runtime::ensure(None).expect("ONNX Runtime");
    let method = repo("config/method.toml");
    let cfg: pixelnav_features::FeaturesConfig =
        pixelnav_config::load_section(&method, "features").expect("[features]");
    pixelnav_features::Extractor::new(pixelnav_features::FeaturesConfig {
        model: repo("models/aliked-n16-240x320.onnx"),
        ..cfg
    })
    .expect("the shipped features model loads")
}

/// Runs `pixelnav ARGS` to its end; panics with its stderr unless it exited 0.
pub fn run_ok(args: &[&str]) -> std::process::Output {
    let out = pixelnav().args(args).output().expect("run pixelnav");
    assert!(
        out.status.success(),
        "pixelnav {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `pixelnav ARGS`, which must fail; returns what it said on stderr.
pub fn run_err(args: &[&str]) -> String {
    run_failing(args).1
}

/// Runs `pixelnav ARGS`, which must fail; returns its exit code and what it said on stderr.
pub fn run_failing(args: &[&str]) -> (Option<i32>, String) {
    let out = pixelnav().args(args).output().expect("run pixelnav");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "pixelnav {args:?} succeeded: {err}");
    (out.status.code(), err)
}

/// A fresh scratch folder for one test (under the system's temp folder).
pub fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create a scratch folder");
    dir
}

/// Starts `pixelnav service recorder --pipeline NAME --out SESSION` (stderr to `stderr`, with
/// `env` added) and waits until it has written its first manifest.
pub fn start_recorder(
    name: &str,
    session: &std::path::Path,
    env: &[(&str, &str)],
    stderr: std::process::Stdio,
) -> std::process::Child {
    start_recorder_with(name, session, &[], env, stderr)
}

/// [`start_recorder`] with more of the recorder's flags.
pub fn start_recorder_with(
    name: &str,
    session: &std::path::Path,
    args: &[&str],
    env: &[(&str, &str)],
    stderr: std::process::Stdio,
) -> std::process::Child {
    let child = pixelnav()
        .args(["service", "recorder", "--pipeline", name, "--out"])
        .arg(session)
        .args(args)
        .envs(env.iter().copied())
        .stdout(std::process::Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("start the recorder");
    let deadline = Instant::now() + Duration::from_secs(20);
    while !session.join("session.json").is_file() {
        assert!(Instant::now() < deadline, "the recorder did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    child
}

/// A unique pipeline name per test and process, so tests running in parallel never cross.
pub fn unique_pipeline(tag: &str) -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "t{}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst),
        tag
    )
}

/// A child process whose stdout lines arrive on a channel; killed when dropped.
pub struct Proc {
    pub child: Child,
    lines: Receiver<String>,
    pub seen: Vec<String>,
}

impl Proc {
    pub fn spawn(mut cmd: Command) -> Proc {
        cmd.stdout(Stdio::piped()).stderr(Stdio::inherit());
        let mut child = cmd.spawn().expect("spawn pixelnav");
        let out = child.stdout.take().expect("piped stdout");
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Proc {
            child,
            lines: rx,
            seen: Vec::new(),
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// The next stdout line, or None on timeout or end of output.
    pub fn next_line(&mut self, timeout: Duration) -> Option<String> {
        match self.lines.recv_timeout(timeout) {
            Ok(l) => {
                self.seen.push(l.clone());
                Some(l)
            }
            Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => None,
        }
    }

    /// Reads lines until one satisfies `pred`; panics with what was seen after `timeout`.
    pub fn wait_for(&mut self, timeout: Duration, pred: impl Fn(&str) -> bool) -> String {
        let deadline = Instant::now() + timeout;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.next_line(left) {
                Some(l) if pred(&l) => return l,
                Some(_) => {}
                None => break,
            }
        }
        panic!(
            "no matching line within {timeout:?}; last lines: {:?}",
            self.seen.iter().rev().take(10).collect::<Vec<_>>()
        );
    }

    /// The last stdout line before the process exits (its JSON summary), and the exit status.
    pub fn finish(&mut self, timeout: Duration) -> (Option<String>, std::process::ExitStatus) {
        let deadline = Instant::now() + timeout;
        let mut last = None;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.next_line(left) {
                Some(l) => last = Some(l),
                None => break,
            }
        }
        let status = loop {
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                break s;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("process did not exit within {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        (last, status)
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: sending a signal to our own child.
        unsafe {
            libc::kill(self.pid(), sig);
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

pub fn json(line: &str) -> serde_json::Value {
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"))
}

/// What a Python checker says of `file`, as JSON: `setup` (a script under scripts/) makes the
/// virtual environment `venv`, whose python runs `script FILE`.
pub fn python_check(
    setup: &str,
    venv: &str,
    script: &str,
    file: &std::path::Path,
) -> serde_json::Value {
    let status = Command::new("bash")
        .arg(root().join(setup))
        .status()
        .unwrap();
    assert!(status.success(), "{setup} failed");
    let out = Command::new(root().join(venv).join("bin/python"))
        .arg(root().join(script))
        .arg(file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `topic -> count` from the services' last words in a supervisor log
/// (`[sim] sim: sent frame 613, odometry 613`).
pub fn sent_counts(log: &str) -> std::collections::BTreeMap<String, u64> {
    let mut sent = std::collections::BTreeMap::new();
    for line in log.lines() {
        let Some((_, counts)) = line.split_once(": sent ") else {
            continue;
        };
        for c in counts.split(", ") {
            let (topic, n) = c.rsplit_once(' ').unwrap();
            *sent.entry(topic.to_string()).or_insert(0) += n.parse::<u64>().unwrap();
        }
    }
    sent
}

/// Runs `pixelnav demo --record` (with `extra` flags) in a fresh scratch folder `name`; returns
/// the folder, the recorded session and what the publishers said they sent.
pub fn recorded_demo(
    name: &str,
    extra: &[&str],
) -> (
    std::path::PathBuf,
    std::path::PathBuf,
    std::collections::BTreeMap<String, u64>,
) {
    let dir = scratch(name);
    let (out, rec) = (dir.join("demo"), dir.join("rec"));
    let status = pixelnav()
        .args(["demo", "--quiet", "--out"])
        .arg(&out)
        .arg("--record")
        .arg(&rec)
        .args(extra)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "demo: {status}");
    let log = std::fs::read_to_string(out.join("run/supervisor.log")).unwrap();
    (dir, rec.join("0000"), sent_counts(&log))
}
