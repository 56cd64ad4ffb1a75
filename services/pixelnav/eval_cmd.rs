//! `pixelnav eval`: the paper's evaluation protocol (section 4.2) in simulation, with the full
//! multi-process pipeline under the supervisor, and baselines in the same harness.
//!
//! For each space: teach the expert route once, build the graph, then run "no perturbation",
//! "perturbation 1" and "perturbation 2", several trials each (start pose jitter and a lighting
//! change per trial, as 12-24 h after teaching). The simulator scores each run (collisions split
//! direct / indirect, target-obstacle collisions, freezes, the operator's interventions, goal
//! reached or lost); this command aggregates ADC, AIC, TDCR, AF and GRR per method.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use pixelnav_config::RobotConfig;
use pixelnav_draw::{Canvas, TopView};
use pixelnav_sim::episode::{EpisodeResult, Event};
use pixelnav_sim::world::{ObjectKind, World};
use serde::Serialize;

use crate::localizer_lag::{lag_m, quantile};

#[derive(clap::Args)]
pub struct EvalArgs {
    /// `paper`: both spaces, three scenarios, three trials, every method. `short`: Space 1,
    /// perturbation 1, one trial, PixelNav and the blind baseline (what CI runs).
    #[arg(long, default_value = "paper")]
    suite: String,
    #[arg(long, default_value = ".cache/eval")]
    out: PathBuf,
    /// Comma-separated subset of: pixelnav, gt-traversability, paper-cost, no-obstacle-cost, blind.
    #[arg(long)]
    methods: Option<String>,
    #[arg(long)]
    trials: Option<usize>,
    /// Comma-separated world names (config/worlds/NAME.toml).
    #[arg(long)]
    spaces: Option<String>,
    /// Comma-separated subset of: none, perturbation-1, perturbation-2 (one scenario's runs
    /// alone, to look into them).
    #[arg(long)]
    scenarios: Option<String>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, default_value = "config/robot.toml")]
    robot: PathBuf,
    #[arg(long, default_value = "config/method.toml")]
    method: PathBuf,
    #[arg(long)]
    quiet: bool,
}

/// The paper's three scenarios per space; a perturbation's obstacles are in the world file.
pub const SCENARIOS: [&str; 3] = ["none", "perturbation-1", "perturbation-2"];

pub const METHODS: [&str; 5] = [
    "pixelnav",
    "gt-traversability",
    "paper-cost",
    "no-obstacle-cost",
    "blind",
];

fn method_label(m: &str) -> &'static str {
    match m {
        "pixelnav" => "PixelNav",
        "gt-traversability" => "PixelNav, ground-truth traversability",
        "paper-cost" => "PixelNav, the paper's cost only",
        "no-obstacle-cost" => "PixelNav without obstacle cost",
        "blind" => "Blind teach-and-repeat",
        _ => "?",
    }
}

/// One run to do.
#[derive(Clone)]
pub struct RunSpec {
    pub space: String,
    pub scenario: String,
    pub trial: usize,
    pub method: String,
    pub dir: PathBuf,
}

#[derive(Serialize, Clone, Debug, Default)]
pub struct Metrics {
    pub runs: usize,
    pub adc: f64,
    pub aic: f64,
    pub tdcr: f64,
    pub af: f64,
    pub grr: f64,
    pub target_runs: usize,
    /// Freezes by the subgoal-pixel status when they happened: which stage stopped the robot.
    pub freeze_causes: std::collections::BTreeMap<String, usize>,
}

/// "too few matches 4, goal reached 1" (most frequent first), or "none".
pub fn causes_line(causes: &std::collections::BTreeMap<String, usize>) -> String {
    let mut v: Vec<(&String, &usize)> = causes.iter().collect();
    v.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
    if v.is_empty() {
        return "none".into();
    }
    v.iter()
        .map(|(c, n)| format!("{c} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

pub fn metrics(results: &[&EpisodeResult]) -> Metrics {
    let n = results.len().max(1) as f64;
    let target_runs = results.iter().filter(|r| r.perturbation.is_some()).count();
    Metrics {
        runs: results.len(),
        adc: results
            .iter()
            .map(|r| r.direct_collisions as f64)
            .sum::<f64>()
            / n,
        aic: results
            .iter()
            .map(|r| r.indirect_collisions as f64)
            .sum::<f64>()
            / n,
        // Direct collisions with the target obstacle per run that has one.
        tdcr: if target_runs == 0 {
            0.0
        } else {
            results
                .iter()
                .map(|r| r.target_direct_collisions as f64)
                .sum::<f64>()
                / target_runs as f64
        },
        af: results.iter().map(|r| r.freezes as f64).sum::<f64>() / n,
        grr: results.iter().filter(|r| r.goal_reached).count() as f64 / n,
        target_runs,
        freeze_causes: results.iter().flat_map(|r| r.freeze_causes()).fold(
            Default::default(),
            |mut m, c| {
                *m.entry(c).or_insert(0) += 1;
                m
            },
        ),
    }
}

/// Trial settings: start pose jitter and a lighting change, seeded.
fn sim_settings(trial: usize, seed: u64, truth_as_mask: bool) -> String {
    let lights = [
        (0.85, -800.0, 2.0),
        (1.15, 800.0, 3.0),
        (0.95, -1500.0, 4.0),
        (1.05, 1200.0, 2.5),
    ];
    let (b, t, n) = lights[(trial - 1) % lights.len()];
    format!(
        "[sim]\nlockstep = true\nmin_step_wall_s = 0.1\nstep_timeout_s = 5.0\nstartup_timeout_s = 300.0\ntruth_as_mask = {truth_as_mask}\n\
         start_jitter_m = 0.1\nstart_jitter_deg = 3.0\nseed = {}\nodometry_scale_error = 0.02\n\
         odometry_yaw_drift_rad_per_m = 0.01\n\n[sim.appearance]\nbrightness = {b}\ntemperature_shift_k = {t}\nnoise_sigma = {n}\n\n\
         [episode]\nmax_time_s = 0.0\nlost_distance_m = 1.5\nwrong_way_m = 3.0\nfreeze_time_s = 3.0\n\
         idle_v = 0.02\nidle_w = 0.05\ninterventions = true\n",
        seed * 1000 + trial as u64
    )
}

fn service(name: &str, args: &[String], extra: &str) -> String {
    let args: Vec<String> = args.iter().map(|a| format!("{a:?}")).collect();
    format!(
        "[[service]]\nname = \"{name}\"\ncommand = \"pixelnav\"\nargs = [{}]\n{extra}\n",
        args.join(", ")
    )
}

/// Every run of this process uses one pipeline name; runs are sequential.
fn pipeline_name() -> String {
    format!("eval-{}", std::process::id())
}

/// The pipeline file of one run.
fn pipeline(
    spec: &RunSpec,
    world: &Path,
    teach: &Path,
    graph: &Path,
    robot: &Path,
    method: &Path,
) -> String {
    let p = pipeline_name();
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let d = |f: &str| spec.dir.join(f).display().to_string();
    let (g, r, m, w) = (
        graph.display().to_string(),
        robot.display().to_string(),
        method.display().to_string(),
        world.display().to_string(),
    );
    let mut out = format!("pipeline = \"{p}\"\n\n");
    let pert = if spec.scenario == "none" {
        "none".to_string()
    } else {
        spec.scenario.clone()
    };
    out += &service(
        "sim",
        &s(&[
            "service",
            "sim",
            "--pipeline",
            &p,
            "--world",
            &w,
            "--perturbation",
            &pert,
            "--robot",
            &r,
            "--settings",
            &d("sim.toml"),
            "--episode-out",
            &d("episode.json"),
        ]),
        "stage = \"camera\"\nrestart = \"never\"\non_exit = \"stop-pipeline\"\nliveness_timeout_s = 30\n",
    );
    out += &service(
        "monitor",
        &s(&[
            "service",
            "monitor",
            "--pipeline",
            &p,
            "--out",
            &d("latency.json"),
        ]),
        "critical = false\nliveness_timeout_s = 0\n",
    );
    if spec.method == "blind" {
        let path = teach.join("odometry.tum").display().to_string();
        out += &service(
            "teach-repeat",
            &s(&[
                "service",
                "teach-repeat",
                "--pipeline",
                &p,
                "--path",
                &path,
                "--robot",
                &r,
            ]),
            "",
        );
        return out;
    }
    if spec.method != "gt-traversability" {
        out += &service(
            "traversability",
            &s(&[
                "service",
                "traversability",
                "--pipeline",
                &p,
                "--method",
                &m,
            ]),
            "ready_timeout_s = 60\nliveness_timeout_s = 30\n",
        );
    }
    out += &service(
        "features",
        &s(&["service", "features", "--pipeline", &p, "--method", &m]),
        "ready_timeout_s = 60\nliveness_timeout_s = 30\n",
    );
    out += &service(
        "localizer",
        &s(&[
            "service",
            "localizer",
            "--pipeline",
            &p,
            "--graph",
            &g,
            "--method",
            &m,
        ]),
        "liveness_timeout_s = 30\n",
    );
    out += &service(
        "subgoal",
        &s(&[
            "service",
            "subgoal",
            "--pipeline",
            &p,
            "--graph",
            &g,
            "--robot",
            &r,
            "--method",
            &m,
        ]),
        "liveness_timeout_s = 30\n",
    );
    out += &service(
        "controller",
        &s(&[
            "service",
            "controller",
            "--pipeline",
            &p,
            "--robot",
            &r,
            "--method",
            &m,
        ]),
        "liveness_timeout_s = 30\n",
    );
    out
}

/// The method file of a run: the shipped one, with the ablated terms switched off.
fn method_file(base: &Path, method: &str) -> Result<String> {
    let mut t = pixelnav_config::load_table(base)?;
    let cost = t
        .get_mut("controller")
        .and_then(|c| c.as_table_mut())
        .and_then(|c| c.get_mut("cost"))
        .and_then(|c| c.as_table_mut())
        .context("config/method.toml has no [controller.cost]")?;
    match method {
        "no-obstacle-cost" => {
            cost.insert("w_obst".into(), 0.0.into());
            cost.insert("w_collision".into(), 0.0.into());
        }
        "paper-cost" => {
            cost.insert("w_collision".into(), 0.0.into());
        }
        _ => {}
    }
    Ok(toml::to_string(&t)?)
}

/// Teach the route and build the graph of a space, once.
pub fn prepare_space(
    world: &Path,
    dir: &Path,
    robot: &Path,
    method: &Path,
    quiet: bool,
) -> Result<(PathBuf, PathBuf)> {
    let teach = dir.join("teach");
    let graph = dir.join("graph.pnvg");
    // The teach run and graph are reused while the world file and the method file are unchanged.
    let stamp = dir.join("prepared.stamp");
    let want = format!(
        "{}\n{}\n",
        std::fs::read_to_string(world).with_context(|| format!("read {}", world.display()))?,
        std::fs::read_to_string(method).with_context(|| format!("read {}", method.display()))?
    );
    if graph.is_file() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(&want) {
        return Ok((teach, graph));
    }
    let robot_cfg = RobotConfig::load(robot)?;
    let w = World::load(world)?;
    let opts = pixelnav_sim::teach::TeachOptions {
        vo: pixelnav_sim::teach::OdometryModel {
            scale: 1.7,
            drift_m: 0.005,
            yaw_drift_rad: 0.002,
            seed: 1,
        },
        ..Default::default()
    };
    let mut bar = crate::progress::Progress::new(&format!("teach {}", w.name), !quiet);
    pixelnav_sim::teach::teach(&w, &robot_cfg, &teach, &opts, &mut |f| {
        bar.update(f, "of the route")
    })
    .map_err(anyhow::Error::msg)?;
    bar.finish("");
    crate::graph_cmd::build_from_teach(std::slice::from_ref(&teach), &graph, method, robot, quiet)?;
    pixelnav_sim::teach::write_atomically(&stamp, want.as_bytes())?;
    Ok((teach, graph))
}

/// Runs one episode as a supervised pipeline; returns its scored result. `progress` hears the
/// fraction of the route done (from the simulator's ground truth) while it runs.
pub fn run_one(
    spec: &RunSpec,
    world: &Path,
    teach: &Path,
    graph: &Path,
    robot: &Path,
    method: &Path,
    progress: &mut dyn FnMut(f64, &str),
) -> Result<EpisodeResult> {
    std::fs::create_dir_all(&spec.dir)?;
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let spec = RunSpec {
        dir: abs(&spec.dir),
        ..spec.clone()
    };
    std::fs::write(
        spec.dir.join("sim.toml"),
        sim_settings(spec.trial, 1, spec.method == "gt-traversability"),
    )?;
    let method_path = spec.dir.join("method.toml");
    std::fs::write(&method_path, method_file(method, &spec.method)?)?;
    let pipe = spec.dir.join("pipeline.toml");
    std::fs::write(
        &pipe,
        pipeline(
            &spec,
            &abs(world),
            &abs(teach),
            &abs(graph),
            &abs(robot),
            &method_path,
        ),
    )?;
    let episode = spec.dir.join("episode.json");
    let _ = std::fs::remove_file(&episode);
    let log = std::fs::File::create(spec.dir.join("supervisor.log"))?;
    let exe = pixelnav_supervisor::child::own_executable();
    let mut child = std::process::Command::new(exe)
        .args(["up", "--config"])
        .arg(&pipe)
        .stdout(log.try_clone()?)
        .stderr(log)
        .stdin(Stdio::null())
        .spawn()
        .context("start the supervisor")?;
    // Generous: the simulator ends the episode by its own time limit first.
    let deadline = Instant::now() + Duration::from_secs(1800);
    let w = World::load(world)?;
    let bus = pixelnav_bus::Bus::open(
        &pixelnav_types::PipelineName::new(&pipeline_name())?,
        "eval",
    )?;
    let truth = bus.subscriber(&pixelnav_types::topics::SIM_TRUTH)?;
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if let Some((t, _)) = truth.latest()? {
            let t = t.payload();
            let along = w
                .route
                .project(pixelnav_sim::geometry::Vec2::new(t.x as f64, t.y as f64))
                .s;
            progress(
                along / w.route.length(),
                &format!(
                    "{:.0} s simulated, {} contact(s)",
                    t.sim_time_s, t.collisions
                ),
            );
        }
        if pixelnav_bus::shutdown_requested() || Instant::now() > deadline {
            // SAFETY: a signal to our own child.
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            let s = child.wait()?;
            if pixelnav_bus::shutdown_requested() {
                bail!("interrupted");
            }
            break s;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    if !episode.is_file() {
        bail!(
            "{}: the run ended ({status}) without an episode result; see {}",
            spec.dir.display(),
            spec.dir.join("supervisor.log").display()
        );
    }
    let r: EpisodeResult = serde_json::from_str(&std::fs::read_to_string(&episode)?)?;
    plot_run(
        &World::load(world)?,
        &r,
        &spec.dir.join("run.png"),
        &format!(
            "{} {} trial {} {}",
            spec.space, spec.scenario, spec.trial, spec.method
        ),
    )?;
    Ok(r)
}

/// The run picture: world, route, robot path, collisions (direct red, indirect orange), freezes
/// (magenta) and interventions (purple).
pub fn plot_run(world: &World, r: &EpisodeResult, out: &Path, title: &str) -> Result<()> {
    let w = match &r.perturbation {
        Some(p) => world.with_perturbation(p).map_err(anyhow::Error::msg)?,
        None => world.clone(),
    };
    let (lo, hi) = w.bounds();
    let (view, pw, ph) = TopView::fit((lo.x, lo.y), (hi.x, hi.y), 900, 30);
    let mut c = Canvas::new(pw, ph + 40, pixelnav_draw::WHITE);
    let px = |x: f64, y: f64| {
        let (a, b) = view.px(x, y);
        (a, b + 40.0)
    };
    for s in &w.segments {
        let kind = w.object(s.object).map(|o| o.kind);
        let (col, th) = match kind {
            Some(ObjectKind::Wall) => (pixelnav_draw::BLACK, 2),
            Some(ObjectKind::Target) => (pixelnav_draw::RED, 3),
            _ => (pixelnav_draw::GREY, 2),
        };
        let (a, b) = (px(s.a.x, s.a.y), px(s.b.x, s.b.y));
        c.line(a.0, a.1, b.0, b.1, col, th);
    }
    for cy in &w.circles {
        let col = if w.object(cy.object).map(|o| o.kind) == Some(ObjectKind::Target) {
            pixelnav_draw::RED
        } else {
            pixelnav_draw::GREY
        };
        let p = px(cy.center.x, cy.center.y);
        c.circle(p.0, p.1, cy.radius * view.px_per_m, col);
        c.circle(p.0, p.1, cy.radius * view.px_per_m - 1.0, col);
    }
    let route: Vec<(f64, f64)> = w.route.points.iter().map(|p| px(p.x, p.y)).collect();
    c.polyline(&route, [120, 200, 120], 3);
    let g = w.route.goal();
    let gp = px(g.x, g.y);
    c.circle(
        gp.0,
        gp.1,
        w.route.goal_radius_m * view.px_per_m,
        pixelnav_draw::GREEN,
    );
    // The path, broken where the operator moved the robot.
    let mut seg: Vec<(f64, f64)> = Vec::new();
    for q in &r.path {
        let p = px(q[1], q[2]);
        if let Some(l) = seg.last()
            && ((l.0 - p.0).powi(2) + (l.1 - p.1).powi(2)).sqrt() > 0.5 * view.px_per_m
        {
            c.polyline(&seg, pixelnav_draw::BLUE, 2);
            seg.clear();
        }
        seg.push(p);
    }
    c.polyline(&seg, pixelnav_draw::BLUE, 2);
    for e in &r.events {
        match e {
            Event::Collision { x, y, direct, .. } => {
                let p = px(*x, *y);
                c.cross(
                    p.0,
                    p.1,
                    7.0,
                    if *direct {
                        pixelnav_draw::RED
                    } else {
                        pixelnav_draw::ORANGE
                    },
                    3,
                );
            }
            Event::Freeze { x, y, .. } => {
                let p = px(*x, *y);
                c.disk(p.0, p.1, 5.0, pixelnav_draw::MAGENTA);
            }
            Event::Intervention { from, to, .. } => {
                let (a, b) = (px(from[0], from[1]), px(to[0], to[1]));
                c.line(a.0, a.1, b.0, b.1, [150, 60, 200], 1);
            }
        }
    }
    c.label(6, 6, title, pixelnav_draw::BLACK, [235, 235, 235], 2);
    c.label(
        6,
        24,
        &format!(
            "{:?} {:.0}s  DC {} IC {} target {} freezes {}",
            r.outcome,
            r.time_s,
            r.direct_collisions,
            r.indirect_collisions,
            r.target_direct_collisions,
            r.freezes
        ),
        pixelnav_draw::BLACK,
        pixelnav_draw::WHITE,
        1,
    );
    c.save_png(out)?;
    Ok(())
}

/// " (too few matches, goal reached)" after a freeze count, empty without freezes.
fn freezes_why(r: &EpisodeResult) -> String {
    let causes = r.freeze_causes();
    if causes.is_empty() {
        String::new()
    } else {
        format!(" ({})", causes.join(", "))
    }
}

fn list(s: &Option<String>, default: &[&str]) -> Vec<String> {
    match s {
        Some(v) => v
            .split(',')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect(),
        None => default.iter().map(|x| x.to_string()).collect(),
    }
}

pub fn markdown_table(rows: &[(String, Metrics)]) -> String {
    let mut s = String::from(
        "| Method | ADC ↓ | AIC ↓ | TDCR ↓ | AF ↓ | GRR ↑ |\n|---|---|---|---|---|---|\n",
    );
    for (m, x) in rows {
        s += &format!(
            "| {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
            m, x.adc, x.aic, x.tdcr, x.af, x.grr
        );
    }
    s += "\nFreezes by the subgoal pixel's status when they happened:\n\n";
    for (m, x) in rows {
        s += &format!("- {m}: {}\n", causes_line(&x.freeze_causes));
    }
    s
}

pub fn run(a: EvalArgs) -> Result<()> {
    let (spaces, scenarios, trials, methods): (Vec<String>, Vec<String>, usize, Vec<String>) =
        match a.suite.as_str() {
            "paper" => (
                list(&a.spaces, &["space1", "space2"]),
                list(&a.scenarios, &SCENARIOS),
                a.trials.unwrap_or(3),
                list(&a.methods, &METHODS),
            ),
            "short" => (
                list(&a.spaces, &["space1"]),
                list(&a.scenarios, &["perturbation-1"]),
                a.trials.unwrap_or(1),
                list(&a.methods, &["pixelnav", "blind"]),
            ),
            other => bail!("--suite {other:?}: use paper or short"),
        };
    if let Some(bad) = methods.iter().find(|m| !METHODS.contains(&m.as_str())) {
        bail!(
            "--methods: unknown method {bad:?}; methods: {}",
            METHODS.join(", ")
        );
    }
    if let Some(bad) = scenarios.iter().find(|s| !SCENARIOS.contains(&s.as_str())) {
        bail!(
            "--scenarios: unknown scenario {bad:?}; scenarios: {}",
            SCENARIOS.join(", ")
        );
    }
    pixelnav_inference::runtime::ensure(None)?;
    std::fs::create_dir_all(&a.out)?;
    let total = spaces.len() * scenarios.len() * trials * methods.len();
    let started = Instant::now();
    let mut done = 0usize;
    // Each run with its localizer lag (90th percentile, metres; see localizer_lag).
    let mut all: Vec<(RunSpec, EpisodeResult, Option<f64>)> = Vec::new();
    for space in &spaces {
        let world = PathBuf::from(format!("config/worlds/{space}.toml"));
        let (teach, graph) =
            prepare_space(&world, &a.out.join(space), &a.robot, &a.method, a.quiet)?;
        let node_frames: Vec<u32> = pixelnav_graph::Graph::load(&graph)?
            .nodes
            .iter()
            .map(|n| n.frame)
            .collect();
        let taught = pixelnav_sim::teach::read_truth(&teach.join("truth.csv"))
            .map_err(anyhow::Error::msg)?;
        for scenario in &scenarios {
            for trial in 1..=trials {
                for method in &methods {
                    let spec = RunSpec {
                        space: space.clone(),
                        scenario: scenario.to_string(),
                        trial,
                        method: method.clone(),
                        dir: a
                            .out
                            .join(space)
                            .join(scenario)
                            .join(format!("trial{trial}"))
                            .join(method),
                    };
                    let mut bar = crate::progress::Progress::new(
                        &format!("{space} {scenario} {trial} {method}"),
                        !a.quiet,
                    );
                    let r = run_one(
                        &spec,
                        &world,
                        &teach,
                        &graph,
                        &a.robot,
                        &a.method,
                        &mut |f, d| bar.update(f, d),
                    )?;
                    bar.finish("");
                    done += 1;
                    let lag = quantile(&lag_m(&r, &node_frames, &taught), 0.9);
                    let per = started.elapsed().as_secs_f64() / done as f64;
                    eprintln!(
                        "[{done}/{total}] {space} {scenario} trial {trial} {method}: {:?} in {:.0} s, DC {} IC {} target {} freezes {}{}{} (~{:.0} min left)",
                        r.outcome,
                        r.time_s,
                        r.direct_collisions,
                        r.indirect_collisions,
                        r.target_direct_collisions,
                        r.freezes,
                        freezes_why(&r),
                        lag.map(|l| format!(", localizer lag p90 {l:.2} m"))
                            .unwrap_or_default(),
                        per * (total - done) as f64 / 60.0
                    );
                    all.push((spec, r, lag));
                }
            }
        }
    }
    let mut report = serde_json::Map::new();
    let mut md = String::new();
    for space in &spaces {
        let mut rows = Vec::new();
        for method in &methods {
            let rs: Vec<&EpisodeResult> = all
                .iter()
                .filter(|(s, _, _)| &s.space == space && &s.method == method)
                .map(|(_, r, _)| r)
                .collect();
            rows.push((method_label(method).to_string(), metrics(&rs)));
        }
        md += &format!(
            "### {space} ({} runs per method)\n\n{}\n",
            rows.first().map(|r| r.1.runs).unwrap_or(0),
            markdown_table(&rows)
        );
        md += "Localizer lag (how far the estimate was behind the robot along the taught path; \
               90th percentile of each run):\n\n";
        for method in &methods {
            let lags: Vec<f64> = all
                .iter()
                .filter(|(s, _, _)| &s.space == space && &s.method == method)
                .filter_map(|(_, _, l)| *l)
                .collect();
            md += &match (quantile(&lags, 0.5), quantile(&lags, 1.0)) {
                (Some(median), Some(worst)) => format!(
                    "- {}: median {median:.2} m, worst {worst:.2} m\n",
                    method_label(method)
                ),
                _ => format!("- {}: no localizer\n", method_label(method)),
            };
        }
        md += "\n";
        report.insert(
            space.clone(),
            serde_json::to_value(
                rows.iter()
                    .map(|(m, x)| serde_json::json!({"method": m, "metrics": x}))
                    .collect::<Vec<_>>(),
            )?,
        );
    }
    let runs: Vec<_> = all
        .iter()
        .map(|(s, r, lag)| serde_json::json!({"space": s.space, "scenario": s.scenario, "trial": s.trial, "method": s.method,
            "outcome": r.outcome, "time_s": r.time_s, "direct_collisions": r.direct_collisions, "indirect_collisions": r.indirect_collisions,
            "target_direct_collisions": r.target_direct_collisions, "freezes": r.freezes, "freeze_causes": r.freeze_causes(), "localizer_lag_p90_m": lag, "picture": s.dir.join("run.png")}))
        .collect();
    report.insert("runs".into(), serde_json::Value::Array(runs));
    let json = serde_json::Value::Object(report);
    pixelnav_sim::teach::write_atomically(
        &a.out.join("results.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    pixelnav_sim::teach::write_atomically(&a.out.join("results.md"), md.as_bytes())?;
    println!("{md}");
    println!(
        "results: {} and {}",
        a.out.join("results.md").display(),
        a.out.join("results.json").display()
    );
    Ok(())
}

/// `pixelnav demo`: one run of the full pipeline, as processes, on Space 1 with a target obstacle.
pub fn demo(out: &Path, quiet: bool) -> Result<()> {
    let robot = PathBuf::from("config/robot.toml");
    let method = PathBuf::from("config/method.toml");
    let world = PathBuf::from("config/worlds/space1.toml");
    pixelnav_inference::runtime::ensure(None)?;
    let (teach, graph) = prepare_space(&world, &out.join("space1"), &robot, &method, quiet)?;
    let spec = RunSpec {
        space: "space1".into(),
        scenario: "perturbation-1".into(),
        trial: 1,
        method: "pixelnav".into(),
        dir: out.join("run"),
    };
    eprintln!(
        "demo: the PixelNav pipeline (sim, traversability, features, localizer, subgoal, controller, monitor) on Space 1 with a crate on the route"
    );
    let mut bar = crate::progress::Progress::new("demo", true);
    let r = run_one(
        &spec,
        &world,
        &teach,
        &graph,
        &robot,
        &method,
        &mut |f, d| bar.update(f, d),
    )?;
    bar.finish("");
    let m = metrics(&[&r]);
    println!(
        "metrics: outcome {:?} after {:.0} s; ADC {:.0}, AIC {:.0}, TDCR {:.0}, AF {:.0}{}, GRR {:.0}; path {:.1} m, {} intervention(s)",
        r.outcome,
        r.time_s,
        m.adc,
        m.aic,
        m.tdcr,
        m.af,
        freezes_why(&r),
        m.grr,
        r.path_length_m,
        r.interventions
    );
    let lat = spec.dir.join("latency.json");
    if let Ok(text) = std::fs::read_to_string(&lat) {
        let rep: pixelnav_monitor::Report = serde_json::from_str(&text)?;
        print!("{}", pixelnav_monitor::table(&rep));
    }
    println!("trajectory: {}", spec.dir.join("run.png").display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn freeze_causes_are_counted_per_method_most_frequent_first() {
        let mut causes = std::collections::BTreeMap::new();
        assert_eq!(causes_line(&causes), "none");
        causes.insert("goal reached".to_string(), 1);
        causes.insert("too few matches".to_string(), 4);
        causes.insert("empty mask".to_string(), 1);
        assert_eq!(
            causes_line(&causes),
            "too few matches 4, empty mask 1, goal reached 1"
        );
    }
}
