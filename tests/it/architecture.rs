//! The invariants ARCHITECTURE.md states about dependencies, checked on the source tree: the
//! algorithm modules link neither the runtime nor a logger, read no clock, and only the named
//! readers touch files; no service depends on another.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).to_path_buf()
}

/// Files that wire an algorithm to its process (they may use the runtime and log).
const WIRING: &[&str] = &[
    "services/behaviors/src/service.rs",
    "services/bridge/src/service.rs",
    "services/executive/src/service.rs",
    "services/localization/src/service.rs",
    "services/motion/src/service.rs",
    "services/planner/src/service.rs",
    "services/sim/src/lib.rs",
    "services/teleop/src/lib.rs",
    "viewer/src/service.rs",
];

/// Readers of outside files (they may use `std::fs`, nothing else here).
const READERS: &[&str] = &[
    "core/src/config.rs",
    "core/src/world.rs",
    "services/motion/src/optiodom.rs",
    "services/planner/src/movingai.rs",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("source folder") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Code lines (comments dropped), numbered from 1.
fn code_lines(path: &Path) -> Vec<(usize, String)> {
    std::fs::read_to_string(path)
        .expect("readable source")
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .map(|(i, l)| (i + 1, l.to_string()))
        .collect()
}

#[test]
fn algorithm_modules_use_no_runtime_clock_logger_or_files() {
    let root = root();
    let mut files = Vec::new();
    for dir in [
        "interfaces/src",
        "core/src",
        "services/behaviors/src",
        "services/bridge/src",
        "services/executive/src",
        "services/localization/src",
        "services/motion/src",
        "services/planner/src",
        "services/sim/src",
        "services/teleop/src",
        "viewer/src",
    ] {
        rust_files(&root.join(dir), &mut files);
    }
    assert!(files.len() > 40, "found the sources: {}", files.len());
    let mut offences = Vec::new();
    for file in &files {
        let rel = file
            .strip_prefix(&root)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        if WIRING.contains(&rel.as_str()) {
            continue;
        }
        let mut banned = vec![
            "strata_runtime",
            "tracing::",
            "libc::",
            "std::thread",
            "Instant",
            "SystemTime",
            "println!",
            "eprintln!",
        ];
        if !READERS.contains(&rel.as_str()) {
            banned.push("std::fs");
        }
        for (n, line) in code_lines(file) {
            for word in &banned {
                if line.contains(word) {
                    offences.push(format!("{rel}:{n}: `{word}` in {}", line.trim()));
                }
            }
        }
    }
    assert!(offences.is_empty(), "{}", offences.join("\n"));
}

#[test]
fn no_service_depends_on_another_and_core_knows_no_runtime() {
    let root = root();
    let services = [
        "behaviors",
        "bridge",
        "executive",
        "localization",
        "motion",
        "planner",
        "sim",
        "teleop",
    ];
    for name in services {
        let toml = std::fs::read_to_string(root.join(format!("services/{name}/Cargo.toml")))
            .expect("manifest");
        for other in services {
            assert!(
                !toml.contains(&format!("strata-{other}.workspace")),
                "services/{name} depends on strata-{other}"
            );
        }
    }
    let core = std::fs::read_to_string(root.join("core/Cargo.toml")).expect("core manifest");
    for dep in ["strata-runtime", "iceoryx2", "zenoh", "tracing"] {
        assert!(!core.contains(dep), "core depends on {dep}");
    }
}

/// Navigation never reads the simulator's ground truth: not the tiers that estimate, plan,
/// decide and drive, nor the supervisor's navigation rules (only its record, which judges the
/// mission, and tools do).
#[test]
fn navigation_never_reads_ground_truth() {
    let root = root();
    let mut files = Vec::new();
    for dir in [
        "services/localization/src",
        "services/planner/src",
        "services/behaviors/src",
        "services/executive/src",
        "services/motion/src",
        "services/bridge/src",
    ] {
        rust_files(&root.join(dir), &mut files);
    }
    for f in ["navsup.rs", "replan.rs", "deployment.rs", "policy.rs"] {
        files.push(root.join("services/supervisor/src").join(f));
    }
    let mut offences = Vec::new();
    for file in &files {
        for (n, line) in code_lines(file) {
            for word in ["GROUND_TRUTH", "GroundTruth", "ground_truth"] {
                if line.contains(word) {
                    offences.push(format!("{}:{n}: {}", file.display(), line.trim()));
                }
            }
        }
    }
    assert!(files.len() > 30, "found the sources: {}", files.len());
    assert!(offences.is_empty(), "{}", offences.join("\n"));
}
