//! Every reader of outside input against damaged real files, each in worker processes of its
//! own (`pixelnav fuzz`): none may panic or crash. The long run is the command itself
//! (`pixelnav fuzz --inputs 1000000`); this one is bounded.

mod common;

use common::{json, pixelnav, scratch};

const READERS: usize = 13;

#[test]
fn no_reader_panics_or_crashes_on_damaged_input() {
    let out = scratch(&format!("pixelnav-fuzz-{}", std::process::id()));
    let run = pixelnav()
        .args(["fuzz", "--inputs", "3000", "--json", "--out"])
        .arg(&out)
        .output()
        .expect("run pixelnav fuzz");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let reports = json(stdout.trim());
    let reports = reports.as_array().expect("one report per reader");
    assert_eq!(reports.len(), READERS, "{stdout}");
    for r in reports {
        assert_eq!(r["inputs"], 3000, "{r}");
        assert_eq!(r["panics"].as_array().map(Vec::len), Some(0), "{r}");
        assert_eq!(r["crashes"].as_array().map(Vec::len), Some(0), "{r}");
    }
    // Every kept regression input was tried again.
    let kept = |reader: &str| {
        std::fs::read_dir(common::repo("tests/fixtures/fuzz").join(reader))
            .map(|d| d.count())
            .unwrap_or(0)
    };
    for r in reports {
        let reader = r["reader"].as_str().unwrap();
        assert_eq!(r["regressions"], kept(reader) as u64, "{r}");
    }
}

#[test]
fn an_unknown_reader_is_refused_with_the_known_ones() {
    let err = common::run_err(&["fuzz", "--parsers", "graph,gpx"]);
    assert!(
        err.contains("\"gpx\"") && err.contains("camera-info"),
        "{err}"
    );
}
