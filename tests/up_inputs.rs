//! `pixelnav up` checks the files its services need before it starts any of them: a missing
//! graph is one line naming what to run first, not a localizer restarting until safe-stop.

mod common;

use common::{run_err, unique_pipeline};

#[test]
fn a_missing_graph_is_one_line_naming_the_demo_and_no_service_starts() {
    let dir = common::scratch(&format!("pixelnav-up-inputs-{}", std::process::id()));
    let marker = dir.join("first-service-started");
    let graph = dir.join("never-built/graph.pnvg");
    let root = common::root();
    let root = root.display();
    // The first service would leave the marker if the supervisor started anything.
    let config = dir.join("pipeline.toml");
    std::fs::write(
        &config,
        format!(
            r#"pipeline = "{pipeline}"

[vars]
graph = "{graph}"
method = "{root}/config/method.toml"

[[service]]
name = "marker"
command = "sh"
args = ["-c", "touch {marker}; sleep 30"]

[[service]]
name = "localizer"
command = "pixelnav"
args = ["service", "localizer", "--pipeline", "{{pipeline}}", "--graph", "{{graph}}", "--method", "{{method}}"]
"#,
            pipeline = unique_pipeline("up-inputs"),
            graph = graph.display(),
            marker = marker.display(),
        ),
    )
    .unwrap();
    let err = run_err(&["up", "--config", &config.display().to_string()]);
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line: {err}");
    assert!(
        lines[0].contains("service localizer needs the graph")
            && lines[0].contains(&graph.display().to_string())
            && lines[0].contains("run `pixelnav demo` first"),
        "{err}"
    );
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(!marker.exists(), "a service was started: {err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The default pipeline reads the graph where `pixelnav demo` leaves it.
#[test]
fn the_default_pipeline_looks_for_the_graph_the_demo_writes() {
    let root = common::root();
    let cfg = pixelnav_supervisor::config::PipelineConfig::load(
        &root.join("config/pipeline.toml"),
        &Default::default(),
    )
    .unwrap();
    let demo_out = std::path::Path::new(pixelnav_eval::DEMO_OUT);
    assert_eq!(
        cfg.vars["graph"],
        pixelnav_eval::demo_graph(demo_out).display().to_string()
    );
}

#[test]
fn a_demo_with_a_missing_method_file_is_one_line_naming_it() {
    let out = common::scratch("demo-method");
    let err = run_err(&[
        "demo",
        "--quiet",
        "--method",
        "config/no-such-method.toml",
        "--out",
        &out.display().to_string(),
    ]);
    assert!(
        err.contains("config/no-such-method.toml: method file not found (--method)"),
        "{err}"
    );
    assert!(
        !out.join("space1").exists(),
        "nothing taught before the method file was checked"
    );
}
