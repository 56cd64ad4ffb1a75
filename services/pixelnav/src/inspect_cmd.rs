//! `pixelnav inspect ...`: every stage on plain image files, with a picture and numbers.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use pixelnav_camera::GroundCamera;
use pixelnav_config::RobotConfig;
use pixelnav_config::load_validated;
use pixelnav_controller::ControllerConfig;
use pixelnav_draw::{Canvas, TopView};
use pixelnav_features::FeaturesConfig;
use pixelnav_traversability::TraversabilityConfig;
use serde_json::json;

#[derive(Subcommand)]
pub enum InspectCommand {
    /// The traversability mask over the image (the paper's Fig. 2), the traversable fraction, and
    /// the IoU against a ground-truth mask if given.
    Traversability(TraversabilityArgs),
    /// The graph nodes that look most like the image: scores and thumbnails.
    Localize(LocalizeArgs),
    /// Contour points, their IPM back-projection (top view), sampled MPPI rollouts and the chosen
    /// trajectory, in the image and in the top view.
    Controller(ControllerArgs),
    /// Keypoints and matches of two images, the essential matrix, the relative rotation and yaw.
    ///
    /// Yaw sign: the rotation of the camera of IMAGE_B relative to that of IMAGE_A about the
    /// vertical axis, in degrees; POSITIVE means B is turned to the LEFT of A (counter-clockwise
    /// seen from above), i.e. a robot at A turns left by that much to face like B. Rotation and
    /// translation follow OpenCV: x_B = R x_A + t, camera axes x right, y down, z forward.
    Match(MatchArgs),
    /// The mask, the ray at the relative yaw alpha, the traced segment and the chosen subgoal
    /// pixel (the paper's Fig. 3): the service's subgoal stage, with the subgoal image as its
    /// only node (no route ahead for the bearing, no fallback nodes, no odometry).
    Subgoal(SubgoalArgs),
}

#[derive(clap::Args)]
pub struct SubgoalArgs {
    /// The current view.
    image: PathBuf,
    /// The subgoal node's image.
    subgoal_image: PathBuf,
    /// A traversability mask of IMAGE (white = traversable) instead of running the model.
    #[arg(long)]
    mask: Option<PathBuf>,
    #[command(flatten)]
    intrinsics: Intrinsics,
    #[command(flatten)]
    common: Common,
}

#[derive(clap::Args)]
pub struct TraversabilityArgs {
    image: PathBuf,
    /// Ground-truth mask (white = traversable), same size as the image.
    #[arg(long)]
    gt: Option<PathBuf>,
    /// A learned head (`pixelnav traversability learn`): selects mode `learned` unless --mode.
    #[arg(long)]
    model: Option<PathBuf>,
    /// network, learned or fused (default: the method file's).
    #[arg(long, value_enum)]
    mode: Option<pixelnav_traversability::Mode>,
    /// Write the binary mask (white = traversable, the image's size) here.
    #[arg(long)]
    mask_out: Option<PathBuf>,
    /// Write the image the network sees (the level view of a tilted camera, see
    /// `level_camera`) here, with its traversable pixels tinted.
    #[arg(long)]
    level_out: Option<PathBuf>,
    #[command(flatten)]
    common: Common,
}

#[derive(clap::Args)]
pub struct LocalizeArgs {
    image: PathBuf,
    #[arg(long)]
    graph: PathBuf,
    /// How many nodes to show.
    #[arg(long, default_value_t = 5)]
    top: usize,
    #[command(flatten)]
    common: Common,
}

#[derive(clap::Args)]
pub struct Intrinsics {
    /// Focal length x, pixels of the input images (default: the robot's camera scaled to them).
    #[arg(long)]
    fx: Option<f64>,
    #[arg(long)]
    fy: Option<f64>,
    #[arg(long)]
    cx: Option<f64>,
    #[arg(long)]
    cy: Option<f64>,
}

impl Intrinsics {
    /// The intrinsics for an image of this size: given on the command line (all four), or the
    /// robot's camera scaled to the image.
    fn resolve(&self, robot: &RobotConfig, w: u32, h: u32) -> Result<pixelnav_camera::Intrinsics> {
        match (self.fx, self.fy, self.cx, self.cy) {
            (Some(fx), Some(fy), Some(cx), Some(cy)) => {
                let k = pixelnav_camera::Intrinsics {
                    width: w,
                    height: h,
                    fx,
                    fy,
                    cx,
                    cy,
                    distortion: [0.0; 5],
                };
                k.check()?;
                Ok(k)
            }
            (None, None, None, None) => Ok(robot.camera.intrinsics.scaled(w, h)),
            _ => bail!("give all of --fx --fy --cx --cy, or none (the robot's camera is used)"),
        }
    }
}

#[derive(clap::Args)]
pub struct MatchArgs {
    image_a: PathBuf,
    image_b: PathBuf,
    #[command(flatten)]
    intrinsics: Intrinsics,
    #[command(flatten)]
    common: Common,
}

#[derive(clap::Args)]
pub struct Common {
    /// Where to write the picture.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    #[arg(long, default_value = "config/robot.toml")]
    robot: PathBuf,
    #[arg(long, default_value = "config/method.toml")]
    method: PathBuf,
}

#[derive(clap::Args)]
pub struct ControllerArgs {
    image: PathBuf,
    /// Subgoal pixel, in the image's pixels.
    #[arg(long, value_name = "U,V")]
    subgoal: String,
    /// A traversability mask (white = traversable) instead of running the model.
    #[arg(long)]
    mask: Option<PathBuf>,
    /// Solves before reporting (a running controller is warm-started by its previous solve).
    #[arg(long, default_value_t = 10)]
    solves: usize,
    #[command(flatten)]
    common: Common,
}

pub fn run(cmd: InspectCommand) -> Result<()> {
    match cmd {
        InspectCommand::Controller(a) => controller(a),
        InspectCommand::Traversability(a) => traversability_cmd(a),
        InspectCommand::Localize(a) => localize_cmd(a),
        InspectCommand::Match(a) => match_cmd(a),
        InspectCommand::Subgoal(a) => subgoal_cmd(a),
    }
}

fn parse_pair(s: &str, what: &str) -> Result<(f64, f64)> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("{what} {s:?}: expected two numbers like 160,150"))?;
    match v.as_slice() {
        [a, b] => Ok((*a, *b)),
        _ => bail!("{what} {s:?}: expected two numbers like 160,150"),
    }
}

/// The robot's camera at the size of `img`, so that any image size works.
pub fn camera_for(robot: &RobotConfig, img: &Canvas) -> GroundCamera {
    let mut cam = robot.camera;
    cam.intrinsics = cam.intrinsics.scaled(img.width, img.height);
    cam
}

/// A binary mask for `img` of `robot`'s camera: the given file (same size required) or the
/// traversability model.
pub fn mask_for(
    img: &Canvas,
    mask: Option<&Path>,
    method: &Path,
    robot: &RobotConfig,
) -> Result<Vec<u8>> {
    match mask {
        Some(p) => truth_mask(img, p),
        None => {
            let cfg = load_validated::<TraversabilityConfig>(method)?;
            Ok(estimated_mask(img, cfg, robot)?.0)
        }
    }
}

/// A mask file for `img` (white = traversable), 1 = traversable per pixel.
pub fn truth_mask(img: &Canvas, p: &Path) -> Result<Vec<u8>> {
    let m = Canvas::load(p)?;
    if (m.width, m.height) != (img.width, img.height) {
        bail!(
            "{}: mask is {}x{}, the image {}x{}: they must be the same size",
            p.display(),
            m.width,
            m.height,
            img.width,
            img.height
        );
    }
    Ok(m.rgb
        .chunks_exact(3)
        .map(|px| (px[0] > 127) as u8)
        .collect())
}

/// The mask of the configured estimator (network, learned head or both) for an image of
/// `robot`'s camera, and its threshold.
fn estimated_mask(
    img: &Canvas,
    cfg: TraversabilityConfig,
    robot: &RobotConfig,
) -> Result<(Vec<u8>, f32)> {
    pixelnav_inference::runtime::ensure(cfg.inference.library.as_deref())?;
    let mut est = pixelnav_traversability::Estimator::new(cfg)?.with_camera(robot.camera);
    let mask = est.mask(&img.rgb, img.width as usize, img.height as usize)?;
    Ok((mask, est.threshold()))
}

/// The network's input and output before they are mapped back to the camera's pixels.
fn level_picture(img: &Canvas, cfg: TraversabilityConfig, robot: &RobotConfig) -> Result<Canvas> {
    use pixelnav_traversability::Estimator;
    let (w, h) = (img.width as usize, img.height as usize);
    let seen = Estimator::new(cfg.clone())?
        .with_camera(robot.camera)
        .network_input(&img.rgb, w, h);
    // What the network sees goes through an estimator without a camera: as it is.
    let mask = Estimator::new(cfg)?.mask(&seen, w, h)?;
    let mut seen = Canvas::from_rgb(img.width, img.height, seen);
    seen.overlay_mask(&mask, pixelnav_draw::GREEN, 0.45);
    Ok(seen)
}

fn emit(common: &Common, picture: Option<Canvas>, report: serde_json::Value) -> Result<()> {
    if let (Some(p), Some(c)) = (&common.out, picture) {
        c.save_png(p)?;
    }
    if common.json {
        println!("{report}");
    } else {
        println!("{}", serde_json::to_string_pretty(&report)?);
        if let Some(p) = &common.out {
            println!("picture: {}", p.display());
        }
    }
    Ok(())
}

fn controller(a: ControllerArgs) -> Result<()> {
    use pixelnav_controller::{PlanInput, Planner};
    let robot = RobotConfig::load(&a.common.robot)?;
    let cfg = load_validated::<ControllerConfig>(&a.common.method)?;
    let img = Canvas::load(&a.image)?;
    let (w, h) = (img.width as usize, img.height as usize);
    let mask = mask_for(&img, a.mask.as_deref(), &a.common.method, &robot)?;
    let (su, sv) = parse_pair(&a.subgoal, "--subgoal")?;
    let cam = camera_for(&robot, &img);
    let mut planner = Planner::for_robot(
        cfg,
        &RobotConfig {
            camera: cam,
            ..robot
        },
    )?;
    let mut plan = None;
    for i in 0..a.solves.max(1) {
        if i > 0 {
            planner.advance(0.0, 0.0, 0.0);
        }
        plan = Some(planner.plan(&PlanInput {
            mask: &mask,
            width: w,
            height: h,
            subgoal_px: Some((su as f32, sv as f32)),
            v0: 0.0,
            w0: 0.0,
            seed: 1,
        }));
    }
    let plan = plan.expect("at least one solve");
    let chosen = planner.mppi().path(planner.mppi().nominal());
    // The chosen rollout's cost, critic by critic (the fused kernel gives only the sum).
    let costs = planner.breakdown(&plan, &plan.solution.sequence);
    let samples = planner.mppi().sampled_paths(40);

    // Left: the image with mask, contour points, subgoal and the trajectories projected by P.
    let mut left = img.clone();
    left.overlay_mask(&mask, pixelnav_draw::GREEN, 0.35);
    let project = |p: &(f32, f32)| cam.project(p.0 as f64, p.1 as f64);
    for path in &samples {
        let pts: Vec<(f64, f64)> = path.iter().filter_map(project).collect();
        left.polyline(&pts, [180, 180, 255], 1);
    }
    let pts: Vec<(f64, f64)> = chosen.iter().filter_map(project).collect();
    left.polyline(&pts, pixelnav_draw::BLUE, 2);
    for (u, v) in &plan.obstacles.pixels {
        left.disk(*u as f64, *v as f64, 1.5, pixelnav_draw::RED);
    }
    left.cross(su, sv, 5.0, pixelnav_draw::YELLOW, 2);

    // Right: top view of the ground in the robot frame (x forward = up, y left = left).
    let reach = 6.0;
    let size = img.height.max(240);
    let (view, tw, th) = TopView::fit((-reach / 2.0, -0.5), (reach / 2.0, reach), size, 10);
    let mut top = Canvas::new(tw, th, pixelnav_draw::WHITE);
    // Robot frame (x, y) -> top-view axes (right = -y, up = x).
    let tp = |x: f64, y: f64| view.px(-y, x);
    for path in &samples {
        let pts: Vec<(f64, f64)> = path.iter().map(|p| tp(p.0 as f64, p.1 as f64)).collect();
        top.polyline(&pts, [180, 180, 255], 1);
    }
    let pts: Vec<(f64, f64)> = chosen.iter().map(|p| tp(p.0 as f64, p.1 as f64)).collect();
    top.polyline(&pts, pixelnav_draw::BLUE, 2);
    for (x, y) in &plan.obstacles.ground {
        let (px, py) = tp(*x as f64, *y as f64);
        top.disk(px, py, 2.0, pixelnav_draw::RED);
    }
    let (rx, ry) = tp(0.0, 0.0);
    top.circle(rx, ry, robot.radius_m * view.px_per_m, pixelnav_draw::BLACK);
    top.circle(
        rx,
        ry,
        cfg.cost.obstacles.r_safe_m * view.px_per_m,
        pixelnav_draw::GREY,
    );
    if let Some((gx, gy)) = cam.back_project(su, sv) {
        let (px, py) = tp(gx, gy);
        top.cross(px, py, 5.0, pixelnav_draw::ORANGE, 2);
    }
    let mut pic = Canvas::hstack(&[&left, &top], 6);
    pic.label(
        4,
        4,
        &format!(
            "v {:.2} m/s  w {:.2} rad/s  {} points",
            plan.v,
            plan.w,
            plan.obstacles.ground.len()
        ),
        pixelnav_draw::BLACK,
        [240, 240, 240],
        1,
    );
    let terms: Vec<String> = costs
        .terms()
        .iter()
        .map(|(name, c)| format!("{name} {c:.0}"))
        .collect();
    pic.label(
        4,
        16,
        &format!("cost {}", terms.join("  ")),
        pixelnav_draw::BLACK,
        [240, 240, 240],
        1,
    );
    let report = json!({
        "image": a.image.display().to_string(),
        "v": plan.v,
        "w": plan.w,
        "idle": plan.idle,
        "obstacle_points": plan.obstacles.ground.len(),
        "contour_pixels": plan.obstacles.contour_pixels,
        "min_cost": plan.solution.min_cost,
        "effective_samples": plan.solution.effective_samples,
        "cost": costs
            .terms()
            .iter()
            .map(|(name, c)| (name.to_string(), json!(c)))
            .chain([("total".to_string(), json!(costs.total()))])
            .collect::<serde_json::Map<_, _>>(),
        "trajectory": chosen.iter().map(|p| [p.0, p.1]).collect::<Vec<_>>(),
    });
    emit(&a.common, Some(pic), report)
}

/// Features of one image with the shipped extractor.
pub fn extractor(method: &Path) -> Result<pixelnav_features::Extractor> {
    let cfg = load_validated::<FeaturesConfig>(method)?;
    pixelnav_inference::runtime::ensure(cfg.inference.library.as_deref())?;
    Ok(pixelnav_features::Extractor::new(cfg)?)
}

/// Keypoint positions of one image, as the subgoal stage takes them.
fn points_of(f: &pixelnav_features::FrameFeatures) -> Vec<(f64, f64)> {
    f.keypoints
        .iter()
        .map(|k| (k.x as f64, k.y as f64))
        .collect()
}

/// Matches and pose between two feature sets: the subgoal stage's own two-view step (the
/// paper's with the method's additions), with the method's `[subgoal]` settings.
pub fn two_view(
    k: &pixelnav_camera::Intrinsics,
    fa: &pixelnav_features::FrameFeatures,
    fb: &pixelnav_features::FrameFeatures,
    method: &Path,
    robot: &RobotConfig,
) -> Result<pixelnav_subgoal::paper::TwoView> {
    let cfg = pixelnav_subgoal::load_config(method)?.for_robot(robot);
    let (pa, pb) = (points_of(fa), points_of(fb));
    // The pose in the level camera's frame, as the subgoal stage reads the yaw off it.
    let tv = pixelnav_subgoal::geometry::two_view(
        k,
        &pixelnav_subgoal::Features {
            points: &pa,
            descriptors: &fa.descriptors,
            dim: fa.dim,
        },
        &pixelnav_subgoal::Features {
            points: &pb,
            descriptors: &fb.descriptors,
            dim: fb.dim,
        },
        &cfg.at_keypoint_scale(fa.keypoint_scale as f64),
        None,
    );
    Ok(pixelnav_subgoal::geometry::levelled(
        tv,
        robot.camera.pitch_deg,
    ))
}

/// How `inspect match` names the model a pose came from.
fn model_name(model: pixelnav_twoview::Model) -> &'static str {
    match model {
        pixelnav_twoview::Model::Essential => "essential",
        pixelnav_twoview::Model::Rotation => "rotation",
    }
}

/// Two images of one camera (so of one size), for the commands that match them.
fn two_views(a: &Path, b: &Path) -> Result<(Canvas, Canvas)> {
    let (ia, ib) = (Canvas::load(a)?, Canvas::load(b)?);
    if (ia.width, ia.height) != (ib.width, ib.height) {
        bail!(
            "{} is {}x{} but {} is {}x{}: two views of one camera must have the same size",
            a.display(),
            ia.width,
            ia.height,
            b.display(),
            ib.width,
            ib.height
        );
    }
    Ok((ia, ib))
}

fn features_of(
    ex: &mut pixelnav_features::Extractor,
    img: &Canvas,
) -> Result<pixelnav_features::FrameFeatures> {
    Ok(ex.extract(&img.rgb, img.width as usize, img.height as usize)?)
}

fn match_cmd(a: MatchArgs) -> Result<()> {
    let robot = RobotConfig::load(&a.common.robot)?;
    let (ia, ib) = two_views(&a.image_a, &a.image_b)?;
    let k = a.intrinsics.resolve(&robot, ia.width, ia.height)?;
    let mut ex = extractor(&a.common.method)?;
    let (fa, fb) = (features_of(&mut ex, &ia)?, features_of(&mut ex, &ib)?);
    let pixelnav_subgoal::paper::TwoView { matches, pose } =
        two_view(&k, &fa, &fb, &a.common.method, &robot)?;
    let inlier = |i: usize| pose.as_ref().is_some_and(|p| p.inliers[i]);

    let mut pic = Canvas::hstack(&[&ia, &ib], 0);
    let off = ia.width as f64;
    for kp in &fa.keypoints {
        pic.disk(kp.x as f64, kp.y as f64, 1.5, pixelnav_draw::YELLOW);
    }
    for kp in &fb.keypoints {
        pic.disk(kp.x as f64 + off, kp.y as f64, 1.5, pixelnav_draw::YELLOW);
    }
    for (i, m) in matches.iter().enumerate() {
        let (pa, pb) = (fa.keypoints[m.a], fb.keypoints[m.b]);
        let col = if inlier(i) {
            pixelnav_draw::GREEN
        } else {
            pixelnav_draw::RED
        };
        pic.line(
            pa.x as f64,
            pa.y as f64,
            pb.x as f64 + off,
            pb.y as f64,
            col,
            1,
        );
    }
    let yaw_deg = pose.as_ref().map(|p| p.yaw.to_degrees());
    pic.label(
        4,
        4,
        &match &pose {
            Some(p) => format!(
                "yaw {:+.2} deg (B left of A > 0), {} inliers of {} matches, {}",
                p.yaw.to_degrees(),
                p.inlier_count,
                matches.len(),
                model_name(p.model)
            ),
            None => format!("no pose: {} matches", matches.len()),
        },
        pixelnav_draw::BLACK,
        [240, 240, 240],
        1,
    );
    let mat = |m: &nalgebra::Matrix3<f64>| {
        (0..3)
            .map(|r| (0..3).map(|c| m[(r, c)]).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    };
    let report = json!({
        "image_a": a.image_a.display().to_string(),
        "image_b": a.image_b.display().to_string(),
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
        "keypoints_a": fa.keypoints.len(),
        "keypoints_b": fb.keypoints.len(),
        "matches": matches.len(),
        "inliers": pose.as_ref().map(|p| p.inlier_count),
        "yaw_deg": yaw_deg,
        "yaw_convention": "rotation of B relative to A about the vertical axis; positive = B turned left (counter-clockwise from above)",
        "model": pose.as_ref().map(|p| model_name(p.model)),
        "essential": pose.as_ref().map(|p| mat(&p.essential)),
        "rotation": pose.as_ref().map(|p| mat(&p.rotation)),
        "translation": pose.as_ref().map(|p| [p.translation.x, p.translation.y, p.translation.z]),
        "points_a": matches.iter().map(|m| [fa.keypoints[m.a].x, fa.keypoints[m.a].y]).collect::<Vec<_>>(),
        "points_b": matches.iter().map(|m| [fb.keypoints[m.b].x, fb.keypoints[m.b].y]).collect::<Vec<_>>(),
    });
    emit(&a.common, Some(pic), report)
}

fn subgoal_cmd(a: SubgoalArgs) -> Result<()> {
    let robot = RobotConfig::load(&a.common.robot)?;
    let (img, sub) = two_views(&a.image, &a.subgoal_image)?;
    let k = a.intrinsics.resolve(&robot, img.width, img.height)?;
    let mask = mask_for(&img, a.mask.as_deref(), &a.common.method, &robot)?;
    let mut ex = extractor(&a.common.method)?;
    let (fa, fb) = (features_of(&mut ex, &img)?, features_of(&mut ex, &sub)?);
    let cfg = pixelnav_subgoal::load_config(&a.common.method)?.for_robot(&robot);
    // The stage the service runs, with the subgoal image as its one node and no odometry.
    let route = pixelnav_subgoal::OneImage {
        image: pixelnav_subgoal::NodeImage {
            points: points_of(&fb),
            descriptors: fb.descriptors.clone(),
        },
        dim: fb.dim,
    };
    let camera = GroundCamera {
        intrinsics: k,
        ..robot.camera
    };
    let mut stage = pixelnav_subgoal::SubgoalStage::new(cfg, route, camera);
    stage.on_subgoal(pixelnav_types::Subgoal::default());
    stage.on_mask(img.width, img.height, &mask)?;
    let pa = points_of(&fa);
    let selection = stage.select(&pixelnav_subgoal::Frame {
        features: pixelnav_subgoal::Features {
            points: &pa,
            descriptors: &fa.descriptors,
            dim: fa.dim,
        },
        width: img.width,
        height: img.height,
        keypoint_scale: fa.keypoint_scale as f64,
        time_ns: 0,
    });
    let yaw = selection
        .yaw
        .context("the stage matched no node (it had a subgoal and a mask)")?;
    let ray_alpha = selection.ray.map(|r| r.1);
    let choice = selection.ray.map(|r| r.0);
    let mut pic = img.clone();
    pic.overlay_mask(&mask, pixelnav_draw::GREEN, 0.35);
    if let Some(c) = &choice {
        let far = 2.0 * (img.width + img.height) as f64;
        pic.line(
            c.origin.0,
            c.origin.1,
            c.origin.0 + c.direction.0 * far,
            c.origin.1 + c.direction.1 * far,
            pixelnav_draw::WHITE,
            1,
        );
        if let Some((s, e)) = c.segment {
            pic.line(s.0, s.1, e.0, e.1, pixelnav_draw::YELLOW, 3);
        }
        pic.disk(c.u, c.v, 5.0, pixelnav_draw::RED);
    }
    let thumb = sub.resized(img.width / 3, img.height / 3);
    pic.blit(&thumb, (img.width - thumb.width) as i64, 0);
    pic.rect(
        (img.width - thumb.width) as i64,
        0,
        thumb.width as i64 - 1,
        thumb.height as i64 - 1,
        pixelnav_draw::WHITE,
    );
    pic.label(
        4,
        4,
        &format!(
            "alpha {:+.1} deg, {} inliers / {} matches",
            yaw.alpha.to_degrees(),
            yaw.inliers,
            yaw.matches
        ),
        pixelnav_draw::BLACK,
        [240, 240, 240],
        1,
    );
    let report = json!({
        "image": a.image.display().to_string(),
        "subgoal_image": a.subgoal_image.display().to_string(),
        "status": format!("{:?}", yaw.status),
        "alpha_deg": yaw.alpha.to_degrees(),
        "matches": yaw.matches,
        "inliers": yaw.inliers,
        "pixel": choice.as_ref().map(|c| [c.u, c.v]),
        "steer_deg": Some(selection.message.steer).filter(|s| s.is_finite()).map(|s| (s as f64).to_degrees()),
        "ray_alpha_deg": ray_alpha.map(f64::to_degrees),
        "segment": choice.as_ref().and_then(|c| c.segment).map(|(s, e)| [[s.0, s.1], [e.0, e.1]]),
        "traversable_fraction": mask.iter().filter(|m| **m != 0).count() as f64 / mask.len() as f64,
    });
    emit(&a.common, Some(pic), report)
}

pub const NEAREST_TOLERANCE_ROWS: usize = 4;

fn traversability_cmd(a: TraversabilityArgs) -> Result<()> {
    let img = Canvas::load(&a.image)?;
    let cfg = crate::traversability_cmd::config_with(&a.common.method, a.model.as_deref(), a.mode)?;
    let robot = RobotConfig::load(&a.common.robot)?;
    let (mask, threshold) = estimated_mask(&img, cfg.clone(), &robot)?;
    if let Some(p) = &a.mask_out {
        Canvas::from_mask(img.width, img.height, &mask).save_png(p)?;
    }
    if let Some(p) = &a.level_out {
        level_picture(&img, cfg.clone(), &robot)?.save_png(p)?;
    }
    let frac = mask.iter().filter(|m| **m != 0).count() as f64 / mask.len() as f64;
    let mut over = img.clone();
    over.overlay_mask(&mask, pixelnav_draw::GREEN, 0.45);
    let (iou, nearest, pic) = match &a.gt {
        Some(g) => {
            let gt = truth_mask(&img, g)?;
            let iou = pixelnav_traversability::iou(&mask, &gt);
            let nearest = pixelnav_traversability::nearest_obstacle_errors(
                &mask,
                &gt,
                img.width as usize,
                img.height as usize,
                NEAREST_TOLERANCE_ROWS,
            );
            // Errors: red = called traversable but is not, blue = missed floor.
            let mut err = img.clone();
            let fp: Vec<u8> = mask
                .iter()
                .zip(&gt)
                .map(|(m, t)| (*m != 0 && *t == 0) as u8)
                .collect();
            let fnn: Vec<u8> = mask
                .iter()
                .zip(&gt)
                .map(|(m, t)| (*m == 0 && *t != 0) as u8)
                .collect();
            err.overlay_mask(&fp, pixelnav_draw::RED, 0.6);
            err.overlay_mask(&fnn, pixelnav_draw::BLUE, 0.6);
            err.label(
                4,
                4,
                "red: false traversable, blue: missed",
                pixelnav_draw::BLACK,
                [240, 240, 240],
                1,
            );
            (Some(iou), Some(nearest), Canvas::hstack(&[&over, &err], 6))
        }
        None => (None, None, over),
    };
    let mut pic = pic;
    pic.label(
        4,
        img.height as i64 - 14,
        &match iou {
            Some(i) => format!("traversable {:.0}%  IoU {:.3}", frac * 100.0, i),
            None => format!("traversable {:.0}%", frac * 100.0),
        },
        pixelnav_draw::BLACK,
        [240, 240, 240],
        1,
    );
    let report = json!({
        "image": a.image.display().to_string(),
        "mode": cfg.mode.name(),
        "model": cfg.model.display().to_string(),
        "learned_model": cfg.learned_model.as_ref().map(|m| m.display().to_string()),
        "threshold": threshold,
        "traversable_fraction": frac,
        "iou": iou,
        // Per column: the nearest predicted obstacle more than NEAREST_TOLERANCE_ROWS rows
        // nearer (phantom) or farther (missed) than the ground truth's.
        "nearest_obstacle_tolerance_rows": NEAREST_TOLERANCE_ROWS,
        "phantom_columns": nearest.map(|n| n.phantom_rate()),
        "missed_columns": nearest.map(|n| n.missed_rate()),
    });
    emit(&a.common, Some(pic), report)
}

fn localize_cmd(a: LocalizeArgs) -> Result<()> {
    let graph = pixelnav_graph::Graph::load(&a.graph)?;
    if !graph.has_features() {
        bail!(
            "{}: the graph has no global descriptors (built with --no-features)",
            a.graph.display()
        );
    }
    let img = Canvas::load(&a.image)?;
    let mut ex = extractor(&a.common.method)?;
    graph
        .meta
        .check_extractor(ex.fingerprint())
        .with_context(|| format!("{} with {}", a.graph.display(), a.common.method.display()))?;
    let f = features_of(&mut ex, &img)?;
    if f.global.len() != graph.meta.global_dim {
        bail!(
            "the image's global descriptor has {} dimensions, the graph's {}: use the [features] settings the graph was built with",
            f.global.len(),
            graph.meta.global_dim
        );
    }
    let index = pixelnav_localizer::NodeIndex::new(&graph.globals, graph.meta.global_dim);
    let scores = index.scores(&f.global);
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|x, y| scores[*y].total_cmp(&scores[*x]));
    order.truncate(a.top.max(1));
    let tw = img.width / 2;
    let th = img.height / 2;
    let mut thumbs = Vec::new();
    for &n in &order {
        let mut t = match Canvas::load(graph.image_path(&a.graph, n)) {
            Ok(c) => c.resized(tw, th),
            Err(_) => Canvas::new(tw, th, pixelnav_draw::GREY),
        };
        t.label(
            2,
            2,
            &format!("node {n}  {:.3}", scores[n]),
            pixelnav_draw::BLACK,
            [240, 240, 240],
            1,
        );
        thumbs.push(t);
    }
    let refs: Vec<&Canvas> = thumbs.iter().collect();
    let row = Canvas::hstack(&refs, 4);
    let mut q = img.clone();
    q.label(2, 2, "query", pixelnav_draw::BLACK, [240, 240, 240], 1);
    let pic = Canvas::vstack(&[&q, &row], 4);
    let report = json!({
        "image": a.image.display().to_string(),
        "graph": a.graph.display().to_string(),
        "top": order.iter().map(|n| json!({"node": n, "score": scores[*n], "image": graph.nodes[*n].image})).collect::<Vec<_>>(),
    });
    emit(&a.common, Some(pic), report)
}
