//! The `subgoal` service: on every frame's features, the relative yaw to the current subgoal
//! image (its features cached in the graph) and the subgoal pixel in the newest mask.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use pixelnav_bus::{Bus, EventLoop, Flow, HeartbeatPublisher, Source};
use pixelnav_config::RobotConfig;
use pixelnav_graph::{Graph, shortest_path};
use pixelnav_types::{
    PipelineName, Stage, Subgoal, SubgoalPixel, monotonic_ns, service_state, subgoal_pixel_status,
    topics,
};

use crate::{
    BearingHold, Features, FloorView, Side, SubgoalConfig, YawStatus, bearing_nodes, bearing_pull,
    choose_pixel, detour_side, relative_yaw,
};

#[derive(clap::Args, Debug, Clone)]
pub struct SubgoalArgs {
    #[arg(long, default_value = "default")]
    pub pipeline: String,
    #[arg(long)]
    pub graph: PathBuf,
    #[arg(long, default_value = "config/robot.toml")]
    pub robot: PathBuf,
    #[arg(long, default_value = "config/method.toml")]
    pub method: PathBuf,
}

pub fn load_config(path: &PathBuf) -> Result<SubgoalConfig> {
    Ok(pixelnav_config::load_validated(path)?)
}

pub fn run(args: SubgoalArgs) -> Result<()> {
    let cfg = load_config(&args.method)?;
    let robot = RobotConfig::load(&args.robot)?;
    let graph = Graph::load(&args.graph)?;
    if !graph.has_features() {
        anyhow::bail!(
            "{}: the graph has no node features; rebuild it without --no-features",
            args.graph.display()
        );
    }
    let dim = graph.meta.descriptor_dim;
    // Node descriptors are decoded once per node: node -> (points, descriptors).
    type NodeCache = std::collections::HashMap<u32, (Vec<(f64, f64)>, Vec<f32>)>;
    let mut cache: NodeCache = NodeCache::new();
    let bus = Bus::open(&PipelineName::new(&args.pipeline)?, "subgoal")?;
    let features = bus.slice_subscriber(&topics::FEATURES)?;
    let masks = bus.slice_subscriber(&topics::MASK)?;
    let subgoals = bus.subscriber(&topics::SUBGOAL)?;
    let pixels = bus.publisher(&topics::SUBGOAL_PIXEL)?;
    let mut heartbeat = HeartbeatPublisher::new(&bus, "subgoal", Duration::from_millis(250))?;
    heartbeat.beat(service_state::READY, 0)?;
    let mut last_subgoal: Option<Subgoal> = None;
    // The last good steering angle: (angle, capture time, odometry heading then).
    let mut held_alpha: Option<(f64, u64, Option<f64>)> = None;
    // The heading the base reports, to turn a held angle by the turn made since it was measured.
    let odometry = bus.subscriber(&topics::ODOMETRY)?;
    let mut heading: Option<f64> = None;
    let mut position: Option<(f64, f64)> = None;
    let mut bearing_hold = BearingHold::default();
    let mut placed = 0u32;
    // The side of the detour in progress, kept until the way along alpha is open again.
    let mut detour: Option<Side> = None;
    let hold_ns = (cfg.hold_alpha_s * 1e9) as u64;
    let mut last_mask: Option<(u32, u32, Vec<u8>)> = None;
    let sources: [&dyn Source; 3] = [&features, &masks, &subgoals];
    EventLoop::new()
        .tick(Duration::from_millis(250))
        .run(&sources, |_| -> Result<Flow> {
            while let Some(s) = subgoals.receive()? {
                last_subgoal = Some(*s.payload());
            }
            while let Some(o) = odometry.receive()? {
                let o = o.payload();
                if o.placed != placed {
                    // Placed by hand: a held angle belongs to the old place.
                    (placed, held_alpha) = (o.placed, None);
                    bearing_hold = BearingHold::default();
                }
                heading = Some(o.theta as f64);
                position = Some((o.x as f64, o.y as f64));
            }
            if let Some((m, _)) = masks.latest()? {
                let h = m.user_header();
                last_mask = Some((h.width, h.height, m.payload().to_vec()));
            }
            let Some((f, _)) = features.latest()? else {
                heartbeat.beat_if_due(pixels.sent())?;
                return Ok(Flow::Continue);
            };
            let received = monotonic_ns();
            let fh = *f.user_header();
            let mut out = SubgoalPixel::default();
            match (&last_subgoal, &last_mask) {
                (None, _) => out.status = subgoal_pixel_status::NO_SUBGOAL,
                (Some(s), _) if s.goal_reached => {
                    out.status = subgoal_pixel_status::GOAL_REACHED;
                    out.goal_reached = true;
                }
                (Some(s), _) if s.subgoal_node as usize >= graph.len() => {
                    out.status = subgoal_pixel_status::NO_SUBGOAL
                }
                (Some(_), None) => out.status = subgoal_pixel_status::EMPTY_MASK,
                (Some(s), Some((mw, mh, mask))) => {
                    let pts: Vec<(f64, f64)> = f
                        .payload()
                        .iter()
                        .map(|p| (p.x as f64, p.y as f64))
                        .collect();
                    let fd = fh.descriptor_dim as usize;
                    let desc: Vec<f32> = f
                        .payload()
                        .iter()
                        .flat_map(|p| p.descriptor[..fd].iter().copied())
                        .collect();
                    let k = robot
                        .camera
                        .intrinsics
                        .scaled(fh.image_width, fh.image_height);
                    // The subgoal node first; if its image cannot be matched, nodes on the path
                    // back toward the robot (more overlap), up to `fallback_nodes` of them.
                    let mut candidates = vec![s.subgoal_node];
                    if cfg.fallback_nodes > 0
                        && let Some(path) = shortest_path(
                            &graph,
                            s.localized_node as usize,
                            s.subgoal_node as usize,
                        )
                    {
                        candidates
                            .extend(path.iter().rev().skip(1).take(cfg.fallback_nodes).copied());
                    }
                    let mut node = s.subgoal_node;
                    let mut yaw = None;
                    let mut yaw_to = |c: u32| {
                        let (sub_pts, sub_desc) = cache.entry(c).or_insert_with(|| {
                            let nf = &graph.features[c as usize];
                            (
                                nf.keypoints
                                    .iter()
                                    .map(|k| (k[0] as f64, k[1] as f64))
                                    .collect(),
                                nf.descriptors_f32(dim),
                            )
                        });
                        relative_yaw(
                            &k,
                            &Features {
                                points: &pts,
                                descriptors: &desc,
                                dim: fd,
                            },
                            &Features {
                                points: sub_pts,
                                descriptors: sub_desc,
                                dim,
                            },
                            &cfg,
                        )
                    };
                    for c in candidates {
                        let y = yaw_to(c);
                        let ok = y.status == YawStatus::Ok;
                        if yaw.is_none() || ok {
                            (node, yaw) = (c, Some(y));
                        }
                        if ok {
                            break;
                        }
                    }
                    let mut yaw = yaw.expect("at least the subgoal node was tried");
                    let pull = bearing_pull(
                        &cfg,
                        &yaw,
                        node,
                        bearing_hold.allows(&cfg, position),
                        || {
                            shortest_path(&graph, s.localized_node as usize, s.goal_node as usize)
                                .map(|path| {
                                    bearing_nodes(
                                        &graph,
                                        &path,
                                        node,
                                        cfg.bearing_lookahead_m,
                                        cfg.bearing_tries,
                                    )
                                })
                                .unwrap_or_default()
                        },
                        |a| {
                            let y = yaw_to(a);
                            y.bearing.filter(|_| y.status == YawStatus::Ok)
                        },
                    );
                    yaw.bearing = pull.map(|(_, b)| b);
                    if let Some((a, b)) = pull {
                        (out.bearing_node, out.bearing) = (a, b as f32);
                    }
                    if cache.len() > 64 {
                        cache.clear();
                    }
                    out.subgoal_node = node;
                    out.matches = yaw.matches as u32;
                    out.inliers = yaw.inliers as u32;
                    out.alpha = yaw.alpha as f32;
                    out.status = match yaw.status {
                        YawStatus::Ok => subgoal_pixel_status::OK,
                        YawStatus::TooFewMatches => subgoal_pixel_status::TOO_FEW_MATCHES,
                        YawStatus::TooFewInliers => subgoal_pixel_status::TOO_FEW_INLIERS,
                    };
                    // Without a yaw now, the last one (if recent) still points the ray on the
                    // current mask; the status keeps reporting the failure.
                    let alpha = if yaw.status == YawStatus::Ok {
                        let steer = yaw.steering(&cfg);
                        held_alpha = Some((steer, fh.trace.capture_ns, heading));
                        Some(steer)
                    } else {
                        held_alpha
                            .filter(|(_, t, _)| fh.trace.capture_ns.saturating_sub(*t) <= hold_ns)
                            .map(|(a, _, then)| {
                                // Without odometry (then or now) the angle is held as it was.
                                let turned = match (heading, then) {
                                    (Some(now), Some(then)) => now - then,
                                    _ => 0.0,
                                };
                                a - turned.sin().atan2(turned.cos())
                            })
                    };
                    if let Some(alpha) = alpha {
                        out.steer = alpha as f32;
                        let km = robot.camera.intrinsics.scaled(*mw, *mh);
                        let view = FloorView {
                            mask,
                            width: *mw as usize,
                            height: *mh as usize,
                            k: &km,
                            camera_height_m: robot.camera.height_m,
                        };
                        match choose_pixel(&view, alpha, detour, &cfg) {
                            Some((c, chosen)) => {
                                detour = detour_side(alpha, chosen);
                                bearing_hold.record(detour.is_some(), position);
                                // Report the pixel in the camera's resolution.
                                let sx = robot.camera.intrinsics.width as f64 / *mw as f64;
                                let sy = robot.camera.intrinsics.height as f64 / *mh as f64;
                                out.u = (c.u * sx) as f32;
                                out.v = (c.v * sy) as f32;
                                out.valid = true;
                            }
                            None => out.status = subgoal_pixel_status::EMPTY_MASK,
                        }
                    }
                }
            }
            out.trace = fh.trace.derive(Stage::Subgoal, received, monotonic_ns());
            pixels.send(out)?;
            heartbeat.beat_if_due(pixels.sent())?;
            Ok(Flow::Continue)
        })?;
    heartbeat.beat(service_state::STOPPING, pixels.sent())?;
    Ok(())
}
