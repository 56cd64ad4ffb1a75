//! `pixelnav graph build | info | plot`: the topological graph from taught runs.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::Subcommand;
use pixelnav_config::RobotConfig;
use pixelnav_draw::{Canvas, TopView};
use pixelnav_features::{Extractor, FrameFeatures};
use pixelnav_graph::file::{EdgeKind, RunInput};
use pixelnav_graph::tum::{self, GroundPlane};
use pixelnav_graph::{BuildParams, ExtractorId, Graph, NodeFeatures, shortest_path};
use pixelnav_twoview::matching::{MatchConfig, mutual_nearest};
use pixelnav_twoview::{TwoViewConfig, estimate_relative_pose};

use crate::progress::Progress;
use pixelnav_config::load_validated;
use pixelnav_features::FeaturesConfig;

#[derive(Subcommand)]
pub enum GraphCommand {
    /// Build a graph from taught runs (images + TUM trajectory), with cached node features.
    Build(BuildArgs),
    /// Print what a graph file holds, and check it.
    Info {
        graph: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Draw nodes, edges and the route to the goal on a PNG.
    Plot {
        graph: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Highlight the path between these nodes (default: first to last node of run 0).
        #[arg(long)]
        from: Option<usize>,
        #[arg(long)]
        to: Option<usize>,
    },
}

#[derive(clap::Args)]
pub struct BuildArgs {
    /// A folder written by `pixelnav sim teach` (frames/ and trajectory.tum); repeat to merge.
    #[arg(long = "teach")]
    teach: Vec<PathBuf>,
    /// An image folder of a run (images sorted by name), with --trajectory; repeat both to merge.
    #[arg(long = "images")]
    images: Vec<PathBuf>,
    /// The TUM trajectory of the run given by --images (one pose per image, in order).
    #[arg(long = "trajectory")]
    trajectories: Vec<PathBuf>,
    /// The run's wheel odometry (TUM, metres, the trajectory's clock and ground plane): the
    /// trajectory's metric scale is measured against it and stored. One per --images, or none
    /// (the trajectory is then taken as metric). A teach folder's odometry.tum is used alone.
    #[arg(long = "odometry")]
    odometries: Vec<PathBuf>,
    /// Take every trajectory as metric: no scale measured, not even from a teach folder's
    /// odometry.tum.
    #[arg(long, conflicts_with = "odometries")]
    no_odometry: bool,
    #[arg(long)]
    out: PathBuf,
    /// Method parameters ([graph] and [features] sections).
    #[arg(long, default_value = "config/method.toml")]
    method: PathBuf,
    #[arg(long, default_value = "config/robot.toml")]
    robot: PathBuf,
    /// Overrides [graph].downsample.
    #[arg(long)]
    downsample: Option<usize>,
    /// Do not learn the traversability head from the runs (by default it is learned and stored
    /// beside the graph, NAME.traversability.json, for `[traversability] mode = "learned"` or
    /// "fused"; not with --no-features either).
    #[arg(long)]
    no_traversability: bool,
    /// Build without node features (no localization possible; for geometry checks).
    #[arg(long)]
    no_features: bool,
    #[arg(long)]
    quiet: bool,
}

pub fn run(cmd: GraphCommand) -> Result<()> {
    match cmd {
        GraphCommand::Build(a) => build(a),
        GraphCommand::Info { graph, json } => info(&graph, json),
        GraphCommand::Plot {
            graph,
            out,
            from,
            to,
        } => plot(&graph, &out, from, to),
    }
}

/// A run's images (sorted by name) and its TUM trajectory, one pose per image.
pub fn images_with_poses(
    images_dir: &Path,
    trajectory: &Path,
) -> Result<(Vec<PathBuf>, Vec<tum::TumPose>)> {
    let images = list_images(images_dir)?;
    let poses = tum::read(trajectory)?;
    if poses.len() != images.len() {
        bail!(
            "{}: {} poses for {} images in {}: the trajectory needs one pose per image",
            trajectory.display(),
            poses.len(),
            images.len(),
            images_dir.display()
        );
    }
    Ok((images, poses))
}

fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    Ok(pixelnav_files::list_images(dir)?)
}

/// A path as written into the graph: relative to the graph file's folder when below it.
fn relative_to(path: &Path, base: &Path) -> String {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (p, b) = (abs(path), abs(base));
    match p.strip_prefix(&b) {
        Ok(rel) => rel.display().to_string(),
        Err(_) => {
            // Walk up from the base until the path is below it.
            let mut up = PathBuf::new();
            for anc in b.ancestors().skip(1) {
                up.push("..");
                if let Ok(rel) = p.strip_prefix(anc) {
                    return up.join(rel).display().to_string();
                }
            }
            p.display().to_string()
        }
    }
}

fn to_node_features(f: &FrameFeatures) -> NodeFeatures {
    NodeFeatures::from_f32(
        f.keypoints.iter().map(|k| [k.x, k.y, k.score]).collect(),
        &f.descriptors,
    )
}

/// Builds a graph from `pixelnav sim teach` folders (what `eval` and `demo` use).
pub fn build_from_teach(
    teach: &[PathBuf],
    out: &Path,
    method: &Path,
    robot: &Path,
    quiet: bool,
) -> Result<()> {
    build(BuildArgs {
        teach: teach.to_vec(),
        images: vec![],
        trajectories: vec![],
        odometries: vec![],
        no_odometry: false,
        out: out.to_path_buf(),
        method: method.to_path_buf(),
        robot: robot.to_path_buf(),
        downsample: None,
        no_features: false,
        no_traversability: false,
        quiet,
    })
}

fn build(a: BuildArgs) -> Result<()> {
    let mut params: BuildParams = pixelnav_config::load_section(&a.method, "graph")?;
    if let Some(d) = a.downsample {
        params.downsample = d;
    }
    params.validate().map_err(anyhow::Error::msg)?;
    if a.images.len() != a.trajectories.len() {
        bail!("give one --trajectory per --images folder");
    }
    if !a.odometries.is_empty() && a.odometries.len() != a.images.len() {
        bail!("give one --odometry per --images folder, or none");
    }
    let mut sources: Vec<Source> = a
        .teach
        .iter()
        .map(|d| Source {
            name: d.display().to_string(),
            images: d.join("frames"),
            trajectory: d.join("trajectory.tum"),
            odometry: Some(d.join("odometry.tum")).filter(|p| !a.no_odometry && p.is_file()),
        })
        .collect();
    for (k, (i, t)) in a.images.iter().zip(&a.trajectories).enumerate() {
        sources.push(Source {
            name: i.display().to_string(),
            images: i.clone(),
            trajectory: t.clone(),
            odometry: a.odometries.get(k).cloned(),
        });
    }
    if sources.is_empty() {
        bail!("nothing to build from: give --teach DIR or --images DIR --trajectory FILE");
    }
    let robot = RobotConfig::load(&a.robot)?;
    let features_cfg = load_validated::<FeaturesConfig>(&a.method)?;
    let mut extractor = if a.no_features {
        None
    } else {
        pixelnav_inference::runtime::ensure(features_cfg.inference.library.as_deref())?;
        Some(Extractor::new(features_cfg.clone())?)
    };
    let out_dir = a
        .out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(out_dir)?;

    let mut runs = Vec::new();
    for source in &sources {
        let Source {
            name,
            images: images_dir,
            trajectory: traj,
            ..
        } = source;
        let (images, poses) = images_with_poses(images_dir, traj)?;
        let keep: Vec<usize> = (0..images.len()).step_by(params.downsample).collect();
        let mut run = RunInput {
            name: name.clone(),
            frames: keep.iter().map(|i| *i as u32).collect(),
            images: keep
                .iter()
                .map(|i| relative_to(&images[*i], out_dir))
                .collect(),
            poses: keep
                .iter()
                .map(|i| params.plane.project(poses[*i].position))
                .collect(),
            metres_per_unit: source.metric_scale(&poses, params.plane)?,
            ..RunInput::default()
        };
        if let Some(ex) = extractor.as_mut() {
            let mut bar = Progress::new(&format!("features {name}"), !a.quiet);
            for (k, i) in keep.iter().enumerate() {
                let img = pixelnav_draw::Canvas::load(&images[*i])?;
                let f = ex.extract(&img.rgb, img.width as usize, img.height as usize)?;
                run.features.push(to_node_features(&f));
                run.globals.push(f.global);
                bar.update(
                    (k + 1) as f64 / keep.len() as f64,
                    &format!("{}/{} nodes", k + 1, keep.len()),
                );
            }
            bar.finish("");
        }
        runs.push(run);
    }
    let model = if a.no_features {
        String::new()
    } else {
        features_cfg.model.display().to_string()
    };
    let plane = params.plane;
    let mut graph = Graph::build(runs, params, Some(robot.camera.intrinsics), &model)
        .map_err(anyhow::Error::msg)?;
    graph.meta.extractor = extractor.as_ref().map(|ex| ExtractorId {
        name: ex.describe(),
        fingerprint: ex.fingerprint(),
    });
    if graph.meta.runs.len() > 1 && graph.has_features() {
        let closures = loop_closures(&graph, &robot);
        eprintln!("loop closures between runs: {}", closures.len());
        graph.add_loop_closures(&closures);
    }
    graph.save(&a.out)?;
    if !a.no_traversability && !a.no_features {
        // The labels need metres: the wheel odometry where there is one, else the trajectory
        // (taken as metric, as the graph takes it).
        let runs: Vec<_> = sources
            .iter()
            .map(|s| {
                let metric = s.odometry.as_ref().unwrap_or(&s.trajectory);
                (s.images.clone(), metric.clone(), plane)
            })
            .collect();
        crate::traversability_cmd::learn_from_graph_sources(
            &runs,
            &a.robot,
            &a.method,
            &pixelnav_traversability::learned::beside_graph(&a.out),
            a.quiet,
        )?;
    }
    let comps = graph.components();
    println!(
        "graph: {} nodes, {} edges, {} run(s), {} component(s) -> {}",
        graph.len(),
        graph.edges.len(),
        graph.meta.runs.len(),
        comps,
        a.out.display()
    );
    if comps > 1 {
        eprintln!("warning: the graph falls apart into {comps} pieces; some goals are unreachable");
    }
    Ok(())
}

/// A taught run to build from.
struct Source {
    name: String,
    images: PathBuf,
    trajectory: PathBuf,
    /// Its wheel odometry, if recorded.
    odometry: Option<PathBuf>,
}

impl Source {
    /// Metres per trajectory unit, measured against the run's odometry (none without one).
    fn metric_scale(&self, trajectory: &[tum::TumPose], plane: GroundPlane) -> Result<Option<f64>> {
        let Some(path) = &self.odometry else {
            return Ok(None);
        };
        let odometry = tum::read(path)?;
        let s = pixelnav_graph::scale::metres_per_unit(trajectory, &odometry, plane).map_err(
            |reason| {
                anyhow::anyhow!(
                    "{}: cannot measure the scale of {}: {reason}",
                    path.display(),
                    self.trajectory.display()
                )
            },
        )?;
        eprintln!(
            "{}: {:.4} m per trajectory unit ({:.2} units against {:.2} m of odometry)",
            self.name, s.metres_per_unit, s.trajectory_units, s.odometry_m
        );
        Ok(Some(s.metres_per_unit))
    }
}

/// Place recognition (global descriptors) proposes, geometric verification (essential matrix
/// inliers) confirms: edges between nodes of different runs that show the same place.
fn loop_closures(g: &Graph, robot: &RobotConfig) -> Vec<(u32, u32)> {
    const CANDIDATES: usize = 3;
    const MIN_INLIERS: usize = 40;
    let dim = g.meta.descriptor_dim;
    let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f32>();
    let mut out = Vec::new();
    for i in 0..g.len() {
        let mut cands: Vec<(usize, f32)> = (0..g.len())
            .filter(|j| g.nodes[*j].run < g.nodes[i].run)
            .map(|j| (j, dot(g.global(i), g.global(j))))
            .collect();
        cands.sort_by(|a, b| b.1.total_cmp(&a.1));
        let di = g.features[i].descriptors_f32(dim);
        for (j, _) in cands.into_iter().take(CANDIDATES) {
            let dj = g.features[j].descriptors_f32(dim);
            let m = mutual_nearest(&di, &dj, dim, &MatchConfig::default());
            let point = |node: usize, k: usize| {
                let [x, y, _] = g.features[node].keypoints[k];
                (x as f64, y as f64)
            };
            let p1: Vec<(f64, f64)> = m.iter().map(|m| point(i, m.a)).collect();
            let p2: Vec<(f64, f64)> = m.iter().map(|m| point(j, m.b)).collect();
            if let Some(pose) = estimate_relative_pose(
                &robot.camera.intrinsics,
                &p1,
                &p2,
                &TwoViewConfig::default(),
            ) && pose.inlier_count >= MIN_INLIERS
            {
                out.push((j as u32, i as u32));
                break;
            }
        }
    }
    out
}

fn info(path: &Path, json: bool) -> Result<()> {
    let g = Graph::load(path)?;
    let images = g.check_images(path);
    let loops = g
        .edges
        .iter()
        .filter(|e| e.kind == EdgeKind::LoopClosure)
        .count();
    let report = serde_json::json!({
        "file": path.display().to_string(),
        "version": g.meta.version,
        "nodes": g.len(),
        "edges": g.edges.len(),
        "loop_closures": loops,
        "components": g.components(),
        "runs": g.meta.runs,
        "params": g.meta.params,
        "features": g.has_features(),
        "feature_model": g.meta.feature_model,
        "extractor": g.meta.extractor,
        "descriptor_dim": g.meta.descriptor_dim,
        "global_dim": g.meta.global_dim,
        "images_ok": images.is_ok(),
    });
    if json {
        println!("{report}");
    } else {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    images?;
    Ok(())
}

fn plot(path: &Path, out: &Path, from: Option<usize>, to: Option<usize>) -> Result<()> {
    let g = Graph::load(path)?;
    let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
    for n in &g.nodes {
        lo = (lo.0.min(n.pose[0]), lo.1.min(n.pose[1]));
        hi = (hi.0.max(n.pose[0]), hi.1.max(n.pose[1]));
    }
    let (view, w, h) = TopView::fit(lo, hi, 900, 40);
    let mut c = Canvas::new(w, h, pixelnav_draw::WHITE);
    for e in &g.edges {
        let (a, b) = (g.nodes[e.a as usize].pose, g.nodes[e.b as usize].pose);
        let (pa, pb) = (view.px(a[0], a[1]), view.px(b[0], b[1]));
        let col = if e.kind == EdgeKind::LoopClosure {
            pixelnav_draw::RED
        } else {
            [200, 200, 200]
        };
        c.line(pa.0, pa.1, pb.0, pb.1, col, 1);
    }
    let start = from.unwrap_or(0);
    let goal = to.unwrap_or_else(|| pixelnav_localizer::service::default_goal(&g));
    if let Some(p) = shortest_path(&g, start, goal) {
        let pts: Vec<(f64, f64)> = p
            .iter()
            .map(|i| {
                let q = g.nodes[*i as usize].pose;
                view.px(q[0], q[1])
            })
            .collect();
        c.polyline(&pts, pixelnav_draw::BLUE, 3);
    }
    let colours = [
        pixelnav_draw::BLACK,
        pixelnav_draw::ORANGE,
        pixelnav_draw::MAGENTA,
        pixelnav_draw::GREEN,
    ];
    for n in &g.nodes {
        let p = view.px(n.pose[0], n.pose[1]);
        c.disk(p.0, p.1, 3.0, colours[n.run as usize % colours.len()]);
    }
    let s = view.px(g.nodes[start].pose[0], g.nodes[start].pose[1]);
    let t = view.px(g.nodes[goal].pose[0], g.nodes[goal].pose[1]);
    c.circle(s.0, s.1, 9.0, pixelnav_draw::GREEN);
    c.circle(t.0, t.1, 9.0, pixelnav_draw::RED);
    c.label(
        8,
        8,
        &format!(
            "{} nodes, {} edges; blue: path {start} -> {goal}",
            g.len(),
            g.edges.len()
        ),
        pixelnav_draw::BLACK,
        [235, 235, 235],
        2,
    );
    c.save_png(out)?;
    println!("{}", out.display());
    Ok(())
}
