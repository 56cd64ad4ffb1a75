//! The `sim` service: stands in for camera and base. Each step it renders the camera frame,
//! publishes it with its trace exactly as a camera driver would, publishes the ground truth
//! (traversability mask, pose, contacts) and odometry, then executes the freshest command for one
//! control period. Without a fresh command the base stops (the watchdog).
//!
//! In lockstep mode (the default for evaluation) the world waits for the command derived from the
//! frame it just published, so results do not depend on how fast this machine is; in real-time
//! mode it runs at the control rate and late commands are simply missed.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use pixelnav_bus::{Bus, HeartbeatPublisher, Source, WaitResult, wait_until};
use pixelnav_config::RobotConfig;
use pixelnav_types::{
    Command, FrameHeader, MaskHeader, Odometry, PipelineName, SimTruth, Stage, Trace, mask_source,
    monotonic_ns, service_state, topics,
};
use serde::Deserialize;

use crate::appearance::{Appearance, SplitMix64};
use crate::episode::{Action, Episode, EpisodeConfig, NavigationSample, Outcome};
use crate::physics::{BaseState, Physics, integrate};
use crate::render::{Pose, Rendered, Renderer, VISIBLE_MIN_PIXELS};
use crate::teach::write_atomically;
use crate::world::World;

#[derive(clap::Args, Debug, Clone)]
pub struct SimArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    /// World file (TOML).
    #[arg(long)]
    pub world: PathBuf,
    /// Name of one of the world's perturbations to add ("none" for none).
    #[arg(long)]
    pub perturbation: Option<String>,
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    /// Simulator settings (TOML with [sim] and [episode] tables).
    #[arg(long)]
    pub settings: Option<PathBuf>,
    /// Score the run as an evaluation episode, write the result here and exit when it ends.
    #[arg(long)]
    pub episode_out: Option<PathBuf>,
    /// Overrides [sim].seed.
    #[arg(long)]
    pub seed: Option<u64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSettings {
    /// Wait for the command of each frame before advancing (deterministic evaluation).
    pub lockstep: bool,
    /// Lockstep: a step takes at least this much wall time, so that stages running at their own
    /// rate (features, localization) see the world move at its real speed; 0 = as fast as the
    /// pipeline answers.
    pub min_step_wall_s: f64,
    /// Lockstep: how long a step waits for its command before the watchdog stops the base.
    pub step_timeout_s: f64,
    /// Lockstep: how long to wait for the pipeline's first command.
    pub startup_timeout_s: f64,
    /// Publish the ground-truth mask on the `mask` topic too (the upper-bound baseline, with no
    /// traversability service running).
    pub truth_as_mask: bool,
    pub appearance: Appearance,
    /// Standard deviation of the start position (lateral and along the route), metres.
    pub start_jitter_m: f64,
    /// Standard deviation of the start heading, degrees.
    pub start_jitter_deg: f64,
    pub seed: u64,
    /// Wheel odometry error: relative scale error and heading drift per metre.
    pub odometry_scale_error: f64,
    pub odometry_yaw_drift_rad_per_m: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            lockstep: true,
            min_step_wall_s: 0.0,
            step_timeout_s: 2.0,
            startup_timeout_s: 300.0,
            truth_as_mask: false,
            appearance: Appearance::default(),
            start_jitter_m: 0.0,
            start_jitter_deg: 0.0,
            seed: 1,
            odometry_scale_error: 0.0,
            odometry_yaw_drift_rad_per_m: 0.0,
        }
    }
}

pub fn load_settings(path: Option<&PathBuf>) -> Result<(SimSettings, EpisodeConfig)> {
    match path {
        None => Ok((SimSettings::default(), EpisodeConfig::default())),
        Some(p) => Ok((
            pixelnav_config::load_section(p, "sim")?,
            pixelnav_config::load_section(p, "episode")?,
        )),
    }
}

/// The start pose of a run: the route's start, jittered.
pub fn start_pose(world: &World, s: &SimSettings, seed: u64) -> Pose {
    let (p, heading) = world.route.start();
    let mut rng = SplitMix64(seed ^ 0x5151);
    let along = s.start_jitter_m * rng.gaussian();
    let lateral = s.start_jitter_m * rng.gaussian();
    let base = Pose::new(p.x, p.y, heading);
    let q = base.to_world(crate::geometry::Vec2::new(along.max(0.0), lateral));
    let th = heading + s.start_jitter_deg.to_radians() * rng.gaussian();
    Pose::new(q.x, q.y, th)
}

pub fn run(args: SimArgs) -> Result<()> {
    let robot = RobotConfig::load(&args.robot)?;
    let (mut settings, episode_cfg) = load_settings(args.settings.as_ref())?;
    if let Some(seed) = args.seed {
        settings.seed = seed;
    }
    let mut world = World::load(&args.world)?;
    let perturbation = args.perturbation.clone().filter(|p| p != "none");
    if let Some(p) = &perturbation {
        world = world.with_perturbation(p).map_err(anyhow::Error::msg)?;
    }
    let renderer = Renderer::new(robot.camera).map_err(anyhow::Error::msg)?;
    let k = robot.camera.intrinsics;
    let (w, h) = (k.width, k.height);
    let pixels = w as usize * h as usize;

    let pipeline = PipelineName::new(&args.pipeline)?;
    let bus = Bus::open(&pipeline, "sim")?;
    let frame_pub = bus.slice_publisher(&topics::FRAME, pixels * 3)?;
    let truth_mask_pub = bus.slice_publisher(&topics::MASK_TRUTH, pixels)?;
    let mask_pub = if settings.truth_as_mask {
        Some(bus.slice_publisher(&topics::MASK, pixels)?)
    } else {
        None
    };
    let truth_pub = bus.publisher(&topics::SIM_TRUTH)?;
    let odom_pub = bus.publisher(&topics::ODOMETRY)?;
    let commands = bus.subscriber(&topics::COMMAND)?;
    let mut heartbeat = HeartbeatPublisher::new(&bus, "sim", Duration::from_millis(250))?;
    heartbeat.beat(service_state::READY, 0)?;

    let dt = robot.control_period_s;
    let mut physics = Physics::new(robot.radius_m, robot.limits);
    let mut state = BaseState {
        pose: start_pose(&world, &settings, settings.seed),
        ..BaseState::default()
    };
    if let Some(o) = world.collides(state.pose.position(), robot.radius_m) {
        bail!(
            "the start pose {:?} touches {:?}; reduce start_jitter_m",
            state.pose,
            world.object(o).map(|o| o.name.as_str()).unwrap_or("?")
        );
    }
    let mut episode = args.episode_out.as_ref().map(|_| {
        Episode::new(
            episode_cfg,
            &world,
            perturbation.clone(),
            robot.limits.v_max,
        )
    });
    // What the pipeline believes, recorded beside the true path (only for a scored episode).
    let beliefs = match episode {
        Some(_) => Some((
            bus.subscriber(&topics::SUBGOAL)?,
            bus.subscriber(&topics::SUBGOAL_PIXEL)?,
        )),
        None => None,
    };
    let (mut last_subgoal, mut last_pixel) = (None, None);
    let mut odom = Pose::default();
    let mut placed = 0u32;
    let mut odom_rng = SplitMix64(settings.seed ^ 0x0d0d);
    let mut img = Rendered::default();
    let mut latest: Option<Command> = None;
    let mut sim_time = 0.0;
    let mut collisions = 0u32;
    let mut last_collision = (0u32, false);
    let mut got_first_command = false;
    let mut episode_start: Option<f64> = None;
    let timeout = robot.command_timeout();
    let mut next_tick = Instant::now();
    let sources: [&dyn Source; 1] = [&commands];

    let mut frame_id = 0u64;
    let outcome = 'run: loop {
        renderer.render_into(&world, state.pose, &mut img);
        settings
            .appearance
            .apply(&mut img.rgb, settings.seed ^ frame_id.wrapping_mul(0x9E37));
        let capture = monotonic_ns();
        let mut trace = Trace::new(frame_id, capture);
        trace.push(Stage::Camera, capture, monotonic_ns());
        frame_pub.send_copy(FrameHeader::rgb8(trace, 0, w, h), &img.rgb)?;
        let mask_header = MaskHeader {
            trace: trace.derive(Stage::Simulator, capture, monotonic_ns()),
            width: w,
            height: h,
            threshold: 1.0,
            source: mask_source::GROUND_TRUTH,
        };
        truth_mask_pub.send_copy(mask_header, &img.mask)?;
        if let Some(p) = &mask_pub {
            p.send_copy(mask_header, &img.mask)?;
        }
        let watchdog_stopped = latest.is_none() && got_first_command;
        truth_pub.send(SimTruth {
            trace,
            x: state.pose.x as f32,
            y: state.pose.y as f32,
            theta: state.pose.theta as f32,
            v: state.v as f32,
            w: state.w as f32,
            sim_time_s: sim_time as f32,
            collisions,
            last_collision_object: last_collision.0,
            last_collision_visible: last_collision.1,
            watchdog_stopped,
            _reserved: [0; 6],
        })?;
        odom_pub.send(Odometry {
            trace,
            x: odom.x as f32,
            y: odom.y as f32,
            theta: odom.theta as f32,
            v: state.v as f32,
            w: state.w as f32,
            placed,
        })?;

        // The command for this step. Lockstep wants this frame's command; in real time the last
        // command holds until its deadline (the base's watchdog).
        if settings.lockstep {
            latest = None;
        }
        let drain = |latest: &mut Option<Command>| -> Result<()> {
            while let Some(c) = commands.receive()? {
                *latest = Some(*c.payload());
            }
            Ok(())
        };
        if settings.lockstep {
            let limit = if got_first_command {
                Duration::from_secs_f64(settings.step_timeout_s)
            } else {
                Duration::from_secs_f64(settings.startup_timeout_s)
            };
            let started = Instant::now();
            loop {
                // Wait in slices of a second so that a pipeline that came up late, and missed the
                // frame, gets it again.
                let slice = limit
                    .saturating_sub(started.elapsed())
                    .min(Duration::from_secs(1));
                let r = wait_until(&sources, slice, || -> Result<bool> {
                    drain(&mut latest)?;
                    heartbeat.beat_if_due(frame_pub.sent())?;
                    Ok(latest.is_some_and(|c| c.trace.frame_id >= frame_id))
                })?;
                match r {
                    WaitResult::Ready => break,
                    WaitResult::Shutdown => break 'run Outcome::Aborted,
                    WaitResult::TimedOut if started.elapsed() >= limit => {
                        if !got_first_command {
                            bail!(
                                "no command arrived within {:.0} s of the first frame: is the \
                                 pipeline '{}' running?",
                                settings.startup_timeout_s,
                                args.pipeline
                            );
                        }
                        latest = None;
                        break;
                    }
                    WaitResult::TimedOut => {
                        frame_pub.send_copy(FrameHeader::rgb8(trace, 0, w, h), &img.rgb)?;
                        if let Some(p) = &mask_pub {
                            p.send_copy(mask_header, &img.mask)?;
                        }
                    }
                }
            }
            if latest.is_some_and(|c| c.trace.frame_id < frame_id) {
                latest = None;
            }
            // Pace: no faster than min_step_wall_s per step.
            next_tick += Duration::from_secs_f64(settings.min_step_wall_s);
            let now = Instant::now();
            if next_tick > now {
                std::thread::sleep(next_tick - now);
            } else {
                next_tick = now;
            }
        } else {
            next_tick += Duration::from_secs_f64(dt);
            let wait = next_tick.saturating_duration_since(Instant::now());
            let r = wait_until(&sources, wait, || -> Result<bool> {
                heartbeat.beat_if_due(frame_pub.sent())?;
                Ok(false)
            })?;
            if r == WaitResult::Shutdown {
                break 'run Outcome::Aborted;
            }
            drain(&mut latest)?;
            let now = monotonic_ns();
            latest = latest.filter(|c| c.executable_at(now, timeout.as_nanos() as u64));
        }
        if latest.is_some() {
            got_first_command = true;
        }
        heartbeat.beat_if_due(frame_pub.sent())?;

        let (v_cmd, w_cmd, idle) = match latest {
            Some(c) => (c.v as f64, c.w as f64, c.idle),
            None => (0.0, 0.0, true),
        };
        let before = state.pose;
        let step = physics.step(&world, &mut state, v_cmd, w_cmd, dt);
        sim_time += dt;
        let contact = step.new_contact.then(|| {
            let id = step.contact.expect("a new contact has an object");
            // What the camera saw when the base hit: the frame rendered before this step.
            (id, img.is_visible(id, VISIBLE_MIN_PIXELS))
        });
        if let Some(c) = contact {
            collisions += 1;
            last_collision = c;
        }
        // Wheel odometry: the executed motion with a scale error and heading drift.
        let moved = before.to_local(state.pose.position()).norm();
        let scale = 1.0 + settings.odometry_scale_error;
        odom = integrate(odom, state.v * scale, state.w, dt);
        odom.theta += settings.odometry_yaw_drift_rad_per_m * moved * odom_rng.gaussian();

        let idle = idle || (v_cmd.abs() < episode_cfg.idle_v && w_cmd.abs() < episode_cfg.idle_w);
        // The episode starts with the pipeline's first motion: warming up is not a freeze.
        if !idle && episode_start.is_none() {
            episode_start = Some(sim_time - dt);
        }
        if let Some((subgoals, pixels)) = &beliefs {
            while let Some(m) = subgoals.receive()? {
                last_subgoal = Some(*m.payload());
            }
            while let Some(m) = pixels.receive()? {
                last_pixel = Some(*m.payload());
            }
        }
        if let (Some(ep), Some(t0)) = (episode.as_mut(), episode_start) {
            ep.note_navigation(navigation_sample(
                sim_time - t0,
                last_subgoal.as_ref(),
                last_pixel.as_ref(),
            ));
            match ep.step(
                &world,
                robot.radius_m,
                sim_time - t0,
                state.pose,
                idle,
                contact,
            ) {
                Action::Continue => {}
                Action::Intervene(p) => {
                    placed += 1;
                    state = BaseState {
                        pose: p,
                        ..BaseState::default()
                    };
                    physics.reset_contact();
                }
                Action::End(o) => break 'run o,
            }
        }
        frame_id += 1;
    };

    if let (Some(ep), Some(path)) = (episode, args.episode_out.as_ref()) {
        let result = ep.finish(outcome);
        let json = serde_json::to_vec_pretty(&result)?;
        write_atomically(path, &json).with_context(|| format!("write {}", path.display()))?;
        eprintln!(
            "sim: episode ended: {:?} after {:.1} s, {} collisions, {} freezes",
            result.outcome,
            result.time_s,
            result.direct_collisions + result.indirect_collisions,
            result.freezes
        );
    }
    heartbeat.beat(service_state::STOPPING, frame_pub.sent())?;
    Ok(())
}

fn navigation_sample(
    t: f64,
    subgoal: Option<&pixelnav_types::Subgoal>,
    pixel: Option<&pixelnav_types::SubgoalPixel>,
) -> NavigationSample {
    NavigationSample {
        t,
        localized_node: subgoal.map(|s| s.localized_node),
        subgoal_node: subgoal.map(|s| s.subgoal_node),
        confidence: subgoal.map(|s| s.confidence),
        pixel_status: pixel.map(|p| pixelnav_types::subgoal_pixel_status::name(p.status).into()),
        alpha: pixel.map(|p| p.alpha),
        steer: pixel.and_then(|p| p.steer_rad()),
        bearing: pixel.and_then(|p| p.bearing_pull()).map(|(_, b)| b),
        bearing_node: pixel.and_then(|p| p.bearing_pull()).map(|(n, _)| n),
        pixel: pixel.filter(|p| p.valid).map(|p| [p.u, p.v]),
    }
}
