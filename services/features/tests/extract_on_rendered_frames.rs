//! The shipped ALIKED model through ONNX Runtime on simulator frames.

use pixelnav_config::RobotConfig;
use pixelnav_features::{Extractor, FeaturesConfig};
use pixelnav_sim::render::{Pose, Renderer};
use pixelnav_sim::world::World;
use pixelnav_twoview::matching::{MatchConfig, mutual_nearest};

fn repo(p: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(p)
}

fn extractor() -> Extractor {
    pixelnav_inference::runtime::ensure(None).expect("ONNX Runtime set-up");
    let cfg = FeaturesConfig {
        model: repo("models/aliked-n16-240x320.onnx"),
        ..FeaturesConfig::default()
    };
    Extractor::new(cfg).expect("load the shipped ALIKED model")
}

/// A view of Space 1 from near the start of its route, ONNX Runtime ready.
fn space1_view() -> pixelnav_sim::render::Rendered {
    pixelnav_inference::runtime::ensure(None).expect("ONNX Runtime set-up");
    let robot = RobotConfig::load(repo("config/robot.toml")).unwrap();
    let world = World::load(repo("config/worlds/space1.toml")).unwrap();
    Renderer::new(robot.camera)
        .unwrap()
        .render(&world, Pose::new(1.0, 0.0, 0.0))
}

#[test]
fn keypoints_and_descriptors_on_a_textured_view_match_a_nearby_view() {
    let robot = RobotConfig::load(repo("config/robot.toml")).unwrap();
    let world = World::load(repo("config/worlds/space1.toml")).unwrap();
    let r = Renderer::new(robot.camera).unwrap();
    let a = r.render(&world, Pose::new(1.0, 0.0, 0.0));
    let b = r.render(&world, Pose::new(1.3, 0.1, 0.05));
    let mut ex = extractor();
    let fa = ex.extract(&a.rgb, 320, 240).unwrap();
    let fb = ex.extract(&b.rgb, 320, 240).unwrap();
    eprintln!("keypoints {} {}", fa.keypoints.len(), fb.keypoints.len());
    assert!(fa.keypoints.len() >= 64, "{} keypoints", fa.keypoints.len());
    assert_eq!(fa.dim, 128);
    for i in 0..fa.keypoints.len() {
        let n: f32 = fa.descriptor(i).iter().map(|v| v * v).sum();
        assert!((n - 1.0).abs() < 1e-3);
    }
    let g: f32 = fa.global.iter().map(|v| v * v).sum();
    assert!((g - 1.0).abs() < 1e-3);
    let m = mutual_nearest(
        &fa.descriptors,
        &fb.descriptors,
        128,
        &MatchConfig::default(),
    );
    eprintln!("matches {}", m.len());
    assert!(
        m.len() >= 40,
        "only {} matches between views 30 cm apart",
        m.len()
    );
    // Global descriptors: the nearby view is closer than a view from elsewhere in the world.
    let far = r.render(&world, Pose::new(10.0, 6.0, 1.57));
    let ff = ex.extract(&far.rgb, 320, 240).unwrap();
    let dot = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f32>();
    assert!(dot(&fa.global, &fb.global) > dot(&fa.global, &ff.global));
}

#[test]
fn a_model_with_the_wrong_outputs_is_a_clear_error() {
    pixelnav_inference::runtime::ensure(None).expect("ONNX Runtime set-up");
    let cfg = FeaturesConfig {
        model: repo("models/does-not-exist.onnx"),
        ..FeaturesConfig::default()
    };
    let e = Extractor::new(cfg)
        .err()
        .expect("missing model")
        .to_string();
    assert!(
        e.contains("does-not-exist.onnx") && e.contains("not found"),
        "{e}"
    );
}

#[test]
fn the_shipped_disk_model_works_through_the_same_interface() {
    let a = space1_view();
    let mut ex = Extractor::new(FeaturesConfig {
        model: repo("models/disk-240x320.onnx"),
        ..FeaturesConfig::default()
    })
    .unwrap();
    let f = ex.extract(&a.rgb, 320, 240).unwrap();
    assert_eq!(f.dim, 128);
    assert!(
        f.keypoints.len() >= 64,
        "{} DISK keypoints",
        f.keypoints.len()
    );
}

/// XFeat (config/method-xfeat.toml): 64-dimensional descriptors through the same interface,
/// matching a view 30 cm away as ALIKED does.
#[test]
fn the_shipped_xfeat_model_matches_a_nearby_view() {
    let robot = RobotConfig::load(repo("config/robot.toml")).unwrap();
    let world = World::load(repo("config/worlds/space1.toml")).unwrap();
    let r = Renderer::new(robot.camera).unwrap();
    let a = r.render(&world, Pose::new(1.0, 0.0, 0.0));
    let b = r.render(&world, Pose::new(1.3, 0.1, 0.05));
    let mut ex = Extractor::new(FeaturesConfig {
        model: repo("models/xfeat-240x320.onnx"),
        threshold: 0.05,
        ..FeaturesConfig::default()
    })
    .unwrap();
    let fa = ex.extract(&a.rgb, 320, 240).unwrap();
    let fb = ex.extract(&b.rgb, 320, 240).unwrap();
    assert_eq!(fa.dim, 64);
    assert!(fa.keypoints.len() >= 64, "{} keypoints", fa.keypoints.len());
    let m = mutual_nearest(
        &fa.descriptors,
        &fb.descriptors,
        64,
        &MatchConfig::default(),
    );
    eprintln!(
        "XFeat: keypoints {} {}, matches {}",
        fa.keypoints.len(),
        fb.keypoints.len(),
        m.len()
    );
    assert!(
        m.len() >= 40,
        "only {} matches between views 30 cm apart",
        m.len()
    );
}

#[test]
fn a_separate_global_descriptor_model_is_pooled_with_gem() {
    // The DINOv2 path (AnyLoc) with a model that has the same interface: here the ALIKED file,
    // whose `descriptors` output stands in for DINOv2's patch features.
    let a = space1_view();
    let mut cfg = FeaturesConfig {
        model: repo("models/aliked-n16-240x320.onnx"),
        ..FeaturesConfig::default()
    };
    let plain = Extractor::new(cfg.clone())
        .unwrap()
        .extract(&a.rgb, 320, 240)
        .unwrap();
    cfg.global.model = Some(repo("models/aliked-n16-240x320.onnx"));
    let with = Extractor::new(cfg)
        .unwrap()
        .extract(&a.rgb, 320, 240)
        .unwrap();
    assert_eq!(with.global.len(), plain.global.len());
    let n: f32 = with.global.iter().map(|v| v * v).sum();
    assert!((n - 1.0).abs() < 1e-3);
    // Normalised input differs from the local model's 0..1 input, so the descriptor differs.
    assert_ne!(with.global, plain.global);
}
