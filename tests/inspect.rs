//! `pixelnav inspect ...` on simulator images, checked against ground truth where it exists.

mod common;

use std::path::{Path, PathBuf};

use common::{json, run_err, run_ok};

fn repo(p: &str) -> String {
    common::root().join(p).display().to_string()
}

struct Dir(PathBuf);

impl Dir {
    fn new(tag: &str) -> Dir {
        let d = std::env::temp_dir().join(format!("pixelnav-inspect-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        Dir(d)
    }
    fn p(&self, f: &str) -> String {
        self.0.join(f).display().to_string()
    }
}

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Renders a view of a world: the frame and its ground-truth mask.
fn render(dir: &Dir, name: &str, world: &str, pose: &str, extra: &[&str]) -> (String, String) {
    let (f, m) = (
        dir.p(&format!("{name}.png")),
        dir.p(&format!("{name}-mask.png")),
    );
    let world = repo(&format!("config/worlds/{world}.toml"));
    let (robot, both) = (
        repo("config/robot.toml"),
        dir.p(&format!("{name}-both.png")),
    );
    let mut args = vec!["sim", "render", "--world", &world, "--pose", pose];
    args.extend(["--robot", &robot, "--out", &both]);
    args.extend(["--frame-out", &f, "--mask-out", &m]);
    args.extend_from_slice(extra);
    run_ok(&args);
    (f, m)
}

fn inspect(args: &[&str]) -> serde_json::Value {
    inspect_with("config/method.toml", args)
}

/// `pixelnav inspect ARGS --json` with the method file `method` (relative to the repository).
fn inspect_with(method: &str, args: &[&str]) -> serde_json::Value {
    let (robot, method) = (repo("config/robot.toml"), repo(method));
    let mut all = vec!["inspect"];
    all.extend_from_slice(args);
    all.extend(["--json", "--robot", &robot, "--method", &method]);
    let out = run_ok(&all);
    json(String::from_utf8_lossy(&out.stdout).trim())
}

#[test]
fn traversability_reports_iou_against_the_ground_truth() {
    let d = Dir::new("trav");
    let (f, m) = render(
        &d,
        "a",
        "space2",
        "2.0,-0.5,-5",
        &["--perturbation", "perturbation-1"],
    );
    let r = inspect(&["traversability", &f, "--gt", &m, "--out", &d.p("t.png")]);
    assert!(r["iou"].as_f64().unwrap() >= 0.8, "{r}");
    let frac = r["traversable_fraction"].as_f64().unwrap();
    assert!(frac > 0.1 && frac < 0.6, "{r}");
    assert!(Path::new(&d.p("t.png")).is_file());
}

#[test]
fn a_tilted_camera_gets_the_network_its_level_view() {
    // config/robot-realistic.toml's camera looks 5 deg down through a distorting lens: the
    // shipped network, trained on level images, misses the far floor unless it sees the level
    // view ([traversability] level_camera, on in config/method.toml).
    let d = Dir::new("level");
    let robot = repo("config/robot-realistic.toml");
    let off = d.p("off.toml");
    std::fs::write(
        &off,
        format!(
            "base = {:?}\n[traversability]\nlevel_camera = false\n",
            repo("config/method.toml")
        ),
    )
    .unwrap();
    for (world, pose) in [("space1", "2.5,0.1,0"), ("space2", "3.0,-0.3,5")] {
        let (f, m) = (
            d.p(&format!("{world}.png")),
            d.p(&format!("{world}-mask.png")),
        );
        let w = repo(&format!("config/worlds/{world}.toml"));
        let both = d.p("both.png");
        run_ok(&[
            "sim",
            "render",
            "--world",
            &w,
            "--pose",
            pose,
            "--robot",
            &robot,
            "--out",
            &both,
            "--frame-out",
            &f,
            "--mask-out",
            &m,
        ]);
        let iou = |method: &str| {
            let out = run_ok(&[
                "inspect",
                "traversability",
                &f,
                "--gt",
                &m,
                "--json",
                "--robot",
                &robot,
                "--method",
                method,
            ]);
            json(String::from_utf8_lossy(&out.stdout).trim())["iou"]
                .as_f64()
                .unwrap()
        };
        let (level, tilted) = (iou(&repo("config/method.toml")), iou(&off));
        assert!(level >= 0.93, "{world}: level view IoU {level}");
        assert!(
            level > tilted + 0.05,
            "{world}: level view {level}, tilted image {tilted}"
        );
    }
    // --level-out shows what the network saw: the level view, at the frame's size, not the frame.
    let seen = |method: &str, name: &str| {
        let out = d.p(name);
        run_ok(&[
            "inspect",
            "traversability",
            &d.p("space1.png"),
            "--robot",
            &robot,
            "--method",
            method,
            "--level-out",
            &out,
        ]);
        image::open(out).unwrap().to_rgb8()
    };
    let (level, frame) = (
        seen(&repo("config/method.toml"), "l.png"),
        seen(&off, "f.png"),
    );
    assert_eq!(level.dimensions(), (320, 240));
    assert_eq!(frame.dimensions(), (320, 240));
    let differing = level
        .pixels()
        .zip(frame.pixels())
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        differing > 320 * 240 / 2,
        "level view = frame in {differing} pixels"
    );
}

#[test]
fn match_gives_the_known_yaw_for_any_size_and_grey_input() {
    let d = Dir::new("match");
    let (a, _) = render(&d, "a", "space1", "9.9,3.0,88", &[]);
    let (b, _) = render(&d, "b", "space1", "9.93,3.6,94", &["--brightness", "0.85"]);
    let r = inspect(&[
        "match",
        &a,
        &b,
        "--fx",
        "160",
        "--fy",
        "160",
        "--cx",
        "160",
        "--cy",
        "120",
        "--out",
        &d.p("m.png"),
    ]);
    let yaw = r["yaw_deg"].as_f64().unwrap();
    assert!(
        (yaw - 6.0).abs() < 1.5,
        "B is turned 6 degrees left of A: {r}"
    );
    assert!(r["inliers"].as_u64().unwrap() >= 15);
    // The same pair, grey and twice the size: the intrinsics scale with the image.
    let (ga, gb) = (d.p("ga.png"), d.p("gb.png"));
    for (src, dst) in [(&a, &ga), (&b, &gb)] {
        let img = image::open(src).unwrap().grayscale().resize_exact(
            640,
            480,
            image::imageops::FilterType::Triangle,
        );
        img.save(dst).unwrap();
    }
    let r2 = inspect(&["match", &ga, &gb]);
    let yaw2 = r2["yaw_deg"].as_f64().unwrap();
    assert!((yaw2 - 6.0).abs() < 2.0, "grey, 640x480: {r2}");
    // Images of different sizes are refused with a reason.
    let err = run_err(&["inspect", "match", &a, &ga]);
    assert!(err.contains("same size"), "{err}");
}

#[test]
fn subgoal_puts_the_pixel_on_the_mask_toward_the_turn() {
    let d = Dir::new("subgoal");
    let (c, m) = render(&d, "c", "space1", "9.0,1.2,20", &[]);
    let (s, _) = render(&d, "s", "space1", "9.6,1.8,55", &[]);
    let r = inspect(&["subgoal", &c, &s, "--mask", &m, "--out", &d.p("s.png")]);
    assert_eq!(r["status"], "Ok", "{r}");
    assert!(
        r["alpha_deg"].as_f64().unwrap() > 10.0,
        "the subgoal view is turned left: {r}"
    );
    let px = r["pixel"].as_array().unwrap();
    let (u, v) = (
        px[0].as_f64().unwrap() as u32,
        px[1].as_f64().unwrap() as u32,
    );
    let mask = image::open(&m).unwrap().to_luma8();
    assert!(
        mask.get_pixel(u, v)[0] > 127,
        "the pixel ({u},{v}) is traversable"
    );
    assert!(u < 160, "left of centre for a left turn: {r}");
}

#[test]
fn controller_plans_toward_the_subgoal_and_shows_rollouts() {
    let d = Dir::new("ctrl");
    let (f, m) = render(&d, "f", "space1", "1.0,0.0,0", &[]);
    let r = inspect(&[
        "controller",
        &f,
        "--mask",
        &m,
        "--subgoal",
        "200,150",
        "--out",
        &d.p("c.png"),
    ]);
    assert!(r["v"].as_f64().unwrap() > 0.0, "{r}");
    assert!(r["obstacle_points"].as_u64().unwrap() > 0);
    let end = r["trajectory"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .as_array()
        .unwrap()
        .clone();
    assert!(
        end[0].as_f64().unwrap() > 0.3 && end[1].as_f64().unwrap() < 0.0,
        "forward and to the right: {end:?}"
    );
}

#[test]
fn localize_finds_the_node_of_a_view_from_the_taught_route() {
    let d = Dir::new("loc");
    let teach = d.p("teach");
    let (world, robot) = (repo("config/worlds/space1.toml"), repo("config/robot.toml"));
    let method = repo("config/method.toml");
    // The trajectory 1.7 times too long, as a monocular odometry's may be.
    run_ok(&[
        "sim", "teach", "--world", &world, "--out", &teach, "--quiet", "--robot", &robot,
        "--scale", "1.7",
    ]);
    let graph = d.p("g.pnvg");
    run_ok(&[
        "graph",
        "build",
        "--teach",
        &teach,
        "--out",
        &graph,
        "--quiet",
        "--downsample",
        "10",
        "--method",
        &method,
        "--robot",
        &robot,
    ]);
    // The build measured that scale against the teach run's wheel odometry and stored it, so
    // that metres along the graph are metres.
    let info = run_ok(&["graph", "info", &graph, "--json"]);
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    let scale = info["runs"][0]["metres_per_unit"].as_f64().unwrap();
    assert!((scale * 1.7 - 1.0).abs() < 0.02, "{scale}");
    // An odometry that cannot measure it is refused with its file, before any feature is made.
    let (frames, traj) = (format!("{teach}/frames"), format!("{teach}/trajectory.tum"));
    let odometry = std::fs::read_to_string(format!("{teach}/odometry.tum")).unwrap();
    let short = d.p("short.tum");
    std::fs::write(
        &short,
        odometry.lines().take(10).collect::<Vec<_>>().join("\n"),
    )
    .unwrap();
    let never = d.p("never.pnvg");
    let build = |odometry: &[&str]| {
        let mut args = vec!["graph", "build", "--images", &frames, "--trajectory", &traj];
        for o in odometry {
            args.extend(["--odometry", o]);
        }
        args.extend(["--out", &never, "--method", &method, "--quiet"]);
        run_err(&args)
    };
    let e = build(&[&short]);
    assert!(
        e.contains("short.tum: cannot measure the scale of") && e.contains("too little"),
        "{e}"
    );
    let e = build(&[&short, &short]);
    assert!(e.contains("one --odometry per --images folder"), "{e}");
    assert!(!Path::new(&never).exists(), "nothing written");
    // --no-odometry takes the trajectory as metric, as graphs were before the scale was measured.
    let as_is = d.p("as-is.pnvg");
    run_ok(&[
        "graph",
        "build",
        "--teach",
        &teach,
        "--no-odometry",
        "--no-features",
        "--out",
        &as_is,
        "--method",
        &method,
        "--quiet",
    ]);
    let info = run_ok(&["graph", "info", &as_is, "--json"]);
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert!(info["runs"][0].get("metres_per_unit").is_none(), "{info}");
    // The teach run passes (4, 0) heading east at frame ~250/... : a view there, in other light.
    let (q, _) = render(&d, "q", "space1", "4.0,0.1,2", &["--brightness", "0.9"]);
    let r = inspect(&["localize", &q, "--graph", &graph, "--out", &d.p("l.png")]);
    let best = &r["top"][0];
    let img = best["image"].as_str().unwrap();
    let frame: usize = img
        .trim_end_matches(".png")
        .rsplit('/')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // Teach frames are 4 cm apart from x = 0: frame 100 is near x = 4.
    assert!(
        (frame as f64 - 100.0).abs() <= 25.0,
        "best node image {img}: {r}"
    );
    // Another extractor's descriptors are refused by the graph's record of its own, before any
    // length is compared.
    let xfeat = repo("config/method-xfeat.toml");
    let err = run_err(&[
        "inspect",
        "localize",
        &q,
        "--graph",
        &graph,
        "--method",
        &xfeat,
        "--out",
        &d.p("x.png"),
    ]);
    assert!(
        err.contains("g.pnvg")
            && err.contains("aliked-n16-240x320.onnx")
            && err.contains("rebuild the graph"),
        "{err}"
    );
}

#[test]
fn unreadable_images_are_clear_errors() {
    let d = Dir::new("bad");
    std::fs::write(d.p("bad.png"), b"not a png").unwrap();
    let err = run_err(&["inspect", "traversability", &d.p("bad.png")]);
    assert!(
        err.contains("bad.png") && err.contains("not a readable image"),
        "{err}"
    );
}

#[test]
fn an_out_of_range_method_value_names_the_file_and_the_key() {
    let d = Dir::new("badcfg");
    let (frame, _) = render(&d, "v", "space1", "0,0,0", &[]);
    let method = d.p("method.toml");
    let refused = |subgoal: &str| {
        std::fs::write(
            &method,
            format!("base = {:?}\n{subgoal}", repo("config/method.toml")),
        )
        .unwrap();
        let robot = repo("config/robot.toml");
        run_err(&[
            "inspect", "subgoal", &frame, &frame, "--method", &method, "--robot", &robot,
        ])
    };
    let err = refused("[subgoal.bearing]\ngain = 2.0\n");
    assert!(
        err.contains("method.toml")
            && err.contains("subgoal.bearing.gain")
            && err.contains("[0, 1]"),
        "{err}"
    );
    // A key of the flat [subgoal] of before says where it went.
    let err = refused("[subgoal]\nbearing_gain = 0.5\n");
    assert!(
        err.contains("method.toml")
            && err.contains("subgoal.bearing_gain moved to [subgoal.bearing] gain"),
        "{err}"
    );
}

/// Rotation matrix of a unit quaternion (TUM's qx qy qz qw).
fn quat_matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let [x, y, z, w] = q.map(|v| v / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

#[test]
fn match_recovers_the_yaw_of_real_near_pure_rotations() {
    // TUM RGB-D fr1/rpy (real photographs, motion-capture ground truth): a camera turning on the
    // spot, what a robot does at a corner. The yaw of x_b = R x_a, R = R_b^T R_a, positive when B
    // is turned left, as `inspect match` reports it.
    let dir = common::root().join("tests/data/real-pairs/tum-fr1-rpy");
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
    let poses: std::collections::HashMap<String, ([[f64; 3]; 3], [f64; 3])> = read("poses.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let f = |i: usize| v[i].parse::<f64>().unwrap();
            let q = quat_matrix([f(4), f(5), f(6), f(7)]);
            (v[0].to_string(), (q, [f(1), f(2), f(3)]))
        })
        .collect();
    let cam: Vec<String> = read("camera.txt")
        .split_whitespace()
        .map(String::from)
        .collect();
    // The default and the method with the rotation-only model and guided matching, which must
    // be at least as good where the camera turns on the spot.
    for method in ["config/method.toml", "config/method-robust-matching.toml"] {
        let mut errors = Vec::new();
        for line in read("pairs.csv").lines().skip(1) {
            let (a, b) = line.split_once(',').unwrap();
            let ((ra, ta), (rb, tb)) = (&poses[a], &poses[b]);
            let baseline = (0..3).map(|i| (ta[i] - tb[i]).powi(2)).sum::<f64>().sqrt();
            if baseline > 0.02 {
                continue;
            }
            // R[0][j] = sum_k rb[k][0] ra[k][j].
            let r0 = |j: usize| (0..3).map(|k| rb[k][0] * ra[k][j]).sum::<f64>();
            let truth = r0(2).atan2(r0(0)).to_degrees();
            let (pa, pb) = (dir.join("images").join(a), dir.join("images").join(b));
            let r = inspect_with(
                method,
                &[
                    "match",
                    &pa.display().to_string(),
                    &pb.display().to_string(),
                    "--fx",
                    &cam[0],
                    "--fy",
                    &cam[1],
                    "--cx",
                    &cam[2],
                    "--cy",
                    &cam[3],
                ],
            );
            let err = r["yaw_deg"]
                .as_f64()
                .map_or(f64::INFINITY, |y| (y - truth).abs());
            errors.push((
                err,
                format!(
                    "{a} -> {b}: truth {truth:+.2}, {} ({})",
                    r["yaw_deg"], r["model"]
                ),
            ));
        }
        errors.sort_by(|x, y| x.0.total_cmp(&y.0));
        let solved = errors.iter().filter(|(e, _)| *e <= 2.0).count();
        // When written: 19 of 21 within 2 deg, median 0.61 deg (OpenCV's SIFT at full
        // resolution: 20, 0.85 deg; XFeat's config: 16, which this bar refuses).
        assert!(
            errors.len() >= 10
                && solved * 5 >= errors.len() * 4
                && errors[errors.len() / 2].0 < 1.0,
            "{method}: {solved} of {} solved within 2 deg: {:#?}",
            errors.len(),
            errors
        );
    }
}

#[test]
fn a_gpu_provider_without_a_gpu_is_one_clear_error() {
    if Path::new("/dev/nvidiactl").exists() {
        eprintln!("an NVIDIA GPU is here: the GPU check script covers this machine");
        return;
    }
    let d = Dir::new("gpu");
    let (frame, _) = render(&d, "v", "space1", "0,0,0", &[]);
    let robot = repo("config/robot.toml");
    for (provider, name) in [("cuda", "CUDA"), ("tensorrt", "TensorRT")] {
        let method = d.p(&format!("{provider}.toml"));
        let text = format!(
            "base = {:?}\n[features.inference]\nprovider = {provider:?}\n",
            repo("config/method.toml")
        );
        std::fs::write(&method, text).unwrap();
        let (code, err) = common::run_failing(&[
            "inspect", "match", &frame, &frame, "--method", &method, "--robot", &robot,
        ]);
        assert_eq!(code, Some(1), "{err}");
        assert!(
            err.contains("aliked-n16-240x320.onnx")
                && err.contains(&format!("{name} execution provider unavailable"))
                && err.contains(&format!("provider = \"{provider}\""))
                && !err.contains("panicked")
                && err.trim().lines().count() == 1,
            "{err}"
        );
    }
}
