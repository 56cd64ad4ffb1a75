//! `pixelnav traversability learn` on a taught simulator run, and the learned head through
//! `pixelnav inspect traversability`: real processes, real files.

mod common;

use common::{json, repo, run_err, run_ok, scratch};

use std::path::{Path, PathBuf};

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// A view from Space 1's route, 6 m in, with its ground truth: (frame, mask).
fn space1_route_view(dir: &Path) -> (PathBuf, PathBuf) {
    let (frame, truth, both) = (dir.join("f.png"), dir.join("t.png"), dir.join("b.png"));
    run_ok(&[
        "sim",
        "render",
        "--world",
        &s(&repo("config/worlds/space1.toml")),
        "--at",
        "6",
        "--out",
        &s(&both),
        "--frame-out",
        &s(&frame),
        "--mask-out",
        &s(&truth),
    ]);
    (frame, truth)
}

/// `pixelnav inspect traversability FRAME --gt TRUTH --model HEAD --json` and `extra` flags.
fn inspect(frame: &Path, truth: &Path, head: &Path, extra: &[&str]) -> serde_json::Value {
    let (frame, truth, head) = (s(frame), s(truth), s(head));
    let mut args = vec![
        "inspect",
        "traversability",
        &frame,
        "--gt",
        &truth,
        "--model",
        &head,
        "--json",
    ];
    args.extend_from_slice(extra);
    json(String::from_utf8_lossy(&run_ok(&args).stdout).trim())
}

#[test]
fn a_head_learned_from_the_teach_run_masks_the_route_and_refuses_another_extractor() {
    let dir = scratch(&format!("pixelnav-trav-learn-{}", std::process::id()));
    let teach = dir.join("teach");
    let world = s(&repo("config/worlds/space1.toml"));
    run_ok(&[
        "sim",
        "teach",
        "--world",
        &world,
        "--out",
        &s(&teach),
        "--every",
        "2",
        "--quiet",
    ]);
    let model = dir.join("head.json");
    let labels = dir.join("labels.png");
    let out = run_ok(&[
        "traversability",
        "learn",
        "--teach",
        &s(&teach),
        "--out",
        &s(&model),
        "--labels-out",
        &s(&labels),
        "--quiet",
    ]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("learned from"));
    assert!(labels.is_file());
    let m = json(&std::fs::read_to_string(&model).unwrap());
    assert_eq!(m["format"], 1);
    assert!(m["extractor"]["model"].as_str().unwrap().contains("xfeat"));
    assert_eq!(m["extractor"]["sha256"].as_str().unwrap().len(), 64);
    assert!(m["training"]["positive_cells"].as_u64().unwrap() > 1000);
    assert!(m["training"]["positive_accuracy"].as_f64().unwrap() > 0.9);

    let (frame, truth) = space1_route_view(&dir);
    let mask = dir.join("mask.png");
    let report = inspect(&frame, &truth, &model, &["--mask-out", &s(&mask)]);
    assert_eq!(report["mode"], "learned");
    let iou = report["iou"].as_f64().unwrap();
    assert!(
        iou > 0.75,
        "IoU of the learned head on its own route: {iou}"
    );
    let img = image::open(&mask).unwrap().to_luma8();
    assert_eq!(
        img.dimensions(),
        (320, 240),
        "the mask has the image's size"
    );
    assert_eq!(
        img.get_pixel(160, 235)[0],
        255,
        "the floor ahead is traversable"
    );
    assert_eq!(img.get_pixel(160, 10)[0], 0, "above the horizon is not");

    // The same head with another extractor is refused, naming both.
    let method = dir.join("method.toml");
    std::fs::write(
        &method,
        format!(
            "[traversability]\nfeatures_model = \"{}\"\n",
            repo("models/aliked-t16-240x320.onnx").display()
        ),
    )
    .unwrap();
    let err = run_err(&[
        "inspect",
        "traversability",
        &s(&frame),
        "--model",
        &s(&model),
        "--method",
        &s(&method),
    ]);
    assert!(err.contains("learned with the extractor"), "{err}");
    assert!(err.contains("aliked-t16"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_prior_learned_from_renders_with_true_masks_masks_a_world_it_never_saw() {
    let dir = scratch(&format!("pixelnav-trav-prior-{}", std::process::id()));
    let data = dir.join("ds");
    run_ok(&[
        "sim",
        "dataset",
        "--world",
        &s(&repo("config/worlds/training/office.toml")),
        "--count",
        "60",
        "--vary-appearance",
        "--seed",
        "2",
        "--out",
        &s(&data),
    ]);
    let prior = dir.join("prior.json");
    let out = run_ok(&[
        "traversability",
        "learn",
        "--dataset",
        &s(&data),
        "--out",
        &s(&prior),
        "--quiet",
    ]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("prior learned from 60 frames"));
    let m = json(&std::fs::read_to_string(&prior).unwrap());
    assert_eq!(m["training"]["labels"], "truth_masks");
    assert_eq!(
        m["prototypes"].as_array().unwrap().len(),
        0,
        "no anomaly gate"
    );
    assert_eq!(m["horizon_fraction"], 0.0);
    assert!(m["row_weight"].as_f64().unwrap() > 0.0, "floor lies low");

    // Space 1, 6 m along its route: the prior learned here (which never saw it) and the shipped
    // one (whose data has Space 1 renders: it must load and agree with the extractor).
    let (frame, truth) = space1_route_view(&dir);
    for head in [prior.clone(), repo("models/traversability-prior.json")] {
        let iou = inspect(&frame, &truth, &head, &[])["iou"].as_f64().unwrap();
        assert!(iou > 0.8, "{}: IoU {iou}", head.display());
    }

    // A dataset without frames is refused, naming its index.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("index.csv"), "image,mask\n").unwrap();
    let err = run_err(&[
        "traversability",
        "learn",
        "--dataset",
        &s(&empty),
        "--out",
        &s(&dir.join("x.json")),
    ]);
    assert!(
        err.contains("index.csv") && err.contains("no frames"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_learning_input_names_the_file_and_reason() {
    let dir = scratch(&format!("pixelnav-trav-bad-{}", std::process::id()));
    let images = dir.join("images");
    std::fs::create_dir_all(&images).unwrap();
    let frame = images.join("000000.png");
    run_ok(&[
        "sim",
        "render",
        "--world",
        &s(&repo("config/worlds/space1.toml")),
        "--out",
        &s(&dir.join("both.png")),
        "--frame-out",
        &s(&frame),
    ]);
    std::fs::copy(&frame, images.join("000001.png")).unwrap();
    let traj = dir.join("t.tum");
    let out = s(&dir.join("m.json"));
    let learn = |tum: &str| {
        std::fs::write(&traj, tum).unwrap();
        run_err(&[
            "traversability",
            "learn",
            "--images",
            &s(&images),
            "--trajectory",
            &s(&traj),
            "--out",
            &out,
            "--quiet",
        ])
    };
    let err = learn("0 0 0 0 0 0 0 1\n");
    assert!(
        err.contains("t.tum") && err.contains("1 poses for 2 images"),
        "{err}"
    );
    // Two poses in one place: nothing driven, nothing learned, no file written.
    let err = learn("0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 1\n");
    assert!(err.contains("driven-ground cells"), "{err}");
    assert!(!dir.join("m.json").exists());
    // A method asking for the learned mode without a model.
    let method = dir.join("method.toml");
    std::fs::write(&method, "[traversability]\nmode = \"learned\"\n").unwrap();
    let err = run_err(&[
        "inspect",
        "traversability",
        &s(&frame),
        "--method",
        &s(&method),
    ]);
    assert!(err.contains("traversability.learned_model"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
