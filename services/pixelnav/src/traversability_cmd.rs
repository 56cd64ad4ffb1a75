//! `pixelnav traversability`: learn the traversability head from taught runs, and score masks on
//! a rendered dataset with ground truth.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use pixelnav_config::{RobotConfig, load_validated};
use pixelnav_draw::Canvas;
use pixelnav_geometry::pose::Pose;
use pixelnav_graph::tum::GroundPlane;
use pixelnav_traversability::labels::above_horizon_cells;
use pixelnav_traversability::learn::Learner;
use pixelnav_traversability::learned::{DenseFeatures, LabelSource};
use pixelnav_traversability::{Estimator, Mode, TraversabilityConfig};
use serde_json::json;

use crate::inspect_cmd::camera_for;
use crate::progress::Progress;

#[derive(clap::Subcommand)]
pub enum TraversabilityCommand {
    /// Learn the traversability head from taught runs: the ground the robot drove over is
    /// traversable, the image above the horizon is not (see `[traversability.learn]`). With
    /// --dataset: a prior, from rendered frames with their true masks, for a robot not yet taught.
    Learn(LearnArgs),
    /// Score masks against a dataset's ground truth (`pixelnav sim dataset`): IoU and the
    /// per-column nearest-obstacle errors of the network, the learned head and their fusion.
    Score(ScoreArgs),
    /// Check a mask on real frames with a trajectory and no ground truth: how much of the
    /// ground the robot went on to drive over is traversable, and how much above the horizon
    /// (should be none); the trivial mask (all below the horizon) beside it; a picture.
    Check(CheckArgs),
}

#[derive(clap::Args)]
pub struct CheckArgs {
    #[arg(long)]
    images: PathBuf,
    /// The run's trajectory in metres (TUM, one pose per image).
    #[arg(long)]
    trajectory: PathBuf,
    #[arg(long, default_value = "xz")]
    plane: String,
    /// Only frames from this index (0-based, in name order) on, e.g. those not learned from.
    #[arg(long, default_value_t = 0)]
    from: usize,
    /// A learned head (selects mode `learned` unless --mode).
    #[arg(long)]
    model: Option<PathBuf>,
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    #[arg(long, default_value = "config/robot.toml")]
    robot: PathBuf,
    #[arg(long, default_value = "config/method.toml")]
    method: PathBuf,
    /// A picture of four checked frames with their masks.
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
pub struct LearnArgs {
    /// A folder written by `pixelnav sim teach` (frames/ and odometry.tum); repeat to add runs.
    #[arg(long = "teach")]
    teach: Vec<PathBuf>,
    /// An image folder of a run (sorted by name), with --trajectory; repeat both to add runs.
    #[arg(long = "images")]
    images: Vec<PathBuf>,
    /// The run's trajectory in metres (TUM, one pose per image): wheel odometry, or a visual
    /// odometry with its scale fixed.
    #[arg(long = "trajectory")]
    trajectories: Vec<PathBuf>,
    /// A folder with index.csv, images/ and masks/ (`pixelnav sim dataset`): learn a prior from
    /// the true masks instead of a teach run (no anomaly gate, no horizon); repeat to add sets.
    #[arg(long = "dataset", conflicts_with_all = ["teach", "images"])]
    datasets: Vec<PathBuf>,
    /// Which plane of the trajectories is the ground: xz (camera convention, x right, y down,
    /// z forward) or xy (robot convention).
    #[arg(long, default_value = "xz")]
    plane: String,
    #[arg(long, default_value = "config/robot.toml")]
    robot: PathBuf,
    #[arg(long, default_value = "config/method.toml")]
    method: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// A picture of the labels on a few frames (green: driven, red: above the horizon).
    #[arg(long)]
    labels_out: Option<PathBuf>,
    #[arg(long)]
    quiet: bool,
}

/// The (image, mask) pairs of a dataset's index.csv.
fn read_dataset_index(dataset: &Path) -> Result<Vec<(PathBuf, PathBuf)>> {
    let index = dataset.join("index.csv");
    let text = std::fs::read_to_string(&index)
        .with_context(|| format!("{}: cannot read", index.display()))?;
    let rows: Vec<(PathBuf, PathBuf)> = text
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            match f.as_slice() {
                [img, mask, ..] => Ok((dataset.join(img), dataset.join(mask))),
                _ => bail!("{}: line `{l}`: needs image,mask,...", index.display()),
            }
        })
        .collect::<Result<_>>()?;
    if rows.is_empty() {
        bail!("{}: no frames listed", index.display());
    }
    Ok(rows)
}

#[derive(clap::Args)]
pub struct ScoreArgs {
    /// A folder with index.csv, images/ and masks/ (`pixelnav sim dataset`).
    #[arg(long)]
    dataset: PathBuf,
    /// The learned head (enables the learned and fused rows).
    #[arg(long)]
    model: Option<PathBuf>,
    #[arg(long, default_value = "config/method.toml")]
    method: PathBuf,
    /// The robot whose camera rendered the dataset (`pixelnav sim dataset --robot`): its tilt
    /// gives the network its level view.
    #[arg(long, default_value = "config/robot.toml")]
    robot: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: TraversabilityCommand) -> Result<()> {
    match cmd {
        TraversabilityCommand::Learn(a) => learn(a),
        TraversabilityCommand::Score(a) => score(a),
        TraversabilityCommand::Check(a) => check(a),
    }
}

/// One taught run: its images and metric poses.
struct Run {
    name: String,
    images: Vec<PathBuf>,
    poses: Vec<Pose>,
}

fn load_run(images_dir: &Path, trajectory: &Path, plane: GroundPlane) -> Result<Run> {
    let (images, poses) = crate::graph_cmd::images_with_poses(images_dir, trajectory)?;
    Ok(Run {
        name: images_dir.display().to_string(),
        images,
        poses: poses
            .iter()
            .map(|p| {
                let [x, y] = plane.project(p.position);
                Pose::new(x, y, plane.heading(p.orientation))
            })
            .collect(),
    })
}

/// The footprint's width across the heading: the chassis rectangle, else the disk.
pub fn footprint_width(robot: &RobotConfig) -> f64 {
    robot
        .footprint
        .as_ref()
        .map_or(2.0 * robot.radius_m, |f| f.width_m)
}

fn parse_plane(s: &str) -> Result<GroundPlane> {
    match s {
        "xz" => Ok(GroundPlane::Xz),
        "xy" => Ok(GroundPlane::Xy),
        other => bail!("--plane {other}: must be xz or xy"),
    }
}

fn learn(a: LearnArgs) -> Result<()> {
    if !a.datasets.is_empty() {
        let cfg = load_validated::<TraversabilityConfig>(&a.method)?;
        return learn_prior(&a.datasets, &cfg, &a.out, a.labels_out.as_deref(), a.quiet);
    }
    let plane = parse_plane(&a.plane)?;
    if a.images.len() != a.trajectories.len() {
        bail!("give one --trajectory per --images folder");
    }
    let mut runs = Vec::new();
    for d in &a.teach {
        let odometry = d.join("odometry.tum");
        if !odometry.is_file() {
            bail!(
                "{}: no odometry.tum; the labels need the run in metres (give --images and a metric --trajectory)",
                d.display()
            );
        }
        runs.push(load_run(&d.join("frames"), &odometry, GroundPlane::Xz)?);
    }
    for (i, t) in a.images.iter().zip(&a.trajectories) {
        runs.push(load_run(i, t, plane)?);
    }
    if runs.is_empty() {
        bail!("nothing to learn from: give --teach DIR or --images DIR --trajectory FILE");
    }
    let robot = RobotConfig::load(&a.robot)?;
    let cfg = load_validated::<TraversabilityConfig>(&a.method)?;
    learn_runs(
        &runs,
        &robot,
        &cfg,
        &a.out,
        a.labels_out.as_deref(),
        a.quiet,
    )
}

/// A run of `graph build` to learn from: its images and the trajectory in metres.
pub fn learn_from_graph_sources(
    sources: &[(PathBuf, PathBuf, GroundPlane)],
    robot: &Path,
    method: &Path,
    out: &Path,
    quiet: bool,
) -> Result<()> {
    let runs = sources
        .iter()
        .map(|(i, t, plane)| load_run(i, t, *plane))
        .collect::<Result<Vec<_>>>()?;
    let robot = RobotConfig::load(robot)?;
    let cfg = load_validated::<TraversabilityConfig>(method)?;
    learn_runs(&runs, &robot, &cfg, out, None, quiet)
}

fn learn_runs(
    runs: &[Run],
    robot: &RobotConfig,
    cfg: &TraversabilityConfig,
    out: &Path,
    labels_out: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    pixelnav_inference::runtime::ensure(cfg.inference.library.as_deref())?;
    let started = Instant::now();
    let mut features = DenseFeatures::new(&cfg.features_model, &cfg.inference)?;
    let stamp = features.stamp().clone();
    let grid = (stamp.grid[0], stamp.grid[1]);
    let width = footprint_width(robot);
    let mut learner = Learner::new(cfg.learn, stamp.dims);
    learner.runs = runs.len();
    let total: usize = runs.iter().map(|r| r.images.len()).sum();
    let mut bar = Progress::new("learn traversability", !quiet);
    let mut sheet = Vec::new();
    let mut done = 0;
    for run in runs {
        for (i, path) in run.images.iter().enumerate() {
            let img = Canvas::load(path)?;
            let (w, h) = (img.width as usize, img.height as usize);
            let cells = features.cells(&img.rgb, w, h)?;
            let (positive, negative) = learner.add_labelled(
                &mut features,
                &cells,
                (&img.rgb, w, h),
                &camera_for(robot, &img),
                &run.poses,
                i,
                width,
            )?;
            if labels_out.is_some() && sheet.len() < 4 && i % (run.images.len() / 4).max(1) == 0 {
                sheet.push(label_picture(&img, &positive, &negative, grid));
            }
            done += 1;
            bar.update(
                done as f64 / total as f64,
                &format!("{done}/{total} frames ({})", run.name),
            );
        }
    }
    bar.finish("");
    fit_and_save(learner, stamp, started, out, labels_out, &sheet)
}

/// Fits what `learner` collected, writes the model (and the labels picture of `sheet`) and says
/// what it learned from.
fn fit_and_save(
    learner: Learner,
    stamp: pixelnav_traversability::learned::ExtractorStamp,
    started: Instant,
    out: &Path,
    labels_out: Option<&Path>,
    sheet: &[Canvas],
) -> Result<()> {
    let features_s = started.elapsed().as_secs_f64();
    let model = learner
        .fit(stamp, features_s)
        .map_err(|why| anyhow::anyhow!("{}: {why}", out.display()))?;
    model.save(out)?;
    if let Some(p) = labels_out {
        let parts: Vec<&Canvas> = sheet.iter().collect();
        Canvas::hstack(&parts, 4).save_png(p)?;
    }
    let t = &model.training;
    let (what, of, classes) = match t.labels {
        LabelSource::Footprint => ("traversability", "run(s)", ("driven", "above the horizon")),
        LabelSource::TruthMasks => ("traversability prior", "dataset(s)", ("traversable", "not")),
    };
    println!(
        "{what} learned from {} frames of {} {of} in {:.1} s (features {:.1} s): {} {} cells, {} {}; \
         training accuracy {:.3} / {:.3}, gate keeps {:.3} -> {}",
        t.frames,
        t.runs,
        t.features_s + t.fit_s,
        t.features_s,
        t.positive_cells,
        classes.0,
        t.negative_cells,
        classes.1,
        t.positive_accuracy,
        t.negative_accuracy,
        t.gate_keeps,
        out.display()
    );
    Ok(())
}

/// A prior from rendered frames with their true masks: cells mostly traversable against cells
/// mostly not (see `Learner::prior`).
fn learn_prior(
    datasets: &[PathBuf],
    cfg: &TraversabilityConfig,
    out: &Path,
    labels_out: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    let rows = datasets
        .iter()
        .map(|d| read_dataset_index(d))
        .collect::<Result<Vec<_>>>()?
        .concat();
    pixelnav_inference::runtime::ensure(cfg.inference.library.as_deref())?;
    let started = Instant::now();
    let mut features = DenseFeatures::new(&cfg.features_model, &cfg.inference)?;
    let stamp = features.stamp().clone();
    let grid = (stamp.grid[0], stamp.grid[1]);
    let mut learner = Learner::prior(cfg.learn, stamp.dims);
    learner.runs = datasets.len();
    let mut bar = Progress::new("learn traversability prior", !quiet);
    let mut sheet = Vec::new();
    for (k, (image, mask)) in rows.iter().enumerate() {
        let img = Canvas::load(image)?;
        let truth = crate::inspect_cmd::truth_mask(&img, mask)?;
        let (w, h) = (img.width as usize, img.height as usize);
        let cells = features.cells(&img.rgb, w, h)?;
        let (positive, negative) =
            learner.add_truth(&mut features, &cells, (&img.rgb, w, h), &truth)?;
        if labels_out.is_some() && sheet.len() < 4 && k % (rows.len() / 4).max(1) == 0 {
            sheet.push(label_picture(&img, &positive, &negative, grid));
        }
        bar.update(
            (k + 1) as f64 / rows.len() as f64,
            &format!("{}/{} frames", k + 1, rows.len()),
        );
    }
    bar.finish("");
    fit_and_save(learner, stamp, started, out, labels_out, &sheet)
}

/// The frame with its labelled cells: green driven, red above the horizon.
fn label_picture(img: &Canvas, positive: &[u8], negative: &[u8], grid: (usize, usize)) -> Canvas {
    let (w, h) = (img.width as usize, img.height as usize);
    let mut c = img.clone();
    c.overlay_mask(
        &cells_to_pixels(positive, grid, w, h),
        pixelnav_draw::GREEN,
        0.5,
    );
    c.overlay_mask(
        &cells_to_pixels(negative, grid, w, h),
        pixelnav_draw::RED,
        0.35,
    );
    c
}

/// A per-cell mask of a `grid` (columns, rows) over a `w x h` image, per pixel.
fn cells_to_pixels(cells: &[u8], grid: (usize, usize), w: usize, h: usize) -> Vec<u8> {
    (0..w * h)
        .map(|k| cells[(k / w) * grid.1 / h * grid.0 + (k % w) * grid.0 / w])
        .collect()
}

/// The traversability settings of a method file, with the learned head and mode given on the
/// command line: a head alone selects mode `learned`.
pub fn config_with(
    method: &Path,
    model: Option<&Path>,
    mode: Option<Mode>,
) -> Result<TraversabilityConfig> {
    let mut cfg = load_validated::<TraversabilityConfig>(method)?;
    if let Some(m) = model {
        cfg.learned_model = Some(m.to_path_buf());
        if mode.is_none() && cfg.mode == Mode::Network {
            cfg.mode = Mode::Learned;
        }
    }
    if let Some(m) = mode {
        cfg.mode = m;
    }
    Ok(cfg)
}

fn score(a: ScoreArgs) -> Result<()> {
    let rows = read_dataset_index(&a.dataset)?;
    let mut modes = vec![Mode::Network];
    if a.model.is_some() {
        modes.extend([Mode::Learned, Mode::Fused]);
    }
    let mut report = serde_json::Map::new();
    let camera = RobotConfig::load(&a.robot)?.camera;
    for mode in modes {
        let cfg = config_with(&a.method, a.model.as_deref(), Some(mode))?;
        pixelnav_inference::runtime::ensure(cfg.inference.library.as_deref())?;
        let mut est = Estimator::new(cfg)?.with_camera(camera);
        let (mut iou, mut nearest, mut trav) = (0.0, Default::default(), 0.0);
        let mut bar = Progress::new(&format!("score {}", mode.name()), !a.json);
        for (k, (img, gt)) in rows.iter().enumerate() {
            let img = Canvas::load(img)?;
            let truth = crate::inspect_cmd::truth_mask(&img, gt)?;
            let (w, h) = (img.width as usize, img.height as usize);
            let mask = est.mask(&img.rgb, w, h)?;
            iou += pixelnav_traversability::iou(&mask, &truth);
            trav += mask.iter().filter(|m| **m != 0).count() as f64 / mask.len() as f64;
            let n: &mut pixelnav_traversability::NearestObstacleErrors = &mut nearest;
            n.add(pixelnav_traversability::nearest_obstacle_errors(
                &mask,
                &truth,
                w,
                h,
                crate::inspect_cmd::NEAREST_TOLERANCE_ROWS,
            ));
            bar.update((k + 1) as f64 / rows.len() as f64, "");
        }
        bar.finish("");
        let n = rows.len().max(1) as f64;
        let nearest: pixelnav_traversability::NearestObstacleErrors = nearest;
        report.insert(
            mode.name().to_string(),
            json!({
                "frames": rows.len(),
                "iou": iou / n,
                "phantom_columns": nearest.phantom_rate(),
                "missed_columns": nearest.missed_rate(),
                "traversable_fraction": trav / n,
            }),
        );
    }
    let report = json!({
        "dataset": a.dataset.display().to_string(),
        "model": a.model.map(|m| m.display().to_string()),
        "modes": report,
    });
    if a.json {
        println!("{report}");
    } else {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(())
}

/// Traversable pixels of `mask` where `cells` (a `grid` over the image) is set, and all of them.
fn share_on(mask: &[u8], cells: &[u8], grid: (usize, usize), w: usize, h: usize) -> (usize, usize) {
    let region = cells_to_pixels(cells, grid, w, h);
    let on = mask
        .iter()
        .zip(&region)
        .filter(|(m, r)| **r != 0 && **m != 0)
        .count();
    (on, region.iter().filter(|r| **r != 0).count())
}

fn check(a: CheckArgs) -> Result<()> {
    let run = load_run(&a.images, &a.trajectory, parse_plane(&a.plane)?)?;
    if a.from >= run.images.len() {
        bail!("--from {}: the run has {} images", a.from, run.images.len());
    }
    let robot = RobotConfig::load(&a.robot)?;
    let cfg = config_with(&a.method, a.model.as_deref(), a.mode)?;
    let labels = cfg.learn.labels;
    let margin = cfg.learn.horizon_margin_px;
    pixelnav_inference::runtime::ensure(cfg.inference.library.as_deref())?;
    let mode = cfg.mode;
    let mut est = Estimator::new(cfg)?.with_camera(robot.camera);
    // Labels on a grid of 8 x 8 pixel cells at the image's size.
    let (mut foot, mut sky, mut below, mut trivial_below) = ((0, 0), (0, 0), (0, 0), (0, 0));
    let mut pictures = Vec::new();
    let frames: Vec<usize> = (a.from..run.images.len()).collect();
    let width = footprint_width(&robot);
    for (n, &i) in frames.iter().enumerate() {
        let img = Canvas::load(&run.images[i])?;
        let (w, h) = (img.width as usize, img.height as usize);
        let grid = (w.div_ceil(8), h.div_ceil(8));
        let camera = camera_for(&robot, &img);
        let mask = est.mask(&img.rgb, w, h)?;
        let driven = labels.cells(&camera, &run.poses, i, width, grid);
        let above = above_horizon_cells(&camera, grid, margin);
        let not_above: Vec<u8> = above.iter().map(|v| (*v == 0) as u8).collect();
        let add = |acc: &mut (usize, usize), s: (usize, usize)| {
            acc.0 += s.0;
            acc.1 += s.1;
        };
        add(&mut foot, share_on(&mask, &driven, grid, w, h));
        add(&mut sky, share_on(&mask, &above, grid, w, h));
        add(&mut below, share_on(&mask, &not_above, grid, w, h));
        let everything = vec![1u8; mask.len()];
        add(
            &mut trivial_below,
            share_on(&everything, &not_above, grid, w, h),
        );
        if pictures.len() < 4 && n % (frames.len() / 4).max(1) == 0 {
            let mut c = img.clone();
            c.overlay_mask(&mask, pixelnav_draw::GREEN, 0.45);
            pictures.push(c);
        }
    }
    let ratio = |s: (usize, usize)| s.0 as f64 / s.1.max(1) as f64;
    let report = json!({
        "images": a.images.display().to_string(),
        "frames": frames.len(),
        "from": a.from,
        "mode": mode.name(),
        "learned_model": a.model.as_ref().map(|m| m.display().to_string()),
        "driven_traversable": ratio(foot),
        "driven_pixels": foot.1,
        "above_horizon_traversable": ratio(sky),
        "below_horizon_traversable": ratio(below),
        "trivial": {
            "driven_traversable": 1.0,
            "above_horizon_traversable": 0.0,
            "below_horizon_traversable": ratio(trivial_below),
        },
    });
    if let Some(p) = &a.out {
        let parts: Vec<&Canvas> = pictures.iter().collect();
        Canvas::vstack(&parts, 4).save_png(p)?;
    }
    if a.json {
        println!("{report}");
    } else {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(())
}
