//! The shipped models (ONNX files and learned traversability heads) are the files
//! models/README.md describes, byte for byte.

use sha2::{Digest, Sha256};

#[test]
fn every_model_matches_its_sha256_in_the_models_readme() {
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("models");
    let readme = std::fs::read_to_string(dir.join("README.md")).unwrap();
    let rows: Vec<(String, String)> = readme
        .lines()
        .filter(|l| l.starts_with('|') && (l.contains(".onnx") || l.contains(".json")))
        .map(|l| {
            let f: Vec<&str> = l.split('|').map(str::trim).collect();
            (f[1].to_string(), f[2].to_string())
        })
        .collect();
    assert!(rows.len() >= 2, "the README lists the models: {rows:?}");
    let listed: Vec<&str> = rows.iter().map(|r| r.0.as_str()).collect();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name.ends_with(".onnx") || name.ends_with(".json") {
            assert!(
                listed.contains(&name.as_str()),
                "{name} is shipped but not in models/README.md"
            );
        }
    }
    for (file, sum) in rows {
        let bytes = std::fs::read(dir.join(&file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        let got: String = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(got, sum, "{file}");
    }
}
