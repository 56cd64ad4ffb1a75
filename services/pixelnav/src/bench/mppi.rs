//! `pixelnav bench mppi`: time per control step of the MPPI controller, one thread and all
//! threads, at nav2's default size (K = 2000, T = 56) and at the shipped configuration, against
//! pytorch-mppi solving the same problem on CPU in the same run.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use pixelnav_config::RobotConfig;
use pixelnav_config::load_validated;
use pixelnav_controller::ControllerConfig;
use pixelnav_controller::mppi::{Mppi, MppiConfig, Problem};
use pixelnav_controller::obstacles::sample_obstacle_points;
use pixelnav_controller::{PlanInput, Planner};
use pixelnav_latency::{LatencyRecorder, LatencySummary};
use pixelnav_sim::render::{Pose, Renderer};
use pixelnav_sim::world::World;
use serde_json::json;

#[derive(clap::Args)]
pub struct MppiArgs {
    #[arg(long)]
    json: bool,
    /// Control steps timed per case.
    #[arg(long, default_value_t = 200)]
    steps: usize,
    /// Control steps timed for pytorch-mppi (it is much slower).
    #[arg(long, default_value_t = 20)]
    reference_steps: usize,
    #[command(flatten)]
    inputs: super::BenchInputs,
}

fn python(args: &MppiArgs) -> Result<PathBuf> {
    args.inputs.python("torch and pytorch-mppi")
}

pub fn run(args: MppiArgs) -> Result<()> {
    let robot = RobotConfig::load(&args.inputs.robot)?;
    let shipped = load_validated::<ControllerConfig>(&args.inputs.method)?;
    let world = World::load(&args.inputs.world)?;
    // A real obstacle set: the ground-truth mask of a view down the first corridor.
    let (p, h) = world.route.at(2.0);
    let view = Renderer::new(robot.camera)
        .map_err(anyhow::Error::msg)?
        .render(&world, Pose::new(p.x, p.y, h));
    let (w, hgt) = (view.width as usize, view.height as usize);
    let planner = Planner::for_robot(shipped, &robot)?;
    let points = sample_obstacle_points(&view.mask, w, hgt, &robot.camera, &shipped.obstacles, 1);
    let subgoal = (200.0f32, 140.0f32);
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);

    let cases = [
        ("nav2 defaults", 2000usize, 56usize),
        ("shipped config", shipped.mppi.samples, shipped.mppi.horizon),
    ];
    let mut results = Vec::new();
    for (name, k, t) in cases {
        let base = MppiConfig {
            samples: k,
            horizon: t,
            ..shipped.mppi
        };
        let grid = {
            let mut c = shipped;
            c.mppi = base;
            Planner::for_robot(c, &robot)?.obstacle_grid(&points)
        };
        let mut per_thread = Vec::new();
        for th in [1, threads] {
            let mut mppi = Mppi::new(MppiConfig {
                threads: th,
                ..base
            })?;
            let problem = Problem {
                camera: &robot.camera,
                subgoal_px: Some(subgoal),
                obstacles: &grid,
                critics: &shipped.cost,
                limits: &robot.limits,
                v0: 0.0,
                w0: 0.0,
            };
            let mut rec = LatencyRecorder::new();
            for i in 0..args.steps + 10 {
                let t0 = Instant::now();
                let s = mppi.solve(&problem);
                std::hint::black_box(s.v);
                if i >= 10 {
                    rec.record_ns(t0.elapsed().as_nanos() as u64);
                }
                mppi.shift(0.1);
            }
            per_thread.push((th, rec.summary()));
        }
        let reference = if args.inputs.no_reference {
            None
        } else {
            Some(reference(&args, &grid, &robot, &shipped, base, subgoal)?)
        };
        results.push((name, k, t, per_thread, reference));
    }

    // The whole control step at the shipped size: contours, sampling, grid, solve.
    let mut planner = planner;
    let mut full = LatencyRecorder::new();
    for i in 0..args.steps + 10 {
        let t0 = Instant::now();
        let plan = planner.plan(&PlanInput {
            mask: &view.mask,
            width: w,
            height: hgt,
            subgoal_px: Some(subgoal),
            v0: 0.0,
            w0: 0.0,
            seed: i as u64,
        });
        std::hint::black_box(plan.v);
        if i >= 10 {
            full.record_ns(t0.elapsed().as_nanos() as u64);
        }
        planner.advance(0.1, 0.0, 0.0);
    }

    let report = json!({
        "obstacle_points": points.ground.len(),
        "threads_available": threads,
        "cases": results.iter().map(|(name, k, t, per, reference)| {
            let single = per[0].1;
            json!({
                "name": name, "samples": k, "horizon": t,
                "single_thread": single,
                "all_threads": per[1].1,
                "threads": per[1].0,
                "pytorch_mppi": reference,
                "speedup_vs_pytorch_mppi_p50": reference.as_ref().map(|r| r["p50_us"].as_f64().unwrap_or(0.0) / single.p50_us),
            })
        }).collect::<Vec<_>>(),
        "full_control_step_shipped": full.summary(),
    });
    if args.json {
        println!("{report}");
        return Ok(());
    }
    println!(
        "MPPI time per control step ({} obstacle points, unicycle, dt = {} s)",
        points.ground.len(),
        shipped.mppi.dt_s
    );
    println!("{:<38} {}", "case", LatencySummary::header());
    for (name, k, t, per, reference) in &results {
        for (th, s) in per {
            println!(
                "{:<38} {}",
                format!("{name} K={k} T={t}, {th} thread(s)"),
                s.row()
            );
        }
        if let Some(r) = reference {
            let p50 = r["p50_us"].as_f64().unwrap_or(0.0);
            println!(
                "{:<38} {:>7} {:>10} {:>10} {:>10} {:>10} {:>10}",
                format!("  pytorch-mppi, {} thread(s)", r["threads"]),
                r["count"],
                pixelnav_latency::fmt_us(p50),
                "",
                pixelnav_latency::fmt_us(r["p99_us"].as_f64().unwrap_or(0.0)),
                "",
                pixelnav_latency::fmt_us(r["max_us"].as_f64().unwrap_or(0.0))
            );
            println!(
                "  -> {:.0}x faster than pytorch-mppi at p50, one thread each",
                p50 / per[0].1.p50_us
            );
        }
    }
    println!(
        "{:<38} {}",
        "full step (contours+grid+solve)",
        full.summary().row()
    );
    Ok(())
}

fn reference(
    args: &MppiArgs,
    grid: &pixelnav_controller::obstacles::ObstacleGrid,
    robot: &RobotConfig,
    cfg: &pixelnav_controller::ControllerConfig,
    m: MppiConfig,
    subgoal: (f32, f32),
) -> Result<serde_json::Value> {
    let py = python(args)?;
    let dir = std::env::temp_dir().join(format!("pixelnav-bench-mppi-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let grid_path = dir.join("grid.f32");
    let bytes: Vec<u8> = grid.values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&grid_path, bytes)?;
    let k = robot.camera.intrinsics;
    let spec = json!({
        "samples": m.samples, "horizon": m.horizon, "dt": m.dt_s,
        "temperature": m.temperature, "noise_v": m.noise_v, "noise_w": m.noise_w,
        "steps": args.reference_steps, "warmup": 3, "threads": 1,
        "camera": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height,
                   "h": robot.camera.height_m, "offset": robot.camera.forward_offset_m},
        "limits": {"v_min": robot.limits.v_min, "v_max": robot.limits.v_max, "w_max": robot.limits.w_max,
                   "a_max": robot.limits.a_max, "alpha_max": robot.limits.alpha_max},
        "weights": {"w_sg": cfg.cost.subgoal.effective_weight(),
                    "q_v": cfg.cost.control.effective_q()[0], "q_w": cfg.cost.control.effective_q()[1],
                    "min_depth": cfg.cost.subgoal.min_depth_m},
        "subgoal": [subgoal.0, subgoal.1],
        "grid": {"x0": grid.x0, "y0": grid.y0, "cell": grid.cell, "nx": grid.nx, "ny": grid.ny},
    });
    let spec_path = dir.join("problem.json");
    std::fs::write(&spec_path, serde_json::to_vec(&spec)?)?;
    let script = PathBuf::from("scripts/bench/pytorch_mppi_reference.py");
    let out = Command::new(&py)
        .arg(&script)
        .arg(&spec_path)
        .arg(&grid_path)
        .output()
        .with_context(|| format!("run {} {}", py.display(), script.display()))?;
    let _ = std::fs::remove_dir_all(&dir);
    if !out.status.success() {
        bail!(
            "pytorch-mppi reference failed: {}",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
    }
    let line = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(line.trim().lines().last().unwrap_or("")).context("pytorch-mppi report")
}
