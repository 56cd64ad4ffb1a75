//! Every reader of outside input against damaged real files, each in worker processes of its
//! own (`pixelnav fuzz`): none may panic or crash. The long run is the command itself
//! (`pixelnav fuzz --inputs 1000000`); this one is bounded.

mod common;

use common::{json, pixelnav, scratch};

const READERS: usize = 14;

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

/// A reader that kills its process (an abort, an allocation the machine cannot give) is found
/// again input by input: the report names the input, keeps it, and the run goes on to the end.
#[test]
fn a_crashing_input_is_found_kept_and_the_run_goes_on() {
    let out = scratch(&format!("pixelnav-fuzz-crash-{}", std::process::id()));
    let run = pixelnav()
        .args([
            "fuzz",
            "--parsers",
            "set-point",
            "--inputs",
            "2500",
            "--json",
            "--out",
        ])
        .arg(&out)
        .env("PIXELNAV_FUZZ_ABORT_AT", "1234")
        .output()
        .expect("run pixelnav fuzz");
    assert!(!run.status.success(), "a finding fails the run");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let reports = json(stdout.trim());
    let r = &reports[0];
    assert_eq!(r["inputs"], 2500, "{r}");
    let crashes = r["crashes"].as_array().unwrap();
    assert_eq!(crashes.len(), 1, "{r}");
    assert!(
        crashes[0].as_str().unwrap().starts_with("input 1234:"),
        "{r}"
    );
    assert!(out.join("set-point/crash-1234.bin").is_file());
}

#[test]
fn an_unknown_reader_is_refused_with_the_known_ones() {
    let err = common::run_err(&["fuzz", "--parsers", "graph,gpx"]);
    assert!(
        err.contains("\"gpx\"") && err.contains("camera-info"),
        "{err}"
    );
}
