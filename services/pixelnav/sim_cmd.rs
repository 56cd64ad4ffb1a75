//! `pixelnav sim ...`: render views of a world, teach a route, benchmark the renderer.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Subcommand;
use pixelnav_config::RobotConfig;
use pixelnav_draw::Canvas;
use pixelnav_sim::render::{Pose, Renderer};
use pixelnav_sim::world::World;

#[derive(Subcommand)]
pub enum SimCommand {
    /// Render one view: the camera frame beside its ground-truth traversability mask.
    Render {
        #[arg(long)]
        world: PathBuf,
        #[arg(long)]
        perturbation: Option<String>,
        /// x,y,heading_deg of the robot; default: the start of the route.
        #[arg(long, allow_hyphen_values = true)]
        pose: Option<String>,
        /// Arc length along the route to place the robot at (instead of --pose).
        #[arg(long)]
        at: Option<f64>,
        #[arg(long, default_value = "config/robot.toml")]
        robot: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Drive the expert route and write images plus a TUM trajectory (the graph builder's input).
    Teach(TeachArgs),
    /// Rendering speed at the robot's resolution on one core.
    Bench {
        #[arg(long, default_value = "config/worlds/space1.toml")]
        world: PathBuf,
        #[arg(long, default_value = "config/robot.toml")]
        robot: PathBuf,
        #[arg(long, default_value_t = 300)]
        frames: usize,
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::Args)]
pub struct TeachArgs {
    #[arg(long)]
    world: PathBuf,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value = "config/robot.toml")]
    robot: PathBuf,
    /// Driving speed, m/s.
    #[arg(long, default_value_t = 0.4)]
    speed: f64,
    /// Keep every n-th frame of the control rate.
    #[arg(long, default_value_t = 1)]
    every: usize,
    /// Scale of the written trajectory (monocular visual odometry has an unknown scale).
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Random-walk position noise of the trajectory, m per sqrt(m).
    #[arg(long, default_value_t = 0.0)]
    noise: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long)]
    quiet: bool,
}

pub fn run(cmd: SimCommand) -> Result<()> {
    match cmd {
        SimCommand::Render {
            world,
            perturbation,
            pose,
            at,
            robot,
            out,
        } => {
            let robot = RobotConfig::load(&robot)?;
            let mut w = World::load(&world)?;
            if let Some(p) = perturbation {
                w = w.with_perturbation(&p).map_err(anyhow::Error::msg)?;
            }
            let pose = match (pose, at) {
                (Some(p), _) => parse_pose(&p)?,
                (None, s) => {
                    let (p, h) = w.route.at(s.unwrap_or(0.0));
                    Pose::new(p.x, p.y, h)
                }
            };
            let r = Renderer::new(robot.camera).map_err(anyhow::Error::msg)?;
            let img = r.render(&w, pose);
            let frame = Canvas::from_rgb(img.width, img.height, img.rgb.clone());
            let mask = Canvas::from_mask(img.width, img.height, &img.mask);
            Canvas::hstack(&[&frame, &mask], 8).save_png(&out)?;
            println!("{}", out.display());
            Ok(())
        }
        SimCommand::Teach(a) => teach_cmd(a),
        SimCommand::Bench {
            world,
            robot,
            frames,
            json,
        } => bench(world, robot, frames, json),
    }
}

fn teach_cmd(a: TeachArgs) -> Result<()> {
    use pixelnav_sim::teach::{OdometryModel, TeachOptions, teach};
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(a.speed) || !positive(a.scale) || a.noise < 0.0 || a.every == 0 {
        anyhow::bail!("--speed and --scale must be positive, --noise >= 0, --every >= 1");
    }
    let TeachArgs {
        world,
        out,
        robot,
        speed,
        every,
        scale,
        noise,
        seed,
        quiet,
    } = a;
    let robot = RobotConfig::load(&robot)?;
    let w = World::load(&world)?;
    let opts = TeachOptions {
        speed,
        every,
        vo: OdometryModel {
            scale,
            drift_m: noise,
            yaw_drift_rad: noise * 0.5,
            seed,
        },
        seed,
        ..TeachOptions::default()
    };
    let mut bar = crate::progress::Progress::new("teach", !quiet);
    let record = teach(&w, &robot, &out, &opts, &mut |f| {
        bar.update(f, "of the route")
    })
    .map_err(anyhow::Error::msg)?;
    bar.finish("");
    println!(
        "taught {}: {} frames over {:.1} m -> {}",
        record.world,
        record.frames,
        record.route_length_m,
        out.display()
    );
    Ok(())
}

fn bench(world: PathBuf, robot: PathBuf, frames: usize, json: bool) -> Result<()> {
    use pixelnav_latency::LatencyRecorder;
    let robot = RobotConfig::load(&robot)?;
    let w = World::load(&world)?;
    let r = Renderer::new(robot.camera).map_err(anyhow::Error::msg)?;
    let mut img = pixelnav_sim::render::Rendered::default();
    let mut rec = LatencyRecorder::new();
    // The reference in the same run: copying one frame, the least any camera source does.
    let mut copy_rec = LatencyRecorder::new();
    let mut sink =
        vec![0u8; (robot.camera.intrinsics.width * robot.camera.intrinsics.height * 3) as usize];
    let len = w.route.length();
    for i in 0..frames.max(1) {
        let (p, h) = w.route.at(len * i as f64 / frames as f64);
        let t = std::time::Instant::now();
        r.render_into(&w, Pose::new(p.x, p.y, h), &mut img);
        rec.record_ns(t.elapsed().as_nanos() as u64);
        let t = std::time::Instant::now();
        sink.copy_from_slice(std::hint::black_box(&img.rgb));
        copy_rec.record_ns(t.elapsed().as_nanos() as u64);
    }
    let s = rec.summary();
    let fps = 1e6 / s.p50_us;
    let report = serde_json::json!({
        "world": w.name,
        "width": robot.camera.intrinsics.width,
        "height": robot.camera.intrinsics.height,
        "threads": 1,
        "render": s,
        "frames_per_second_p50": fps,
        "frame_copy": copy_rec.summary(),
        "render_over_copy_p50": s.p50_us / copy_rec.summary().p50_us.max(1e-3),
        "target_frames_per_second": 100.0,
    });
    if json {
        println!("{report}");
    } else {
        println!(
            "render {}x{} on one core over {} views of {}",
            robot.camera.intrinsics.width, robot.camera.intrinsics.height, s.count, w.name
        );
        println!("{:<12} {}", "", pixelnav_latency::LatencySummary::header());
        println!("{:<12} {}", "render", s.row());
        println!("{:<12} {}", "frame copy", copy_rec.summary().row());
        println!(
            "{fps:.0} frames/s at p50 (target >= 100); render is {:.0}x a frame copy",
            s.p50_us / copy_rec.summary().p50_us.max(1e-3)
        );
    }
    Ok(())
}

fn parse_pose(s: &str) -> Result<Pose> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--pose {s:?}: expected x,y,heading_deg"))?;
    match v.as_slice() {
        [x, y, h] => Ok(Pose::new(*x, *y, h.to_radians())),
        _ => anyhow::bail!("--pose {s:?}: expected three numbers x,y,heading_deg"),
    }
}
