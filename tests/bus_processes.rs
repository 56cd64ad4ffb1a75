//! The bus between real processes: integrity, crash tolerance, isolation, type safety.

mod common;

use std::time::Duration;

use common::{Proc, json, pixelnav, run_err, run_ok, unique_pipeline};

fn publisher(pipeline: &str, count: u32, rate: u32, camera: u32) -> Proc {
    publisher_in(None, pipeline, count, rate, camera)
}

/// `pixelnav` in `domain` (`PIXELNAV_DOMAIN`), or in none.
fn pixelnav_in(domain: Option<&str>) -> std::process::Command {
    let mut c = pixelnav();
    match domain {
        Some(d) => c.env("PIXELNAV_DOMAIN", d),
        None => c.env_remove("PIXELNAV_DOMAIN"),
    };
    c
}

fn publisher_in(domain: Option<&str>, pipeline: &str, count: u32, rate: u32, camera: u32) -> Proc {
    let mut c = pixelnav_in(domain);
    c.args(["bus", "publish-test", "--pipeline", pipeline])
        .args(["--count", &count.to_string(), "--rate", &rate.to_string()])
        .args(["--camera-id", &camera.to_string()]);
    Proc::spawn(c)
}

fn receiver(pipeline: &str, count: u32) -> Proc {
    receiver_in(None, pipeline, count)
}

fn receiver_in(domain: Option<&str>, pipeline: &str, count: u32) -> Proc {
    let mut c = pixelnav_in(domain);
    c.args(["bus", "receive-test", "--pipeline", pipeline])
        .args(["--count", &count.to_string(), "--idle-timeout-s", "5"]);
    let mut p = Proc::spawn(c);
    p.wait_for(Duration::from_secs(20), |l| l == "ready");
    p
}

#[test]
fn thousand_vga_frames_arrive_intact_between_processes() {
    let pipeline = unique_pipeline("integrity");
    let mut rx = receiver(&pipeline, 1000);
    let mut tx = publisher(&pipeline, 1000, 100, 3);
    let (summary, status) = rx.finish(Duration::from_secs(60));
    assert!(status.success());
    let s = json(&summary.expect("summary"));
    assert_eq!(s["corrupt"], 0, "{s}");
    assert_eq!(s["received"], 1000, "every frame arrives at 100 Hz: {s}");
    assert_eq!(s["first_id"], 0, "{s}");
    assert_eq!(s["last_id"], 999, "{s}");
    let (p, status) = tx.finish(Duration::from_secs(30));
    assert!(status.success());
    assert_eq!(json(&p.expect("publisher summary"))["sent"], 1000);
}

#[test]
fn killed_subscriber_never_blocks_the_publisher_and_a_restarted_one_receives() {
    let pipeline = unique_pipeline("sigkill");
    let mut first = receiver(&pipeline, u32::MAX);
    let mut tx = publisher(&pipeline, 800, 100, 0);
    first.wait_for(Duration::from_secs(20), |l| l.starts_with("frame 50 "));
    first.signal(libc::SIGKILL);
    let _ = first.child.wait();

    // The publisher keeps sending into the dead subscriber's queue (latest wins)...
    std::thread::sleep(Duration::from_millis(500));
    let mut second = receiver(&pipeline, 100);
    let (summary, status) = second.finish(Duration::from_secs(30));
    assert!(status.success());
    let s = json(&summary.expect("summary"));
    assert_eq!(s["received"], 100, "{s}");
    assert_eq!(s["corrupt"], 0, "{s}");
    assert!(
        s["first_id"].as_u64().unwrap() > 50,
        "the new subscriber gets fresh frames: {s}"
    );

    // ...and was never stuck: it finished all 800 frames without a long gap between sends.
    let (p, status) = tx.finish(Duration::from_secs(30));
    assert!(status.success());
    let p = json(&p.expect("publisher summary"));
    assert_eq!(p["sent"], 800, "{p}");
    assert!(
        p["max_send_gap_ms"].as_f64().unwrap() < 500.0,
        "a send blocked on the dead subscriber: {p}"
    );
}

#[test]
fn two_pipelines_on_one_host_do_not_see_each_others_frames() {
    let a = unique_pipeline("iso-a");
    let b = unique_pipeline("iso-b");
    let mut rx_a = receiver(&a, 100);
    let mut rx_b = receiver(&b, 100);
    let _tx_a = publisher(&a, 400, 100, 11);
    let _tx_b = publisher(&b, 400, 100, 22);
    let sa = json(&rx_a.finish(Duration::from_secs(30)).0.expect("summary a"));
    let sb = json(&rx_b.finish(Duration::from_secs(30)).0.expect("summary b"));
    assert_eq!(sa["camera_ids"], serde_json::json!([11]), "{sa}");
    assert_eq!(sb["camera_ids"], serde_json::json!([22]), "{sb}");
    assert_eq!(sa["corrupt"], 0);
    assert_eq!(sb["corrupt"], 0);
}

#[test]
fn one_pipeline_name_in_two_domains_is_two_pipelines() {
    // Two "hosts" on one computer: the same pipeline name, each in its own iceoryx2 instance.
    let name = unique_pipeline("domains");
    let (a, b) = (
        format!("a{}", std::process::id()),
        format!("b{}", std::process::id()),
    );
    let mut rx_a = receiver_in(Some(&a), &name, 100);
    let mut rx_b = receiver_in(Some(&b), &name, 100);
    let mut tx_a = publisher_in(Some(&a), &name, 200, 100, 11);
    let mut tx_b = publisher_in(Some(&b), &name, 200, 100, 22);
    let sa = json(&rx_a.finish(Duration::from_secs(30)).0.expect("summary a"));
    let sb = json(&rx_b.finish(Duration::from_secs(30)).0.expect("summary b"));
    assert_eq!(sa["camera_ids"], serde_json::json!([11]), "{sa}");
    assert_eq!(sb["camera_ids"], serde_json::json!([22]), "{sb}");
    for tx in [&mut tx_a, &mut tx_b] {
        assert!(tx.finish(Duration::from_secs(30)).1.success());
    }
    leave_domains(&[&a, &b]);
    let bad = pixelnav_in(Some("no/slash"))
        .args(["bus", "publish-test", "--pipeline", &name, "--count", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.contains("PIXELNAV_DOMAIN") && err.contains("invalid"),
        "{err}"
    );
}

#[test]
fn a_supervisors_domain_is_its_services_and_its_tools_join_it() {
    let name = unique_pipeline("domain-up");
    let domain = format!("s{}", std::process::id());
    let dir = common::scratch(&format!("pixelnav-{name}"));
    let (session, cfg) = (dir.join("session"), dir.join("pipeline.toml"));
    let text = format!(
        r#"pipeline = "{name}"

[supervisor]
domain = "{domain}"

[[service]]
name = "recorder"
command = "pixelnav"
args = ["service", "recorder", "--pipeline", "{{pipeline}}", "--out", "{}", "--no-mcap"]
"#,
        session.display()
    );
    std::fs::write(&cfg, text).unwrap();
    let mut up = pixelnav_in(None);
    up.args(["up", "--config"]).arg(&cfg);
    let mut supervisor = Proc::spawn(up);
    let status = |domain: Option<&str>| {
        let out = pixelnav_in(domain)
            .args(["status", "--json", "--pipeline", &name])
            .output()
            .unwrap();
        out.status
            .success()
            .then(|| json(String::from_utf8_lossy(&out.stdout).trim()))
    };
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while status(Some(&domain)).is_none_or(|s| s["services"][0]["state"] != "running") {
        assert!(
            std::time::Instant::now() < deadline,
            "the recorder did not come up"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        status(None).is_none(),
        "outside the domain: no such pipeline"
    );
    // Frames published in the domain reach the supervised recorder; outside it, nothing does.
    let (_, ok) = publisher_in(None, &name, 15, 50, 0).finish(Duration::from_secs(30));
    assert!(ok.success());
    let (_, ok) = publisher_in(Some(&domain), &name, 20, 50, 0).finish(Duration::from_secs(30));
    assert!(ok.success());
    std::thread::sleep(Duration::from_millis(1000));
    let down = pixelnav_in(Some(&domain))
        .args(["down", "--pipeline", &name])
        .output()
        .unwrap();
    assert!(down.status.success());
    let (_, exit) = supervisor.finish(Duration::from_secs(30));
    assert!(exit.success());
    let manifest = json(&std::fs::read_to_string(session.join("session.json")).unwrap());
    assert_eq!(manifest["frames_recorded"], 20, "{manifest}");
    let bad = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace(&format!("\"{domain}\""), "\"a b\"");
    std::fs::write(&cfg, bad).unwrap();
    let err = run_err(&["up", "--config", cfg.to_str().unwrap()]);
    assert!(
        err.contains("supervisor.domain") && err.contains("invalid"),
        "{err}"
    );
    leave_domains(&[&domain]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Removes what test domains leave once their processes ended: dead nodes' shared memory, the
/// domain's iceoryx2 folder and its supervisor socket folder (a domain per test run would
/// otherwise pile up in /tmp and /dev/shm).
fn leave_domains(domains: &[&str]) {
    for d in domains {
        let out = pixelnav_in(Some(d))
            .args(["bus", "cleanup"])
            .output()
            .unwrap();
        assert!(out.status.success());
        // SAFETY: getuid has no failure mode.
        let uid = unsafe { libc::getuid() };
        let _ = std::fs::remove_dir_all(format!("/tmp/iceoryx2-u{uid}-{d}"));
        let runtime = std::env::var("XDG_RUNTIME_DIR").unwrap_or_else(|_| "/tmp".into());
        let _ = std::fs::remove_dir_all(format!("{runtime}/pixelnav-{uid}-{d}"));
        let prefix = format!("iox2_u{uid}_{d}_");
        for f in std::fs::read_dir("/dev/shm").unwrap().flatten() {
            if f.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(f.path());
            }
        }
    }
}

#[test]
fn opening_a_topic_with_the_wrong_type_fails_with_a_clear_error() {
    let pipeline = unique_pipeline("wrongtype");
    let mut tx = publisher(&pipeline, 1000, 50, 0);
    tx.wait_for(Duration::from_secs(20), |l| l == "ready");
    let probe = [
        "bus",
        "probe",
        "--pipeline",
        &pipeline,
        "--topic",
        "frame",
        "--type",
    ];
    let err = run_err(&[&probe[..], &["command"]].concat());
    assert!(
        err.contains(&format!("service 'pixelnav/{pipeline}/frame'"))
            && err.contains("different message type"),
        "unclear error: {err}"
    );
    // The right type opens.
    run_ok(&[&probe[..], &["frame"]].concat());
}

/// `pixelnav bench ipc` end to end on few frames: every case's peers are separate processes and
/// check each frame's id; the by-reference relay must find the named frame at every hop.
#[test]
fn the_ipc_benchmark_delivers_every_30hz_frame_intact_in_every_case() {
    // Pinned, as a pipeline service's `cpus` does: the peers inherit it.
    let out = run_ok(&[
        "bench",
        "ipc",
        "--json",
        "--frames",
        "200",
        "--frames-30hz",
        "30",
        "--cpus",
        "0",
    ]);
    let report = json(String::from_utf8_lossy(&out.stdout).trim());
    let cases = [
        "iceoryx2_max_rate",
        "unix_socket_max_rate",
        "iceoryx2_30hz",
        "unix_socket_30hz",
        "relay_30hz_end_to_end",
        "pipeline_shaped_30hz_end_to_end",
        "relay_by_reference_30hz_end_to_end",
        "relay_max_rate_end_to_end",
    ];
    for case in cases {
        let c = &report[case];
        assert_eq!(c["corrupt"], 0, "{case}: {c}");
        assert!(c["received"].as_u64().unwrap() > 0, "{case}: {c}");
        if case.contains("30hz") {
            // Latest-wins drops frames only when a reader falls 8 frames behind (260 ms).
            assert_eq!(c["received"], c["sent"], "{case}: {c}");
        }
    }
    assert_eq!(report["relay_hops"], 4);
    assert_eq!(report["cpus"], serde_json::json!([0]));
}
