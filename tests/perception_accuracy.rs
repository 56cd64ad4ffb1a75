//! Perception against ground truth: the relative yaw of rendered view pairs with known poses, and
//! the traversability model's IoU on frames of worlds it was never trained on.

mod common;

use pixelnav_config::RobotConfig;
use pixelnav_features::{Extractor, FeaturesConfig};
use pixelnav_sim::appearance::{Appearance, SplitMix64};
use pixelnav_sim::geometry::Vec2;
use pixelnav_sim::render::{Pose, Renderer};
use pixelnav_sim::world::World;
use pixelnav_subgoal::{Features, YawStatus, relative_yaw};
use pixelnav_traversability::{
    NearestObstacleErrors, Segmenter, TraversabilityConfig, iou, nearest_obstacle_errors,
};

/// Bounds on the columns whose nearest obstacle is more than 4 rows off (see
/// `traversability_iou_on_worlds_never_seen_in_training`).
const PHANTOM_MAX: f64 = 0.06;
const MISSED_MAX: f64 = 0.01;

fn repo(p: &str) -> std::path::PathBuf {
    common::root().join(p)
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn yaw_of_rendered_pairs_with_known_relative_yaw() {
    pixelnav_inference::runtime::ensure(None).unwrap();
    let robot = RobotConfig::load(repo("config/robot.toml")).unwrap();
    let method = repo("config/method.toml");
    let fcfg: FeaturesConfig = pixelnav_config::load_section(&method, "features").unwrap();
    let mut ex = Extractor::new(FeaturesConfig {
        model: repo("models/aliked-n16-240x320.onnx"),
        ..fcfg
    })
    .unwrap();
    let scfg = pixelnav_subgoal::load_config(&method).unwrap();
    let r = Renderer::new(robot.camera).unwrap();
    let k = robot.camera.intrinsics;
    let mut rng = SplitMix64(42);
    let (mut errors, mut failed) = (Vec::new(), 0);
    for world in ["space1", "space2"] {
        let w = World::load(repo(&format!("config/worlds/{world}.toml"))).unwrap();
        for i in 0..60 {
            // A view along the route, and a second one up to 0.8 m ahead, turned by up to
            // +-20 degrees, under another light: what the robot sees versus a subgoal image.
            let s = w.route.length() * (i as f64 + 0.5) / 60.0;
            let (p, h) = w.route.at(s);
            let a = Pose::new(p.x, p.y, h + 0.1 * (rng.uniform() - 0.5));
            let yaw = (rng.uniform() - 0.5) * 40f64.to_radians();
            let ahead = a.to_world(Vec2::new(
                0.2 + 0.6 * rng.uniform(),
                0.2 * (rng.uniform() - 0.5),
            ));
            let b = Pose::new(ahead.x, ahead.y, a.theta + yaw);
            if w.collides(b.position(), 0.3).is_some() {
                continue;
            }
            let ia = r.render(&w, a);
            let mut ib = r.render(&w, b);
            Appearance {
                brightness: 0.85,
                temperature_shift_k: -800.0,
                noise_sigma: 2.0,
            }
            .apply(&mut ib.rgb, i);
            let fa = ex.extract(&ia.rgb, 320, 240).unwrap();
            let fb = ex.extract(&ib.rgb, 320, 240).unwrap();
            let pa: Vec<(f64, f64)> = fa
                .keypoints
                .iter()
                .map(|k| (k.x as f64, k.y as f64))
                .collect();
            let pb: Vec<(f64, f64)> = fb
                .keypoints
                .iter()
                .map(|k| (k.x as f64, k.y as f64))
                .collect();
            let est = relative_yaw(
                &k,
                &Features {
                    points: &pa,
                    descriptors: &fa.descriptors,
                    dim: fa.dim,
                },
                &Features {
                    points: &pb,
                    descriptors: &fb.descriptors,
                    dim: fb.dim,
                },
                &scfg.paper,
            );
            if est.status != YawStatus::Ok {
                failed += 1;
                continue;
            }
            errors.push((est.alpha - yaw).to_degrees().abs());
        }
    }
    let n = errors.len();
    let median = percentile(&mut errors, 0.5);
    let p95 = percentile(&mut errors, 0.95);
    println!(
        "yaw on {n} rendered pairs ({failed} without a pose): median error {median:.2} deg, 95th percentile {p95:.2} deg"
    );
    assert!(n >= 100, "only {n} pairs gave a pose ({failed} failed)");
    assert!(median <= 1.0, "median {median:.2} deg");
    assert!(p95 <= 3.0, "95th percentile {p95:.2} deg");
}

/// The shipped traversability network and a renderer at the robot's camera.
fn shipped_segmenter() -> (Segmenter, Renderer) {
    pixelnav_inference::runtime::ensure(None).unwrap();
    let robot = RobotConfig::load(repo("config/robot.toml")).unwrap();
    let tcfg: TraversabilityConfig =
        pixelnav_config::load_section(repo("config/method.toml"), "traversability").unwrap();
    let seg = Segmenter::new(TraversabilityConfig {
        model: repo("models/traversability-tiny.onnx"),
        ..tcfg
    })
    .unwrap();
    (seg, Renderer::new(robot.camera).unwrap())
}

#[test]
fn the_wood_floor_of_space2s_hall_entrance_is_floor() {
    // Where the hall's planks run away from the camera, a network trained without turned wood
    // floors (models/README.md) saw wall panelling: IoU down to 0.71, and the robot froze.
    let (mut seg, r) = shipped_segmenter();
    let w = World::load(repo("config/worlds/space2.toml")).unwrap();
    for s in [1.0, 1.5, 1.8, 2.0, 2.2, 2.5, 2.8, 3.2] {
        let (p, h) = w.route.at(s);
        let img = r.render(&w, Pose::new(p.x, p.y, h));
        let m = seg
            .mask(&img.rgb, img.width as usize, img.height as usize)
            .unwrap();
        let v = iou(&m, &img.mask);
        assert!(v >= 0.93, "IoU {v:.3} at {s} m along the route");
    }
}

#[test]
fn traversability_iou_on_worlds_never_seen_in_training() {
    let (mut seg, r) = shipped_segmenter();
    let mut rng = SplitMix64(7);
    let (mut inter, mut union) = (0u64, 0u64);
    let mut per_frame = Vec::new();
    let mut nearest = NearestObstacleErrors::default();
    // The evaluation worlds (training used config/worlds/training/ only), with their target
    // obstacles, along and beside the route, under varied light.
    for (world, pert) in [
        ("space1", "perturbation-1"),
        ("space1", "perturbation-2"),
        ("space2", "perturbation-1"),
        ("space2", "perturbation-2"),
    ] {
        let w = World::load(repo(&format!("config/worlds/{world}.toml")))
            .unwrap()
            .with_perturbation(pert)
            .unwrap();
        for i in 0..25 {
            let (p, h) = w.route.at(w.route.length() * rng.uniform());
            let pose = Pose::new(
                p.x + 0.3 * (rng.uniform() - 0.5),
                p.y + 0.3 * (rng.uniform() - 0.5),
                h + 0.6 * (rng.uniform() - 0.5),
            );
            if w.collides(pose.position(), 0.3).is_some() {
                continue;
            }
            let mut img = r.render(&w, pose);
            Appearance {
                brightness: 0.8 + 0.4 * rng.uniform(),
                temperature_shift_k: 2000.0 * (rng.uniform() - 0.5),
                noise_sigma: 3.0,
            }
            .apply(&mut img.rgb, i);
            let m = seg.mask(&img.rgb, 320, 240).unwrap();
            per_frame.push(iou(&m, &img.mask));
            nearest.add(nearest_obstacle_errors(&m, &img.mask, 320, 240, 4));
            for (a, b) in m.iter().zip(&img.mask) {
                inter += (*a != 0 && *b != 0) as u64;
                union += (*a != 0 || *b != 0) as u64;
            }
        }
    }
    let total = inter as f64 / union as f64;
    let worst = per_frame.iter().copied().fold(1.0, f64::min);
    println!(
        "traversability IoU at threshold 0.95 on {} held-out frames: {total:.3} (worst frame {worst:.3})",
        per_frame.len()
    );
    println!(
        "nearest obstacle per column more than 4 rows off: phantom (nearer) {:.3}, missed (farther) {:.3} of {} columns",
        nearest.phantom_rate(),
        nearest.missed_rate(),
        nearest.columns
    );
    assert!(total >= 0.95, "IoU {total:.3}");
    // Phantom obstacles freeze the robot, missed ones hit it: bounds from the shipped network
    // (see models/README.md).
    assert!(
        nearest.phantom_rate() <= PHANTOM_MAX,
        "phantom rate {:.3}",
        nearest.phantom_rate()
    );
    assert!(
        nearest.missed_rate() <= MISSED_MAX,
        "missed rate {:.3}",
        nearest.missed_rate()
    );
}
