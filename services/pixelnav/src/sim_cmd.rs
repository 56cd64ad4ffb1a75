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
        /// Also write the frame alone here.
        #[arg(long)]
        frame_out: Option<PathBuf>,
        /// Also write the ground-truth mask alone here.
        #[arg(long)]
        mask_out: Option<PathBuf>,
        /// Lighting change: brightness factor.
        #[arg(long, default_value_t = 1.0)]
        brightness: f64,
        /// Lighting change: colour temperature shift, kelvin.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        temperature: f64,
        /// Sensor noise, 8-bit levels.
        #[arg(long, default_value_t = 0.0)]
        noise: f64,
    },
    /// Drive the expert route and write images plus a TUM trajectory (the graph builder's input).
    Teach(TeachArgs),
    /// Render a training set: frames at random poses with their ground-truth traversability masks.
    Dataset(DatasetArgs),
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

#[derive(clap::Args)]
pub struct DatasetArgs {
    /// World files to sample (repeat the flag).
    #[arg(long = "world", required = true)]
    worlds: Vec<PathBuf>,
    #[arg(long, default_value = "config/robot.toml")]
    robot: PathBuf,
    /// Frames per world.
    #[arg(long, default_value_t = 500)]
    count: usize,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Vary brightness, colour temperature and noise per frame.
    #[arg(long)]
    vary_appearance: bool,
    /// Up to this many floor patches of random texture and colour in front of the camera per
    /// frame (0 = none): teaches the network that a floor-texture edge is not an obstacle.
    #[arg(long, default_value_t = 0)]
    floor_patches: usize,
    /// Probability per frame that the world's whole floor is replaced by a random texture and
    /// tone (0..1): teaches the network that an unusual floor (dark planks) is still floor.
    #[arg(long, default_value_t = 0.0)]
    whole_floor: f64,
    /// Poses along the world's route (what a repeat run sees) instead of anywhere: a uniform
    /// arc length, up to --route-offset-m to either side, the route's heading +- --route-heading-deg.
    #[arg(long)]
    along_route: bool,
    #[arg(long, default_value_t = 0.3)]
    route_offset_m: f64,
    #[arg(long, default_value_t = 15.0)]
    route_heading_deg: f64,
    /// A perturbation of the world (its new obstacles and people at their start) for every frame.
    #[arg(long)]
    perturbation: Option<String>,
}

fn dataset(a: DatasetArgs) -> Result<()> {
    use pixelnav_sim::appearance::{Appearance, SplitMix64};
    use pixelnav_sim::geometry::Vec2;
    use pixelnav_sim::randomize::FloorPatches;
    if !(0.0..=1.0).contains(&a.whole_floor) {
        anyhow::bail!(
            "--whole-floor {}: must be a probability in 0..1",
            a.whole_floor
        );
    }
    let robot = RobotConfig::load(&a.robot)?;
    let r = Renderer::new(robot.camera).map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(a.out.join("images"))?;
    std::fs::create_dir_all(a.out.join("masks"))?;
    let mut index = String::from("image,mask,world,x,y,heading\n");
    let mut rng = SplitMix64(a.seed);
    let total = a.count * a.worlds.len();
    let mut bar = crate::progress::Progress::new("dataset", true);
    let mut n = 0usize;
    for path in &a.worlds {
        let mut w = World::load(path)?;
        if let Some(p) = &a.perturbation {
            w = w
                .with_perturbation(p)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        }
        let (lo, hi) = w.bounds();
        let mut made = 0;
        let mut tries = 0;
        while made < a.count {
            tries += 1;
            if tries > a.count * 200 {
                anyhow::bail!(
                    "{}: cannot find free poses (is the world closed?)",
                    path.display()
                );
            }
            let (p, heading) = if a.along_route {
                let (on, h) = w.route.at(rng.uniform() * w.route.length());
                let side = Vec2::new(0.0, 1.0)
                    .rotate(h)
                    .scale(a.route_offset_m * (2.0 * rng.uniform() - 1.0));
                let jitter = a.route_heading_deg.to_radians() * (2.0 * rng.uniform() - 1.0);
                (on.plus(side), h + jitter)
            } else {
                let p = Vec2::new(
                    lo.x + (hi.x - lo.x) * rng.uniform(),
                    lo.y + (hi.y - lo.y) * rng.uniform(),
                );
                (p, rng.uniform() * std::f64::consts::TAU)
            };
            if w.collides(p, robot.radius_m).is_some() || !inside(&w, p) {
                continue;
            }
            let pose = Pose::new(p.x, p.y, heading);
            let mut img = if a.floor_patches > 0 || a.whole_floor > 0.0 {
                let patches = FloorPatches {
                    max: a.floor_patches,
                    whole_floor_p: a.whole_floor,
                    ..FloorPatches::default()
                };
                r.render(&patches.apply(&w, pose, &mut rng), pose)
            } else {
                r.render(&w, pose)
            };
            if a.vary_appearance {
                Appearance {
                    brightness: 0.6 + 0.8 * rng.uniform(),
                    temperature_shift_k: -2000.0 + 4000.0 * rng.uniform(),
                    noise_sigma: 6.0 * rng.uniform(),
                }
                .apply(&mut img.rgb, rng.next_u64());
            }
            let name = format!("{n:06}.png");
            Canvas::from_rgb(img.width, img.height, img.rgb)
                .save_png(a.out.join("images").join(&name))?;
            Canvas::from_mask(img.width, img.height, &img.mask)
                .save_png(a.out.join("masks").join(&name))?;
            index.push_str(&format!(
                "images/{name},masks/{name},{},{:.3},{:.3},{:.4}\n",
                w.name, pose.x, pose.y, pose.theta
            ));
            made += 1;
            n += 1;
            bar.update(n as f64 / total as f64, &format!("{n}/{total} frames"));
        }
    }
    bar.finish("");
    pixelnav_sim::teach::write_atomically(&a.out.join("index.csv"), index.as_bytes())?;
    println!("{n} frames -> {}", a.out.display());
    Ok(())
}

/// Inside the free space: rays in every direction hit a surface (outside a closed outline some
/// escape).
fn inside(w: &World, p: pixelnav_sim::geometry::Vec2) -> bool {
    use pixelnav_sim::geometry::{Vec2, ray_segment};
    (0..16).all(|i| {
        let dir = Vec2::new(1.0, 0.0).rotate(i as f64 * std::f64::consts::TAU / 16.0);
        w.segments
            .iter()
            .any(|s| ray_segment(p, dir, s.a, s.b).is_some())
    })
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
            frame_out,
            mask_out,
            brightness,
            temperature,
            noise,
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
            let mut img = r.render(&w, pose);
            pixelnav_sim::appearance::Appearance {
                brightness,
                temperature_shift_k: temperature,
                noise_sigma: noise,
            }
            .apply(&mut img.rgb, 1);
            let frame = Canvas::from_rgb(img.width, img.height, img.rgb.clone());
            let mask = Canvas::from_mask(img.width, img.height, &img.mask);
            Canvas::hstack(&[&frame, &mask], 8).save_png(&out)?;
            if let Some(p) = frame_out {
                frame.save_png(p)?;
            }
            if let Some(p) = mask_out {
                mask.save_png(p)?;
            }
            println!("{}", out.display());
            Ok(())
        }
        SimCommand::Teach(a) => teach_cmd(a),
        SimCommand::Dataset(a) => dataset(a),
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
