//! `pixelnav up | status | down | swap`: the supervised pipeline.

use std::time::Duration;

use anyhow::{Result, bail};
use pixelnav_supervisor::control::{self, Request, Status};

#[derive(clap::Args)]
pub struct StatusArgs {
    #[arg(long, default_value = "default")]
    pipeline: String,
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
pub struct DownArgs {
    #[arg(long, default_value = "default")]
    pipeline: String,
}

#[derive(clap::Args)]
pub struct SwapArgs {
    /// The stage to give a new service (e.g. traversability).
    stage: String,
    #[arg(long, default_value = "default")]
    pipeline: String,
    /// Seconds to wait for the answer (the replacement must publish within its ready timeout).
    #[arg(long, default_value_t = 60.0)]
    timeout_s: f64,
    /// The replacement's command and arguments, after `--`.
    #[arg(last = true, required = true)]
    command: Vec<String>,
}

/// Checks the files the services need before starting any: a missing graph is one line saying
/// what to run first, not a localizer restarting until the pipeline safe-stops.
pub fn up(args: pixelnav_supervisor::SupervisorArgs) -> Result<()> {
    let cfg = pixelnav_supervisor::load_config(&args)?;
    crate::pipeline_inputs::check(&args.config, &cfg)?;
    let code = pixelnav_supervisor::run_config(&args.config, cfg)?;
    if code != 0 {
        std::process::exit(code);
    }
    Ok(())
}

/// How long `status` listens for the other hosts' reports (their links send one every 0.5 s).
const PEER_WAIT: Duration = Duration::from_millis(1500);

pub fn status(a: StatusArgs) -> Result<()> {
    let mut v = control::request(&a.pipeline, &Request::Status, Duration::from_secs(5))?;
    let s: Status = serde_json::from_value(v.clone())?;
    // A split pipeline: the other hosts' services, from the reports their links send.
    let linked = (s.services.iter()).any(|x| x.args.iter().take(2).eq(["service", "link"].iter()));
    let peers = match linked {
        true => Some(peer_reports(&a.pipeline)?),
        false => None,
    };
    if a.json {
        if let Some(peers) = &peers {
            v["peers"] = serde_json::to_value(peers)?;
        }
        println!("{v}");
        return Ok(());
    }
    println!(
        "pipeline {} (supervisor pid {})",
        s.pipeline, s.supervisor_pid
    );
    print_services(&s);
    for p in peers.iter().flatten() {
        println!("\npeer host {}, as its link reported it:", p.id());
        match &p.status {
            Some(s) => print_services(s),
            None => println!("  (its supervisor did not answer its link)"),
        }
    }
    if peers.as_ref().is_some_and(Vec::is_empty) {
        println!(
            "\nno report from another host within {:.1} s: is the peer's link up and connected?",
            PEER_WAIT.as_secs_f64()
        );
    }
    Ok(())
}

fn peer_reports(pipeline: &str) -> Result<Vec<pixelnav_link::HostReport>> {
    let name = pixelnav_types::PipelineName::new(pipeline)?;
    let bus = pixelnav_bus::Bus::open(&name, "status")?;
    let mut reports = pixelnav_link::HostReports::open(&bus)?;
    Ok(reports.others(&pixelnav_link::HostId::here()?, PEER_WAIT)?)
}

fn print_services(s: &Status) {
    println!(
        "{:<16} {:<16} {:<10} {:>8} {:>9} {:>10}  last exit",
        "service", "stage", "state", "pid", "restarts", "uptime"
    );
    for x in &s.services {
        println!(
            "{:<16} {:<16} {:<10} {:>8} {:>9} {:>9.1}s  {}",
            x.name,
            x.stage,
            x.state,
            x.pid.map(|p| p.to_string()).unwrap_or("-".into()),
            x.restarts,
            x.uptime_s,
            x.last_exit.as_deref().unwrap_or_default()
        );
    }
}

pub fn down(a: DownArgs) -> Result<()> {
    control::request(&a.pipeline, &Request::Down, Duration::from_secs(5))?;
    // Wait until the supervisor has stopped everything and removed its socket.
    let sock = control::socket_path(&a.pipeline);
    for _ in 0..600 {
        if !sock.exists() {
            println!("pipeline {} is down", a.pipeline);
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    bail!(
        "the supervisor of {} did not finish within 30 s",
        a.pipeline
    )
}

pub fn swap(a: SwapArgs) -> Result<()> {
    let (command, args) = a.command.split_first().expect("required");
    let v = control::request(
        &a.pipeline,
        &Request::Swap {
            stage: a.stage.clone(),
            command: command.clone(),
            args: args.to_vec(),
        },
        Duration::from_secs_f64(a.timeout_s),
    )?;
    if v["ok"].as_bool() == Some(true) {
        println!(
            "swapped {}: pid {} -> {} (replacement published after {:.2} s)",
            a.stage,
            v["old_pid"],
            v["new_pid"],
            v["ready_after_s"].as_f64().unwrap_or(0.0)
        );
        Ok(())
    } else {
        bail!(
            "swap of {} failed: {}",
            a.stage,
            v["error"].as_str().unwrap_or("?")
        )
    }
}
