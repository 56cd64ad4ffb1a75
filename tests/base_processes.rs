//! The base service as a real process: commands from the bus reach a UDP velocity sink within the
//! robot's limits, stale commands are never executed, the watchdog stops the base when commands
//! stop, and SIGTERM ends with zero velocity on the wire.

mod common;

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use common::{Proc, pixelnav, run_err, unique_pipeline};
use pixelnav_base::wire::SetPoint;
use pixelnav_bus::Bus;
use pixelnav_types::{Command, PipelineName, Trace, monotonic_ns, topics};

fn spawn_base(pipeline: &str, port: u16) -> Proc {
    let mut c = pixelnav();
    c.args([
        "service",
        "base",
        "--pipeline",
        pipeline,
        "--robot",
        &common::root()
            .join("config/robot.toml")
            .display()
            .to_string(),
        "--driver",
        "udp",
        "--target",
        &format!("127.0.0.1:{port}"),
        "--encoding",
        "binary",
    ]);
    Proc::spawn(c)
}

fn next(socket: &UdpSocket) -> Option<(SetPoint, u64)> {
    let mut buf = [0u8; 64];
    let n = socket.recv(&mut buf).ok()?;
    Some((SetPoint::decode(&buf[..n]).unwrap(), monotonic_ns()))
}

fn command(v: f32, w: f32, valid_for: Duration) -> Command {
    let now = monotonic_ns();
    Command {
        trace: Trace::new(0, now),
        v,
        w,
        issued_ns: now,
        deadline_ns: now + valid_for.as_nanos() as u64,
        ..Default::default()
    }
}

#[test]
fn the_base_executes_fresh_commands_within_limits_and_stops_on_watchdog_and_sigterm() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    let name = unique_pipeline("base");
    let mut base = spawn_base(&name, socket.local_addr().unwrap().port());
    let bus = Bus::open(&PipelineName::new(&name).unwrap(), "test-controller").unwrap();
    let publisher = bus.publisher(&topics::COMMAND).unwrap();

    // Before any command the base streams zero velocity.
    let deadline = Instant::now() + Duration::from_secs(20);
    let first = loop {
        if let Some((p, _)) = next(&socket) {
            break p;
        }
        assert!(Instant::now() < deadline, "no set-point from the base");
    };
    assert!(first.stop, "the first set-point is a stop: {first:?}");

    // A command whose deadline has passed is never executed.
    publisher
        .send(Command {
            deadline_ns: monotonic_ns() - 1,
            ..command(0.4, 0.0, Duration::ZERO)
        })
        .unwrap();
    for _ in 0..10 {
        let (p, _) = next(&socket).expect("set-points keep coming");
        assert!(p.stop, "a stale command was executed: {p:?}");
    }

    // Fresh commands at 10 Hz: executed, ramped by a_max, never above v_max.
    let until = Instant::now() + Duration::from_millis(1500);
    let mut moving = Vec::new();
    let mut last_publish = Instant::now() - Duration::from_secs(1);
    while Instant::now() < until {
        if last_publish.elapsed() >= Duration::from_millis(100) {
            publisher
                .send(command(0.9, 0.2, Duration::from_millis(500)))
                .unwrap();
            last_publish = Instant::now();
        }
        if let Some((p, _)) = next(&socket)
            && !p.stop
        {
            moving.push(p);
        }
    }
    assert!(moving.len() > 20, "only {} moving set-points", moving.len());
    let top = moving.iter().map(|p| p.velocity.v).fold(0.0, f64::max);
    assert!(
        (top - 0.5).abs() < 1e-6,
        "0.9 m/s is clamped to v_max 0.5, got {top}"
    );
    assert!(
        moving[0].velocity.v < 0.1,
        "acceleration-limited start: {:?}",
        moving[0]
    );
    assert!(moving.iter().all(|p| p.valid_ms <= 500));

    // Commands stop arriving: the watchdog (3 control periods = 0.3 s) stops the base.
    let silent_from = monotonic_ns();
    let stopped_at = loop {
        let (p, t) = next(&socket).expect("set-points keep coming");
        if p.stop {
            break t;
        }
    };
    let delay = (stopped_at - silent_from) as f64 / 1e9;
    println!("watchdog stopped the base {delay:.3} s after the last command");
    assert!(delay < 1.0, "watchdog after {delay:.3} s");
    for _ in 0..5 {
        assert!(next(&socket).unwrap().0.stop, "it stays stopped");
    }

    // Moving again, then SIGTERM: the last set-points on the wire are stops, and it exits 0.
    for _ in 0..5 {
        publisher
            .send(command(0.3, 0.0, Duration::from_millis(500)))
            .unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    base.signal(libc::SIGTERM);
    let mut tail = Vec::new();
    while let Some((p, _)) = next(&socket) {
        tail.push(p);
    }
    let (_, status) = base.finish(Duration::from_secs(10));
    assert!(status.success(), "base exited with {status}");
    assert!(
        tail.iter().any(|p| !p.stop),
        "it was moving before SIGTERM: {tail:?}"
    );
    let trailing_stops = tail.iter().rev().take_while(|p| p.stop).count();
    assert!(
        trailing_stops >= 5,
        "SIGTERM ends with the repeated stop, got {trailing_stops}: {tail:?}"
    );
}

#[test]
fn a_base_that_cannot_reach_its_driver_exits_naming_the_target() {
    let name = unique_pipeline("base-bad");
    let robot = common::root().join("config/robot.toml");
    let robot = robot.to_str().expect("a UTF-8 path");
    let base = |driver: &str, target: &str| {
        run_err(&[
            "service",
            "base",
            "--pipeline",
            &name,
            "--robot",
            robot,
            "--driver",
            driver,
            "--target",
            target,
        ])
    };
    let err = base("agilex", "nocan7");
    assert!(err.contains("--target nocan7"), "{err}");
    let err = base("udp", "nowhere");
    assert!(err.contains("nowhere"), "{err}");
}
