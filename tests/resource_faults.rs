//! Resource faults with real processes: the recorder on a full disk. The disk fills through
//! libs/files' fault seam (`PIXELNAV_FILES_FULL_AFTER_BYTES`: every write of the process past N
//! bytes fails with ENOSPC, as on a full file system), since a real small file system needs root.

mod common;

use std::time::Duration;

use common::{pixelnav, run_ok, scratch, start_recorder, unique_pipeline};

#[test]
fn the_recorder_on_a_full_disk_keeps_what_it_wrote_says_so_once_and_keeps_running() {
    let name = unique_pipeline("full");
    let dir = scratch(&format!("pixelnav-full-{name}"));
    let session = dir.join("session");
    let log = dir.join("recorder.log");
    let mut recorder = start_recorder(
        &name,
        &session,
        &[("PIXELNAV_FILES_FULL_AFTER_BYTES", "1000000")],
        std::fs::File::create(&log).unwrap().into(),
    );
    std::thread::sleep(Duration::from_millis(1500));
    run_ok(&[
        "bus",
        "publish-test",
        "--pipeline",
        &name,
        "--count",
        "60",
        "--rate",
        "20",
        "--width",
        "320",
        "--height",
        "240",
    ]);
    std::thread::sleep(Duration::from_millis(1000));
    assert!(
        recorder.try_wait().unwrap().is_none(),
        "the recorder keeps running on a full disk: {}",
        std::fs::read_to_string(&log).unwrap()
    );
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(recorder.id() as i32, libc::SIGTERM) };
    let status = recorder.wait().unwrap();
    let said = std::fs::read_to_string(&log).unwrap();
    println!("{said}");
    assert!(status.success(), "a clean stop: {status}");
    assert_eq!(
        said.matches("recording stopped").count(),
        1,
        "said once: {said}"
    );
    assert!(said.contains("No space left on device"), "{said}");

    // Everything on disk is whole: the manifest (the last one that fitted), every image.
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(session.join("session.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["format"], "pixelnav-session-1");
    let mut images = 0;
    for entry in std::fs::read_dir(session.join("frames")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.ends_with(".png"), "no half-written file left: {name}");
        let img = image::open(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((img.width(), img.height()), (320, 240));
        images += 1;
    }
    println!("{images} whole images kept of 60 frames");
    assert!(
        (1..60).contains(&images),
        "the disk filled part way: {images}"
    );
    // The lists name exactly the images on disk: one pose per image, as `graph build` needs.
    let lines = |f: &str| {
        std::fs::read_to_string(session.join(f))
            .unwrap()
            .lines()
            .count()
    };
    assert_eq!(lines("frames.csv"), images + 1, "header + a row per image");
    assert_eq!(lines("frames.tum"), images, "a pose per image");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Shared memory that cannot hold a publisher's first samples: one error naming the service, what
/// it needs and what /dev/shm has, before anything is touched (touching it would end in SIGBUS or
/// the OOM killer).
#[test]
fn shared_memory_too_small_for_a_topic_is_one_clear_error() {
    let name = unique_pipeline("shm");
    // 200000 x 200000 RGB: 120 GB a frame, more than any machine's /dev/shm.
    let (code, err) = common::run_failing(&[
        "bus",
        "publish-test",
        "--pipeline",
        &name,
        "--count",
        "1",
        "--width",
        "200000",
        "--height",
        "200000",
    ]);
    assert_eq!(code, Some(1), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one error: {err}");
    assert!(
        lines[0].contains(&format!("pixelnav/{name}/frame"))
            && lines[0].contains("MiB of shared memory")
            && lines[0].contains("/dev/shm has"),
        "{err}"
    );
}

/// Two users besides root: nobody, and a uid without a name.
const NOBODY: u32 = 65534;
const OTHER: u32 = 65533;

/// `pixelnav ARGS` as the user `uid`, from a copy of the binary that user may run.
fn as_user(uid: u32, exe_dir: &std::path::Path, args: &[&str]) -> std::process::Output {
    use std::os::unix::process::CommandExt;
    let mut c = std::process::Command::new(exe_dir.join("pixelnav"));
    c.args(args)
        .current_dir(exe_dir)
        .env_remove("XDG_RUNTIME_DIR");
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        c.pre_exec(move || {
            if libc::setgroups(0, std::ptr::null()) != 0
                || libc::setgid(uid) != 0
                || libc::setuid(uid) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    c.output().unwrap()
}

/// iceoryx2's per-user node counter in /dev/shm, which outlives its processes by design: a user
/// this test made up leaves none behind.
fn remove_node_counter(uid: u32) {
    for entry in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with(&format!("iox2_u{uid}_")) && name.ends_with(".global_mgmt") {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Two users of one computer: each has a shared-memory namespace of their own, so the same
/// pipeline name works for both without either seeing the other; and where another user's
/// process has taken a user's namespace, the error says whose it is.
#[test]
fn another_users_pipeline_of_the_same_name_is_invisible_and_a_taken_namespace_is_named() {
    // SAFETY: geteuid has no failure mode.
    if unsafe { libc::geteuid() } != 0 {
        println!("skipped: acting as another user needs root");
        return;
    }
    use std::os::unix::fs::PermissionsExt;
    let exe_dir = std::env::temp_dir().join(format!("pixelnav-users-{}", std::process::id()));
    std::fs::create_dir_all(&exe_dir).unwrap();
    std::fs::set_permissions(&exe_dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::copy(env!("CARGO_BIN_EXE_pixelnav"), exe_dir.join("pixelnav")).unwrap();
    let name = unique_pipeline("users");

    // root publishes frames on the pipeline; nobody's receiver of the same name gets none.
    let mut publisher = common::Proc::spawn({
        let mut c = pixelnav();
        c.args([
            "bus",
            "publish-test",
            "--pipeline",
            &name,
            "--count",
            "100",
            "--rate",
            "20",
            "--width",
            "64",
            "--height",
            "48",
        ]);
        c
    });
    publisher.wait_for(Duration::from_secs(20), |l| l == "ready");
    let own_namespace = std::path::PathBuf::from(format!("/tmp/iceoryx2-u{NOBODY}"));
    let had_namespace = own_namespace.exists();
    let out = as_user(
        NOBODY,
        &exe_dir,
        &[
            "bus",
            "receive-test",
            "--pipeline",
            &name,
            "--idle-timeout-s",
            "2",
        ],
    );
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "nobody's receiver runs: {said}");
    let summary = String::from_utf8_lossy(&out.stdout);
    let last = summary.lines().last().unwrap_or_default();
    assert_eq!(
        common::json(last)["received"],
        0,
        "nobody sees none of root's frames: {summary}"
    );
    let (_, status) = publisher.finish(Duration::from_secs(30));
    assert!(status.success());
    if !had_namespace {
        let _ = std::fs::remove_dir_all(&own_namespace);
        remove_node_counter(NOBODY);
    }

    // Another user's namespace folder, taken by root: one error naming the folder and owner.
    let taken = std::path::PathBuf::from(format!("/tmp/iceoryx2-u{OTHER}"));
    assert!(
        !taken.exists(),
        "{} is someone's: not touched",
        taken.display()
    );
    std::fs::create_dir(&taken).unwrap();
    std::fs::set_permissions(&taken, std::fs::Permissions::from_mode(0o700)).unwrap();
    let out = as_user(
        OTHER,
        &exe_dir,
        &["bus", "publish-test", "--pipeline", &name, "--count", "1"],
    );
    let _ = std::fs::remove_dir_all(&taken);
    remove_node_counter(OTHER);
    let said = String::from_utf8_lossy(&out.stderr);
    println!("{said}");
    assert!(!out.status.success());
    assert!(
        said.contains(&format!(
            "/tmp/iceoryx2-u{OTHER}/ belongs to user 0, not to this user ({OTHER})"
        )),
        "{said}"
    );
    let _ = std::fs::remove_dir_all(&exe_dir);
}
