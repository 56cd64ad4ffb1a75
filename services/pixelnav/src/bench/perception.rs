//! `pixelnav bench perception`: per-frame cost of every perception stage at the robot's
//! resolution on CPU (one thread each), with ONNX Runtime's Python binding running the same models
//! on the same inputs in the same invocation as the reference for the two networks.

use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use pixelnav_config::RobotConfig;
use pixelnav_config::load_validated;
use pixelnav_features::Extractor;
use pixelnav_features::FeaturesConfig;
use pixelnav_graph::file::RunInput;
use pixelnav_graph::{Graph, NodeFeatures};
use pixelnav_latency::{LatencyRecorder, LatencySummary};
use pixelnav_localizer::Localizer;
use pixelnav_localizer::LocalizerConfig;
use pixelnav_sim::render::{Pose, Renderer};
use pixelnav_sim::world::World;
use pixelnav_subgoal::detour::{self, DetourConfig};
use pixelnav_subgoal::{Features, FloorView, Frame, SubgoalConfig, SubgoalStage};
use pixelnav_traversability::Estimator;
use pixelnav_traversability::TraversabilityConfig;
use pixelnav_types::{Odometry, Subgoal};
use serde_json::json;

#[derive(clap::Args)]
pub struct PerceptionArgs {
    #[arg(long)]
    json: bool,
    #[arg(long, default_value_t = 60)]
    frames: usize,
    #[command(flatten)]
    inputs: super::BenchInputs,
}

fn time<T>(rec: &mut LatencyRecorder, f: impl FnOnce() -> Result<T>) -> Result<T> {
    let t = Instant::now();
    let v = f()?;
    rec.record_ns(t.elapsed().as_nanos() as u64);
    Ok(v)
}

pub fn run(a: PerceptionArgs) -> Result<()> {
    let robot = RobotConfig::load(&a.inputs.robot)?;
    let world = World::load(&a.inputs.world)?;
    pixelnav_inference::runtime::ensure(None)?;
    let r = Renderer::new(robot.camera).map_err(anyhow::Error::msg)?;
    let k = robot.camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let poses: Vec<Pose> = (0..a.frames)
        .map(|i| {
            let (p, hd) = world
                .route
                .at(world.route.length() * i as f64 / a.frames as f64);
            Pose::new(p.x, p.y, hd)
        })
        .collect();
    let frames: Vec<Vec<u8>> = poses.iter().map(|p| r.render(&world, *p).rgb).collect();

    let tcfg = load_validated::<TraversabilityConfig>(&a.inputs.method)?;
    // The traversability service's estimator: through the level view where the robot's camera
    // is tilted (`level_camera`), so that view's cost is in the stage's row.
    let mut seg = Estimator::new(tcfg.clone())?.with_camera(robot.camera);
    let fcfg = load_validated::<FeaturesConfig>(&a.inputs.method)?;
    let mut ex = Extractor::new(fcfg.clone())?;
    let scfg = pixelnav_subgoal::load_config(&a.inputs.method)?.for_robot(&robot);
    let lcfg = load_validated::<LocalizerConfig>(&a.inputs.method)?;

    let (mut t_trav, mut t_feat, mut t_sub, mut t_loc) = Default::default();
    let mut masks = Vec::new();
    let mut feats = Vec::new();
    for f in &frames {
        masks.push(time(&mut t_trav, || Ok(seg.mask(f, w, h)?))?);
        feats.push(time(&mut t_feat, || Ok(ex.extract(f, w, h)?))?);
    }
    // Subgoal: the stage the service runs, on a graph of these frames (the node three views
    // ahead the subgoal of each), the true poses as odometry; once as shipped, once the
    // paper's steps alone.
    let taught = RunInput {
        features: feats
            .iter()
            .map(|f| {
                NodeFeatures::from_f32(
                    f.keypoints.iter().map(|k| [k.x, k.y, k.score]).collect(),
                    &f.descriptors,
                )
            })
            .collect(),
        globals: feats.iter().map(|f| f.global.clone()).collect(),
        ..RunInput::of_poses("bench", poses.iter().map(|p| [p.x, p.y]).collect())
    };
    let route = Graph::build(
        vec![taught],
        pixelnav_graph::BuildParams::default(),
        Some(k),
        "",
    )
    .map_err(anyhow::Error::msg)?;
    let subgoal_stage = |cfg: SubgoalConfig, rec: &mut LatencyRecorder| -> Result<()> {
        let mut stage = SubgoalStage::new(cfg, route.clone(), robot.camera);
        let last = frames.len() as u32 - 1;
        for (i, (f, p)) in feats.iter().zip(&poses).enumerate() {
            stage.on_subgoal(Subgoal {
                localized_node: i as u32,
                subgoal_node: (i as u32 + 3).min(last),
                goal_node: last,
                ..Subgoal::default()
            });
            stage.on_odometry(Odometry {
                x: p.x as f32,
                y: p.y as f32,
                theta: p.theta as f32,
                ..Odometry::default()
            });
            stage.on_mask(w as u32, h as u32, &masks[i])?;
            let points: Vec<(f64, f64)> = f
                .keypoints
                .iter()
                .map(|k| (k.x as f64, k.y as f64))
                .collect();
            let frame = Frame {
                features: Features {
                    points: &points,
                    descriptors: &f.descriptors,
                    dim: f.dim,
                },
                width: w as u32,
                height: h as u32,
                keypoint_scale: f.keypoint_scale as f64,
                time_ns: (i as u64) * 100_000_000,
            };
            time(rec, || Ok(stage.select(&frame)))?;
        }
        Ok(())
    };
    subgoal_stage(scfg, &mut t_sub)?;
    let mut t_sub_paper = LatencyRecorder::default();
    subgoal_stage(scfg.paper_only(), &mut t_sub_paper)?;
    // The ray search's worst case: every frame searches all detour rays (no ray reaches an
    // infinite depth), on the same masks.
    let worst = DetourConfig {
        min_depth_m: f64::INFINITY,
        ..scfg.detour
    };
    let mut t_detour = LatencyRecorder::default();
    let mut t_detour_per_ray = LatencyRecorder::default();
    for m in &masks {
        let view = FloorView::new(m, w, h, &robot.camera);
        time(&mut t_detour, || {
            Ok(detour::choose_pixel(&view, 0.0, None, &scfg.paper, &worst))
        })?;
        // Reference: the same rays, each finding the mask's obstacle edges anew (the search
        // before the edges were shared).
        let steps = (worst.max_deg / worst.step_deg.max(0.5) + 1e-9).floor() as i32;
        time(&mut t_detour_per_ray, || {
            Ok((-steps..=steps)
                .filter_map(|i| {
                    let alpha = (i as f64 * worst.step_deg).to_radians();
                    detour::ray_pixel(&view, alpha, &scfg.paper, &worst)
                })
                .count())
        })?;
    }
    // Localizer: one update per frame against a graph of these frames.
    let run = RunInput {
        features: feats
            .iter()
            .map(|_| NodeFeatures::from_f32(vec![], &[]))
            .collect(),
        globals: feats.iter().map(|f| f.global.clone()).collect(),
        ..RunInput::of_poses(
            "bench",
            (0..frames.len()).map(|i| [i as f64, 0.0]).collect(),
        )
    };
    let graph = Graph::build(vec![run], pixelnav_graph::BuildParams::default(), None, "")
        .map_err(anyhow::Error::msg)?;
    let mut loc = Localizer::new(&graph, lcfg, graph.len() - 1).map_err(anyhow::Error::msg)?;
    for f in &feats {
        time(&mut t_loc, || Ok(loc.update(&f.global)))?;
    }

    let reference = |model: &std::path::Path,
                     input: &str,
                     tensors: Vec<f32>,
                     c: usize,
                     hh: usize,
                     ww: usize|
     -> Result<serde_json::Value> {
        if a.inputs.no_reference {
            return Ok(serde_json::Value::Null);
        }
        let py = a.inputs.python_with_onnxruntime()?;
        let tmp =
            std::env::temp_dir().join(format!("pixelnav-bench-{}-{input}.f32", std::process::id()));
        std::fs::write(
            &tmp,
            tensors
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<u8>>(),
        )?;
        let n = tensors.len() / (c * hh * ww);
        let out = Command::new(&py)
            .arg("scripts/bench/onnxruntime_reference.py")
            .arg(model)
            .arg(input)
            .arg(&tmp)
            .args([n, c, hh, ww, 3, a.frames].map(|v| v.to_string()))
            .output()
            .context("run the onnxruntime reference")?;
        let _ = std::fs::remove_file(&tmp);
        if !out.status.success() {
            bail!(
                "onnxruntime reference failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        Ok(serde_json::from_str(
            String::from_utf8_lossy(&out.stdout).trim(),
        )?)
    };
    // The networks' own inputs, prepared as the Rust side prepares them.
    let mut trav_in = Vec::new();
    let mut feat_in = Vec::new();
    for f in frames.iter().take(8) {
        let mut buf = Vec::new();
        pixelnav_features::resize_to_chw(f, w, h, w, h, &mut buf);
        feat_in.extend_from_slice(&buf);
        for (c, plane) in buf.chunks_mut(w * h).enumerate() {
            plane
                .iter_mut()
                .for_each(|v| *v = (*v - tcfg.mean[c]) / tcfg.std[c]);
        }
        trav_in.extend_from_slice(&buf);
    }
    let ref_trav = reference(&tcfg.model, "pixel_values", trav_in, 3, h, w)?;
    let ref_feat = reference(&fcfg.model, "image", feat_in, 3, ex.height, ex.width)?;

    let (t_dense, t_head, learn_s) = learned_head(&tcfg, &robot, &frames, &poses)?;
    let stages = [
        ("traversability (frame -> mask)", &t_trav),
        ("learned traversability: dense map (XFeat)", &t_dense),
        ("learned traversability: head (cells -> mask)", &t_head),
        ("features (frame -> keypoints, global)", &t_feat),
        ("subgoal (match, essential, ray)", &t_sub),
        ("  the same, the paper's steps alone", &t_sub_paper),
        ("subgoal ray, every detour ray searched", &t_detour),
        ("localizer (one update)", &t_loc),
    ];
    // The two model stages have the bare model as reference; ONNX Runtime alone runs no other.
    let mut references = [ref_trav, ref_feat].into_iter();
    let rows: Vec<_> = stages
        .iter()
        .map(|(name, t)| (*name, t.summary(), references.next().unwrap_or_default()))
        .collect();
    let (search, per_ray) = (t_detour.summary(), t_detour_per_ray.summary());
    let report = json!({
        "width": w, "height": h, "frames": a.frames, "threads": 1,
        "learned_traversability_learn_s": learn_s,
        "detour_search": {
            "shared_edges": search, "edges_per_ray": per_ray,
            "ratio_p50_per_ray_vs_shared": per_ray.p50_us / search.p50_us,
        },
        "stages": rows.iter().map(|(n, s, r)| json!({
            "stage": n, "latency": s, "python_onnxruntime_model_only": r,
            "ratio_p50_vs_python_model_only": r.get("p50_us").and_then(|v| v.as_f64()).map(|p| s.p50_us / p),
        })).collect::<Vec<_>>(),
    });
    if a.json {
        println!("{report}");
        return Ok(());
    }
    println!(
        "perception per frame at {w}x{h}, one CPU thread, {} frames of {}",
        a.frames, world.name
    );
    println!(
        "{:<40} {}  {:>24}",
        "stage",
        LatencySummary::header(),
        "python ORT model p50 (ratio)"
    );
    for (n, s, r) in &rows {
        let refcol = match r.get("p50_us").and_then(|v| v.as_f64()) {
            Some(p) => format!("{} ({:.2}x)", pixelnav_latency::fmt_us(p), s.p50_us / p),
            None => "-".into(),
        };
        println!("{n:<40} {}  {refcol:>24}", s.row());
    }
    println!(
        "{:<40} {}  (edges found per ray: {:.1}x the time)",
        "  the same rays, edges found per ray",
        per_ray.row(),
        per_ray.p50_us / search.p50_us
    );
    Ok(())
}

/// The learned traversability head, learned on the bench frames (their true poses as the teach
/// run), then timed per frame: the dense map, and the head alone. Also the learning time.
fn learned_head(
    tcfg: &TraversabilityConfig,
    robot: &RobotConfig,
    frames: &[Vec<u8>],
    poses: &[Pose],
) -> Result<(LatencyRecorder, LatencyRecorder, f64)> {
    use pixelnav_traversability::learn::Learner;
    use pixelnav_traversability::learned::DenseFeatures;
    let k = robot.camera.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let started = Instant::now();
    let mut dense = DenseFeatures::new(&tcfg.features_model, &tcfg.inference)?;
    let stamp = dense.stamp().clone();
    let mut learner = Learner::new(tcfg.learn, stamp.dims);
    let width = crate::traversability_cmd::footprint_width(robot);
    let (mut t_dense, mut t_head) = (LatencyRecorder::default(), LatencyRecorder::default());
    let mut all_cells = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        let cells = time(&mut t_dense, || Ok(dense.cells(f, w, h)?))?;
        learner.add_labelled(
            &mut dense,
            &cells,
            (f, w, h),
            &robot.camera,
            poses,
            i,
            width,
        )?;
        all_cells.push(cells);
    }
    let model = learner.fit(stamp, 0.0).map_err(anyhow::Error::msg)?;
    let learn_s = started.elapsed().as_secs_f64();
    for cells in &all_cells {
        time(&mut t_head, || {
            let up = model.probability_map(cells, w, h);
            Ok(pixelnav_traversability::binary_mask(
                &up,
                model.threshold,
                w,
                h,
                tcfg.min_obstacle_px,
            ))
        })?;
    }
    Ok((t_dense, t_head, learn_s))
}
