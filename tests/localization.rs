//! Localization on a simulator repeat run (lighting changed, start offset) against the taught
//! graph: the filtered estimate is within +-2 nodes of the truth on >= 95% of frames and never
//! jumps more than 3 nodes between consecutive estimates.

mod common;

use pixelnav_config::RobotConfig;
use pixelnav_graph::file::RunInput;
use pixelnav_graph::{BuildParams, Graph, NodeFeatures};
use pixelnav_localizer::{Localizer, LocalizerConfig};
use pixelnav_sim::appearance::Appearance;
use pixelnav_sim::render::{Pose, Renderer};
use pixelnav_sim::teach::{TeachOptions, read_truth, teach};
use pixelnav_sim::world::World;

use common::{repo, shipped_extractor};

#[test]
fn filtered_localization_on_a_perturbed_repeat_run() {
    let robot = RobotConfig::load(repo("config/robot.toml")).unwrap();
    let world = World::load(repo("config/worlds/space1.toml")).unwrap();
    let method = repo("config/method.toml");
    let mut ex = shipped_extractor();
    let params: BuildParams = pixelnav_config::load_section(&method, "graph").unwrap();

    // Teach: frames and true poses.
    let dir = std::env::temp_dir().join(format!("pixelnav-loc-{}", std::process::id()));
    teach(&world, &robot, &dir, &TeachOptions::default(), &mut |_| {}).unwrap();
    let truth: Vec<Pose> = read_truth(&dir.join("truth.csv")).unwrap();
    let keep: Vec<usize> = (0..truth.len()).step_by(params.downsample).collect();
    let mut run = RunInput {
        name: "teach".into(),
        frames: keep.iter().map(|i| *i as u32).collect(),
        images: keep.iter().map(|i| format!("frames/{i:06}.png")).collect(),
        poses: keep.iter().map(|i| [truth[*i].x, truth[*i].y]).collect(),
        ..RunInput::default()
    };
    for i in &keep {
        let img = pixelnav_draw::Canvas::load(dir.join(format!("frames/{i:06}.png"))).unwrap();
        let f = ex.extract(&img.rgb, 320, 240).unwrap();
        run.features.push(NodeFeatures::from_f32(
            f.keypoints.iter().map(|k| [k.x, k.y, k.score]).collect(),
            &f.descriptors,
        ));
        run.globals.push(f.global);
    }
    let node_pos: Vec<Pose> = keep.iter().map(|i| truth[*i]).collect();
    let graph = Graph::build(vec![run], params, None, "aliked").unwrap();
    let cfg: LocalizerConfig = pixelnav_config::load_section(&method, "localizer").unwrap();
    let mut loc = Localizer::new(&graph, cfg, graph.len() - 1).unwrap();

    // Repeat: 20 cm apart along the route, 15 cm to the side, heading off by a few degrees,
    // another light.
    let r = Renderer::new(robot.camera).unwrap();
    let light = Appearance {
        brightness: 0.85,
        temperature_shift_k: -1000.0,
        noise_sigma: 3.0,
    };
    let (mut within, mut total, mut max_jump) = (0usize, 0usize, 0i64);
    let mut prev: Option<usize> = None;
    let mut s = 0.1;
    let mut k = 0u64;
    while s < world.route.length() - 0.3 {
        let (p, h) = world.route.at(s);
        let side = if (k / 10).is_multiple_of(2) {
            0.15
        } else {
            -0.15
        };
        let pose = Pose::new(
            p.x - side * h.sin(),
            p.y + side * h.cos(),
            h + 0.05 * ((k % 7) as f64 - 3.0) / 3.0,
        );
        let mut img = r.render(&world, pose);
        light.apply(&mut img.rgb, k);
        let f = ex.extract(&img.rgb, 320, 240).unwrap();
        let est = loc.update(&f.global);
        let truth_node = (0..node_pos.len())
            .min_by(|a, b| {
                let d =
                    |n: usize| (node_pos[n].x - pose.x).powi(2) + (node_pos[n].y - pose.y).powi(2);
                d(*a).total_cmp(&d(*b))
            })
            .unwrap();
        total += 1;
        within += ((est.node as i64 - truth_node as i64).abs() <= 2) as usize;
        if let Some(pv) = prev {
            max_jump = max_jump.max((est.node as i64 - pv as i64).abs());
        }
        prev = Some(est.node);
        s += 0.2;
        k += 1;
    }
    let _ = std::fs::remove_dir_all(&dir);
    let rate = within as f64 / total as f64;
    println!(
        "localization: {within}/{total} = {:.1}% within +-2 nodes, largest jump {max_jump} nodes",
        rate * 100.0
    );
    assert!(
        rate >= 0.95,
        "only {:.1}% of {total} frames within +-2 nodes",
        rate * 100.0
    );
    assert!(max_jump <= 3, "the estimate jumped {max_jump} nodes");
}
