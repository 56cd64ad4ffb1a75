//! Where the ONNX Runtime library comes from: the PyPI wheel `onnxruntime==1.31.1`, fetched by the
//! project's own set-up with pip (a package registry, not a model hub) and unpacked into the cache.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::Command;

use sha2::{Digest, Sha256};

use crate::InferenceError;

pub const ORT_VERSION: &str = "1.31.1";
/// The wheel pip fetches for this build's architecture (pinned interpreter tag and platform, so
/// every machine gets the same bytes): platform tag, sha256 of the wheel, sha256 of the library.
#[cfg(target_arch = "x86_64")]
const WHEEL_PLATFORM: (&str, &str, &str) = (
    "manylinux_2_28_x86_64",
    "5752bd508126ae7c49894d3b9d2e83f0c3d487319246d04c444b393308d7ad7f",
    "fc44112fbe06d7d689c57e11d3862031f64711007e4ee020f8eed5185fd2c1d3",
);
/// Jetson-class robots (aarch64, glibc >= 2.28: JetPack 5 and later).
#[cfg(target_arch = "aarch64")]
const WHEEL_PLATFORM: (&str, &str, &str) = (
    "manylinux_2_28_aarch64",
    "da05378364c44d4407e463982d2bf8d5e4cfea873283757e48beeb41df97b7f3",
    "8aa3b76b28c778a2b1dd660d34161adb1d508c9ccd04ff9dc80e26eca5df8467",
);
#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
const WHEEL_PLATFORM: (&str, &str, &str) = ("", "", "");

pub fn wheel_name() -> String {
    format!(
        "onnxruntime-{ORT_VERSION}-cp311-cp311-{}.whl",
        WHEEL_PLATFORM.0
    )
}
const WHEEL_SHA256: &str = WHEEL_PLATFORM.1;
const LIB_IN_WHEEL: &str = "onnxruntime/capi/libonnxruntime.so.1.31.1";
const LIB_SHA256: &str = WHEEL_PLATFORM.2;
pub const LIB_NAME: &str = "libonnxruntime.so.1.31.1";

/// The project's cache folder: `$PIXELNAV_CACHE`, else `.cache` in the repository (found from the
/// working directory or the executable), else `~/.cache/pixelnav`.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("PIXELNAV_CACHE") {
        return PathBuf::from(d);
    }
    if let Some(root) = repo_root() {
        return root.join(".cache");
    }
    std::env::var_os("HOME")
        .map(|h| PathBuf::from(h).join(".cache/pixelnav"))
        .unwrap_or_else(|| PathBuf::from(".cache"))
}

/// The repository root: the nearest ancestor of the working directory, then of the executable,
/// holding `config/robot.toml` and `Cargo.toml`.
pub fn repo_root() -> Option<PathBuf> {
    let starts = [
        std::env::current_dir().ok(),
        std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(Path::to_path_buf)),
    ];
    starts.into_iter().flatten().find_map(|start| {
        start
            .ancestors()
            .find(|d| d.join("Cargo.toml").is_file() && d.join("config/robot.toml").is_file())
            .map(Path::to_path_buf)
    })
}

/// Where the library is expected: an explicit path, `$ORT_DYLIB_PATH`, or the cache.
pub fn locate(explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        return PathBuf::from(p);
    }
    cache_dir()
        .join("onnxruntime")
        .join(ORT_VERSION)
        .join(LIB_NAME)
}

fn sha256_hex(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// The library at `locate(explicit)`; when it is missing from the cache, fetches the wheel with
/// `python3 -m pip download` and unpacks it (checking both checksums). Idempotent.
pub fn ensure(explicit: Option<&Path>) -> Result<PathBuf, InferenceError> {
    let path = locate(explicit);
    if path.is_file() {
        return Ok(path);
    }
    if explicit.is_some() || std::env::var_os("ORT_DYLIB_PATH").is_some() {
        return Err(InferenceError::new(
            &path,
            "the ONNX Runtime library does not exist (set by config or ORT_DYLIB_PATH)",
        ));
    }
    // One installer at a time per machine (tests run in parallel processes).
    let dir = path.parent().expect("cache path has a parent");
    std::fs::create_dir_all(dir)
        .map_err(|e| InferenceError::new(dir, format!("cannot create: {e}")))?;
    let lock_path = dir.join(".install.lock");
    let lock = std::fs::File::create(&lock_path)
        .map_err(|e| InferenceError::new(&lock_path, format!("cannot create: {e}")))?;
    lock.lock()
        .map_err(|e| InferenceError::new(&lock_path, format!("cannot lock: {e}")))?;
    if !path.is_file() {
        install(&path)?;
    }
    Ok(path)
}

fn install(target: &Path) -> Result<(), InferenceError> {
    let dir = target.parent().expect("cache path has a parent");
    let wheels = dir.join("wheel");
    std::fs::create_dir_all(&wheels)
        .map_err(|e| InferenceError::new(&wheels, format!("cannot create: {e}")))?;
    if WHEEL_PLATFORM.0.is_empty() {
        return Err(InferenceError::new(
            target,
            "no pinned ONNX Runtime wheel for this architecture: set ORT_DYLIB_PATH to a \
             libonnxruntime.so.1.31.1",
        ));
    }
    let wheel = wheels.join(wheel_name());
    if !wheel.is_file() {
        eprintln!(
            "setting up ONNX Runtime {ORT_VERSION}: pip download onnxruntime=={ORT_VERSION} ..."
        );
        let out =
            Command::new(std::env::var_os("PIXELNAV_PYTHON").unwrap_or_else(|| "python3".into()))
                .args(["-m", "pip", "download", "--no-deps", "--only-binary=:all:"])
                .args([
                    "--python-version",
                    "3.11",
                    "--implementation",
                    "cp",
                    "--abi",
                    "cp311",
                ])
                .args(["--platform", WHEEL_PLATFORM.0])
                .arg(format!("onnxruntime=={ORT_VERSION}"))
                .arg("-d")
                .arg(&wheels)
                .output()
                .map_err(|e| {
                    InferenceError::new(&wheels, format!("cannot run python3 -m pip: {e}"))
                })?;
        if !out.status.success() || !wheel.is_file() {
            return Err(InferenceError::new(
                &wheel,
                format!(
                    "pip could not fetch onnxruntime=={ORT_VERSION}: {}",
                    String::from_utf8_lossy(&out.stderr).trim()
                ),
            ));
        }
    }
    let bytes = std::fs::read(&wheel).map_err(|e| InferenceError::new(&wheel, e.to_string()))?;
    let got = sha256_hex(&bytes);
    if got != WHEEL_SHA256 {
        return Err(InferenceError::new(
            &wheel,
            format!("sha256 {got} is not the pinned {WHEEL_SHA256}: delete it and retry"),
        ));
    }
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes))
        .map_err(|e| InferenceError::new(&wheel, format!("not a wheel: {e}")))?;
    let mut entry = zip
        .by_name(LIB_IN_WHEEL)
        .map_err(|e| InferenceError::new(&wheel, format!("{LIB_IN_WHEEL} missing: {e}")))?;
    let mut lib = Vec::new();
    entry
        .read_to_end(&mut lib)
        .map_err(|e| InferenceError::new(&wheel, format!("cannot unpack: {e}")))?;
    let got = sha256_hex(&lib);
    if got != LIB_SHA256 {
        return Err(InferenceError::new(
            &wheel,
            format!("unpacked library has sha256 {got}, expected {LIB_SHA256}"),
        ));
    }
    // Unpack next to the target and rename: a concurrent reader never sees half a library.
    let tmp = target.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, &lib).map_err(|e| InferenceError::new(&tmp, e.to_string()))?;
    std::fs::rename(&tmp, target).map_err(|e| InferenceError::new(target, e.to_string()))?;
    eprintln!("ONNX Runtime {ORT_VERSION} ready: {}", target.display());
    Ok(())
}
