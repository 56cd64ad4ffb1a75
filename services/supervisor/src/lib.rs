//! The supervisor: starts every service of config/pipeline.toml as its own process, watches them
//! (exits, READY heartbeats, liveness), restarts them by their policy, swaps a stage's service
//! make-before-break, and when a critical service fails for good, safe-stops the pipeline:
//! commands zero velocity, stops everything in reverse start order, exits non-zero naming the
//! service and its last stderr lines. What a killed predecessor left is removed first
//! ([`leftovers`]).

pub mod child;
pub mod config;
pub mod control;
pub mod leftovers;
pub mod notify;
pub mod state;

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::AsRawFd;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use pixelnav_bus::{Bus, EventLoop, Flow, Source};
use pixelnav_types::{Command, PipelineName, monotonic_ns, service_state, topics};

use crate::child::ChildProcess;
use crate::config::{OnExit, PipelineConfig, ServiceDef};
use crate::control::{Request, ServiceStatus, Status};
use crate::state::{Action, ExitInfo, Phase, ServiceState};

#[derive(clap::Args, Debug, Clone)]
pub struct SupervisorArgs {
    /// The pipeline description.
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Set a variable used in the file as {name} (repeatable): --set world=config/worlds/space2.toml
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
}

struct Managed {
    state: ServiceState,
    child: Option<ChildProcess>,
}

struct PendingSwap {
    index: usize,
    def: ServiceDef,
    child: ChildProcess,
    started: f64,
    ready: bool,
    conn: UnixStream,
}

/// How the supervisor ended.
enum Ending {
    /// Signal, `down`, or a stop-pipeline service finished: exit 0.
    Clean,
    /// A critical service failed for good: exit 1 with this message.
    SafeStop(String),
}

pub fn parse_vars(set: &[String]) -> Result<BTreeMap<String, String>> {
    set.iter()
        .map(|kv| {
            kv.split_once('=')
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .with_context(|| format!("--set {kv:?}: expected NAME=VALUE"))
        })
        .collect()
}

fn exit_info(status: i32) -> ExitInfo {
    if libc::WIFEXITED(status) {
        ExitInfo {
            code: Some(libc::WEXITSTATUS(status)),
            signal: None,
        }
    } else if libc::WIFSIGNALED(status) {
        ExitInfo {
            code: None,
            signal: Some(libc::WTERMSIG(status)),
        }
    } else {
        ExitInfo {
            code: None,
            signal: None,
        }
    }
}

/// The pipeline `args` describe: the file with its variables substituted.
pub fn load_config(args: &SupervisorArgs) -> Result<PipelineConfig> {
    Ok(PipelineConfig::load(&args.config, &parse_vars(&args.set)?)?)
}

/// Runs the supervisor until the pipeline ends; returns the process exit code.
pub fn run(args: SupervisorArgs) -> Result<i32> {
    let cfg = load_config(&args)?;
    run_config(&args.config, cfg)
}

/// Runs the pipeline `cfg`, read from `config`, until it ends; returns the process exit code.
pub fn run_config(config: &Path, cfg: PipelineConfig) -> Result<i32> {
    let pipeline = PipelineName::new(&cfg.pipeline)?;
    // Before anything names a file: the domain is part of the socket's and the bus's paths.
    if let Some(d) = &cfg.supervisor.domain {
        pixelnav_bus::set_domain(Some(d))
            .map_err(|e| anyhow!("{}: [supervisor] domain: {e}", config.display()))?;
    }
    pixelnav_bus::domain()?;
    // Held until the supervisor exits; the kernel drops the request with the file.
    let _wakeup_latency = cfg
        .supervisor
        .cpu_wakeup_latency_us
        .map(|us| {
            pixelnav_host_tuning::CpuWakeupLatency::hold(us).map_err(|e| {
                anyhow!(
                    "{}: [supervisor] cpu_wakeup_latency_us: {e}",
                    config.display()
                )
            })
        })
        .transpose()?;
    let sock = control::socket_path(&cfg.pipeline);
    if let Some(dir) = sock.parent() {
        std::fs::create_dir_all(dir)?;
    }
    if UnixStream::connect(&sock).is_ok() {
        bail!(
            "a supervisor already runs pipeline '{}' ({})",
            cfg.pipeline,
            sock.display()
        );
    }
    let _ = std::fs::remove_file(&sock);
    report_cleaned(&cfg.pipeline, &leftovers::clean(&cfg.pipeline));
    let mut record = leftovers::ProcessRecord::new(&cfg.pipeline);
    let bus = Bus::open(&pipeline, "supervisor")?;
    let heartbeats = bus.subscriber(&topics::HEARTBEAT)?;
    let commands = bus.publisher(&topics::COMMAND)?;

    let listener = UnixListener::bind(&sock).with_context(|| format!("bind {}", sock.display()))?;
    listener.set_nonblocking(true)?;

    let (sigchld_read, sigchld_write) = UnixStream::pair()?;
    sigchld_read.set_nonblocking(true)?;
    signal_hook_register_sigchld(sigchld_write)?;

    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let keep = cfg.supervisor.stderr_lines;
    let mut services: Vec<Managed> = cfg
        .services
        .iter()
        .map(|d| Managed {
            state: ServiceState::new(d.clone()),
            child: None,
        })
        .collect();
    let mut retiring: Vec<(String, ChildProcess, f64)> = Vec::new();
    let mut pending: Option<PendingSwap> = None;
    let mut ending: Option<Ending> = None;
    eprintln!(
        "supervisor: pipeline '{}' with {} services, control socket {}",
        cfg.pipeline,
        services.len(),
        sock.display()
    );

    let mut systemd = notify::Notifier::from_env();
    let sources: [&dyn Source; 1] = [&heartbeats];
    let exit = EventLoop::new()
        .tick(Duration::from_millis(50))
        .fd(sigchld_read.as_raw_fd())
        .fd(listener.as_raw_fd())
        .run(&sources, |_| -> Result<Flow> {
            let t = now();
            // Exits.
            loop {
                let mut status = 0;
                // SAFETY: waitpid on any child, non-blocking.
                let pid = unsafe { libc::waitpid(-1, &mut status, libc::WNOHANG) };
                if pid <= 0 {
                    break;
                }
                let info = exit_info(status);
                if let Some(i) = services.iter().position(|m| m.child.as_ref().is_some_and(|c| c.pid == pid)) {
                    let m = &mut services[i];
                    let child = m.child.take().expect("matched");
                    let action = m.state.exited(t, info);
                    eprintln!("supervisor: {} (pid {pid}) ended: {info} -> {}", m.state.def.name, m.state.phase.name());
                    if let Some(e) = handle(&mut services, i, action, Some(child.tail()), &commands) {
                        ending.get_or_insert(e);
                    }
                } else if let Some(p) = pending.take_if(|p| p.child.pid == pid) {
                    let msg = format!(
                        "the replacement exited ({info}) before publishing; '{}' keeps running. stderr: {}",
                        services[p.index].state.def.name,
                        p.child.tail().join(" | ")
                    );
                    eprintln!("supervisor: swap failed: {msg}");
                    answer(p.conn, &serde_json::json!({"ok": false, "error": msg}));
                } else {
                    retiring.retain(|(_, c, _)| c.pid != pid);
                }
            }
            // Heartbeats: readiness and liveness by pid.
            while let Some(hb) = heartbeats.receive()? {
                let hb = *hb.payload();
                if let Some(m) = services.iter_mut().find(|m| m.child.as_ref().is_some_and(|c| c.pid == hb.pid as i32)) {
                    m.state.heartbeat(t, hb.state == service_state::READY);
                }
                if let Some(p) = pending.as_mut().filter(|p| p.child.pid == hb.pid as i32) {
                    p.ready |= hb.state == service_state::READY && hb.published > 0;
                }
            }
            // A replacement that publishes takes over; the old one is stopped.
            if pending.as_ref().is_some_and(|p| p.ready) {
                let p = pending.take().expect("checked");
                let m = &mut services[p.index];
                let old = m.child.take();
                let old_pid = old.as_ref().map(|c| c.pid);
                if let Some(c) = old {
                    c.signal(libc::SIGTERM);
                    retiring.push((m.state.def.name.clone(), c, t));
                }
                let mut def = p.def;
                def.name = m.state.def.name.clone();
                m.state = ServiceState::new(def);
                m.state.spawned(p.started);
                m.state.heartbeat(t, true);
                m.child = Some(p.child);
                let new_pid = m.child.as_ref().map(|c| c.pid);
                eprintln!("supervisor: swapped {} (pid {old_pid:?} -> {new_pid:?}) after {:.2} s", m.state.def.name, t - p.started);
                answer(p.conn, &serde_json::json!({"ok": true, "old_pid": old_pid, "new_pid": new_pid, "ready_after_s": t - p.started}));
            } else if let Some(p) = pending.take_if(|p| t - p.started > p.def.ready_timeout_s) {
                p.child.signal(libc::SIGKILL);
                let msg = format!(
                    "the replacement did not publish within {} s; '{}' keeps running",
                    p.def.ready_timeout_s, services[p.index].state.def.name
                );
                eprintln!("supervisor: swap failed: {msg}");
                retiring.push(("swap".into(), p.child, t));
                answer(p.conn, &serde_json::json!({"ok": false, "error": msg}));
            }
            // Retiring processes that ignore SIGTERM.
            for (name, c, since) in &retiring {
                if t - since > cfg.supervisor.stop_timeout_s {
                    eprintln!("supervisor: {name} (pid {}) ignored SIGTERM, killing", c.pid);
                    c.signal(libc::SIGKILL);
                }
            }
            // Time-driven transitions.
            for i in 0..services.len() {
                let action = services[i].state.tick(t);
                if let Some(e) = handle(&mut services, i, action, None, &commands) {
                    ending.get_or_insert(e);
                }
            }
            // Control requests.
            while let Ok((conn, _)) = listener.accept() {
                let _ = conn.set_nonblocking(false);
                let _ = conn.set_read_timeout(Some(Duration::from_secs(2)));
                let mut line = String::new();
                if BufReader::new(&conn).read_line(&mut line).is_err() {
                    continue;
                }
                match serde_json::from_str::<Request>(&line) {
                    Ok(Request::Status) => {
                        let st = status(&cfg.pipeline, &services, t);
                        answer(conn, &serde_json::to_value(st)?);
                    }
                    Ok(Request::Down) => {
                        answer(conn, &serde_json::json!({"ok": true}));
                        ending.get_or_insert(Ending::Clean);
                    }
                    Ok(Request::Swap { stage, command, args }) => {
                        let Some(index) = services.iter().position(|m| m.state.def.stage() == stage) else {
                            let known: Vec<_> = services.iter().map(|m| m.state.def.stage().to_string()).collect();
                            answer(conn, &serde_json::json!({"ok": false, "error": format!("no stage '{stage}' (stages: {known:?})")}));
                            continue;
                        };
                        if pending.is_some() {
                            answer(conn, &serde_json::json!({"ok": false, "error": "another swap is in progress"}));
                            continue;
                        }
                        let mut def = services[index].state.def.clone();
                        def.command = command;
                        def.args = args;
                        let label = format!("{}*", def.name);
                        match ChildProcess::spawn(&def, &label, keep) {
                            Ok(child) => {
                                eprintln!("supervisor: swap of {}: replacement pid {} started", def.name, child.pid);
                                pending = Some(PendingSwap { index, def, child, started: t, ready: false, conn });
                            }
                            Err(e) => answer(conn, &serde_json::json!({"ok": false, "error": format!("cannot start the replacement: {e}")})),
                        }
                    }
                    Err(e) => answer(conn, &serde_json::json!({"ok": false, "error": format!("bad request: {e}")})),
                }
            }
            record.update(
                services
                    .iter()
                    .filter_map(|m| Some((m.state.def.name.clone(), m.child.as_ref()?.pid)))
                    .chain(pending.iter().map(|p| (format!("{}*", services[p.index].state.def.name), p.child.pid)))
                    .chain(retiring.iter().map(|(n, c, _)| (n.clone(), c.pid))),
            );
            systemd.alive();
            if services.iter().all(|m| matches!(m.state.phase, state::Phase::Running { .. })) {
                systemd.ready(&format!("{} services running", services.len()));
            }
            Ok(if ending.is_some() { Flow::Stop } else { Flow::Continue })
        })?;
    let _ = exit;
    systemd.stopping(&format!("stopping pipeline '{}'", cfg.pipeline));

    // Stop everything, newest first, then clean what crashed processes left behind.
    if let Some(p) = pending.take() {
        p.child.signal(libc::SIGKILL);
        retiring.push(("swap".into(), p.child, 0.0));
    }
    stop_all(
        &mut services,
        &mut retiring,
        cfg.supervisor.stop_timeout_s,
        now(),
    );
    let _ = pixelnav_bus::cleanup_dead_nodes();
    record.remove();
    let _ = std::fs::remove_file(&sock);
    match ending.unwrap_or(Ending::Clean) {
        Ending::Clean => {
            eprintln!("supervisor: pipeline '{}' stopped", cfg.pipeline);
            Ok(0)
        }
        Ending::SafeStop(msg) => {
            eprintln!("supervisor: SAFE-STOP: {msg}");
            Ok(1)
        }
    }
}

fn report_cleaned(pipeline: &str, c: &leftovers::Cleaned) {
    if c.is_empty() {
        return;
    }
    let killed: Vec<String> = c
        .killed
        .iter()
        .map(|p| format!("{} pid {}", p.name, p.pid))
        .collect();
    eprintln!(
        "supervisor: cleaned what a previous supervisor of '{pipeline}'{} left: {} process(es) killed{}, shared memory of {} dead node(s) removed",
        c.previous_supervisor
            .map(|p| format!(" (pid {p})"))
            .unwrap_or_default(),
        killed.len(),
        if killed.is_empty() {
            String::new()
        } else {
            format!(" ({})", killed.join(", "))
        },
        c.dead_nodes
    );
}

fn signal_hook_register_sigchld(write: UnixStream) -> Result<()> {
    write.set_nonblocking(true)?;
    signal_hook::low_level::pipe::register(signal_hook::consts::SIGCHLD, write)?;
    Ok(())
}

fn answer(mut conn: UnixStream, v: &serde_json::Value) {
    let _ = writeln!(conn, "{v}");
}

fn status(pipeline: &str, services: &[Managed], t: f64) -> Status {
    Status {
        pipeline: pipeline.to_string(),
        supervisor_pid: std::process::id(),
        services: services
            .iter()
            .map(|m| ServiceStatus {
                name: m.state.def.name.clone(),
                stage: m.state.def.stage().to_string(),
                state: match &m.state.phase {
                    Phase::Failed { reason } => format!("failed: {reason}"),
                    p => p.name().to_string(),
                },
                pid: m.child.as_ref().map(|c| c.pid),
                restarts: m.state.total_restarts,
                uptime_s: m.state.uptime(t),
                last_exit: m.state.last_exit.map(|e| e.to_string()),
                command: m.state.def.command.clone(),
                args: m.state.def.args.clone(),
            })
            .collect(),
    }
}

/// Carries out one service's action; returns how the pipeline ends, if it does.
fn handle(
    services: &mut [Managed],
    i: usize,
    action: Action,
    tail: Option<Vec<String>>,
    commands: &pixelnav_bus::Publisher<(), Command>,
) -> Option<Ending> {
    let name = services[i].state.def.name.clone();
    match action {
        Action::None => None,
        Action::Spawn => {
            // Whatever a crashed predecessor left in shared memory goes before the restart.
            let _ = pixelnav_bus::cleanup_dead_nodes();
            let t = services[i].state.phase.clone();
            let def = services[i].state.def.clone();
            match ChildProcess::spawn(&def, &name, 20) {
                Ok(c) => {
                    let now = match t {
                        Phase::Backoff { until } => until,
                        _ => 0.0,
                    };
                    services[i].state.spawned(now);
                    services[i].child = Some(c);
                    None
                }
                Err(e) => {
                    eprintln!("supervisor: cannot start {name} ({}): {e}", def.command);
                    services[i].state.spawned(0.0);
                    let a = services[i].state.exited(
                        0.0,
                        ExitInfo {
                            code: Some(127),
                            signal: None,
                        },
                    );
                    handle(
                        services,
                        i,
                        a,
                        Some(vec![format!("cannot start {}: {e}", def.command)]),
                        commands,
                    )
                }
            }
        }
        Action::Kill { reason } => {
            eprintln!("supervisor: killing {name}: {reason}");
            if let Some(c) = &services[i].child {
                c.signal(libc::SIGKILL);
            }
            None
        }
        Action::Stopped => {
            (services[i].state.def.on_exit == OnExit::StopPipeline).then_some(Ending::Clean)
        }
        Action::Failed { reason } => {
            let tail = tail.unwrap_or_default();
            eprintln!("supervisor: {name} failed for good: {reason}");
            if !services[i].state.def.critical {
                return None;
            }
            // The base stops on stale commands anyway; an explicit zero stops it now.
            let now = monotonic_ns();
            let _ = commands.send(Command {
                issued_ns: now,
                deadline_ns: now + 10_000_000_000,
                idle: true,
                ..Command::default()
            });
            let mut msg = format!("critical service '{name}' failed: {reason}");
            if !tail.is_empty() {
                msg.push_str("\nlast stderr lines of ");
                msg.push_str(&name);
                msg.push_str(":\n  ");
                msg.push_str(&tail.join("\n  "));
            }
            Some(Ending::SafeStop(msg))
        }
    }
}

/// SIGTERM to every service in reverse start order, SIGKILL after the grace time.
fn stop_all(
    services: &mut [Managed],
    retiring: &mut Vec<(String, ChildProcess, f64)>,
    grace: f64,
    t: f64,
) {
    let wait = |c: &mut ChildProcess| {
        let deadline = Instant::now() + Duration::from_secs_f64(grace);
        loop {
            if let Ok(Some(_)) = c.child.try_wait() {
                return;
            }
            if Instant::now() > deadline {
                c.signal(libc::SIGKILL);
                let _ = c.child.wait();
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    for m in services.iter_mut().rev() {
        m.state.stop_requested(t);
        if let Some(mut c) = m.child.take() {
            c.signal(libc::SIGTERM);
            wait(&mut c);
            m.state.phase = Phase::Stopped;
        }
    }
    for (_, mut c, _) in retiring.drain(..) {
        c.signal(libc::SIGTERM);
        wait(&mut c);
    }
}
