//! The invariants ARCHITECTURE.md states about dependencies, checked on the source tree: the
//! algorithm modules link neither the runtime nor a logger, read no clock, and only the named
//! readers touch files; every crate depends only on what the edges table allows; the
//! supervisor's loop knows its duties only as `Duty`s.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).to_path_buf()
}

/// Files that wire an algorithm to its process (they may use the runtime and log).
const WIRING: &[&str] = &[
    "services/behaviors/src/service.rs",
    "services/bridge/src/service.rs",
    // The ROS 2 slots: subscribers and the clock's epoch (its dialect, `wire::ros2`, is pure).
    "services/bridge/src/ros2.rs",
    "services/executive/src/service.rs",
    "services/hopper/src/service.rs",
    "services/localization/src/service.rs",
    "services/motion/src/service.rs",
    "services/planner/src/service.rs",
    "services/sim/src/camera.rs",
    "services/sim/src/lib.rs",
    // The supervisor's process machinery, its loop and the duties' wiring; its policy,
    // budget, replanning rules and pose errors are pure.
    "services/supervisor/src/deployment.rs",
    "services/supervisor/src/hopper.rs",
    "services/supervisor/src/navsup.rs",
    "services/supervisor/src/notify.rs",
    "services/supervisor/src/process.rs",
    "services/supervisor/src/record.rs",
    "services/teleop/src/lib.rs",
    "viewer/src/service.rs",
    "wire/src/session.rs",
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
        "services/hopper/src",
        "services/localization/src",
        "services/motion/src",
        "services/planner/src",
        "services/sim/src",
        "services/supervisor/src",
        "services/teleop/src",
        "viewer/src",
        "wire/src",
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

/// The crates every tier links: the contract, the shared algorithms' types, the process
/// machinery.
const TIER: &[&str] = &["strata-interfaces", "strata-core", "strata-runtime"];

/// Every crate of the workspace and the workspace crates it may depend on (normal, dev and
/// build dependencies alike). ARCHITECTURE.md shows the same table; the test checks both.
const EDGES: &[(&str, &[&str])] = &[
    ("strata-interfaces", &[]),
    ("strata-core", &["strata-interfaces"]),
    ("strata-runtime", &["strata-interfaces", "strata-core"]),
    ("strata-wire", TIER),
    ("strata-sim", TIER),
    ("strata-teleop", TIER),
    ("strata-hopper", TIER),
    ("strata-motion", TIER),
    ("strata-planner", TIER),
    ("strata-localization", TIER),
    ("strata-executive", TIER),
    ("strata-behaviors", TIER),
    ("strata-supervisor", TIER),
    (
        "strata-bridge",
        &[
            "strata-interfaces",
            "strata-core",
            "strata-runtime",
            "strata-wire",
        ],
    ),
    (
        "strata-viewer",
        &[
            "strata-interfaces",
            "strata-core",
            "strata-runtime",
            "strata-wire",
        ],
    ),
    (
        "strata-recorder",
        &[
            "strata-interfaces",
            "strata-core",
            "strata-runtime",
            "strata-wire",
        ],
    ),
    (
        "strata",
        &[
            "strata-interfaces",
            "strata-core",
            "strata-runtime",
            "strata-wire",
            "strata-sim",
            "strata-teleop",
            "strata-hopper",
            "strata-motion",
            "strata-planner",
            "strata-localization",
            "strata-executive",
            "strata-behaviors",
            "strata-supervisor",
            "strata-bridge",
            "strata-viewer",
            "strata-recorder",
        ],
    ),
];

/// The workspace's members: (package name, its workspace dependencies), read from every
/// `Cargo.toml` the root manifest lists.
fn workspace_edges() -> Vec<(String, Vec<String>)> {
    let root = root();
    let read = |path: &Path| -> toml::Table {
        std::fs::read_to_string(path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .parse()
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    };
    let workspace = read(&root.join("Cargo.toml"));
    let members = workspace["workspace"]["members"]
        .as_array()
        .expect("workspace.members");
    let ours: Vec<String> = workspace["workspace"]["dependencies"]
        .as_table()
        .expect("workspace.dependencies")
        .iter()
        .filter(|(_, v)| v.get("path").is_some())
        .map(|(k, _)| k.clone())
        .collect();
    members
        .iter()
        .map(|m| {
            let dir = m.as_str().expect("a member path");
            let manifest = read(&root.join(dir).join("Cargo.toml"));
            let name = manifest["package"]["name"]
                .as_str()
                .expect("package.name")
                .to_string();
            let mut deps: Vec<String> = ["dependencies", "dev-dependencies", "build-dependencies"]
                .iter()
                .filter_map(|section| manifest.get(*section).and_then(toml::Value::as_table))
                .flat_map(|t| t.keys().cloned())
                .filter(|d| ours.contains(d) || d.starts_with("strata"))
                .collect();
            deps.sort();
            deps.dedup();
            (name, deps)
        })
        .collect()
}

#[test]
fn every_crate_depends_only_on_what_the_edges_table_allows() {
    let edges = workspace_edges();
    assert!(edges.len() >= 17, "found the workspace: {edges:?}");
    let mut offences = Vec::new();
    for (name, deps) in &edges {
        let Some((_, allowed)) = EDGES.iter().find(|(n, _)| n == name) else {
            offences.push(format!("{name} is not in the edges table"));
            continue;
        };
        for dep in deps {
            if !allowed.contains(&dep.as_str()) {
                offences.push(format!(
                    "{name} depends on {dep}, which the table does not allow"
                ));
            }
        }
    }
    for (name, _) in EDGES {
        if !edges.iter().any(|(n, _)| n == name) {
            offences.push(format!(
                "the table names {name}, which is not a workspace member"
            ));
        }
    }
    assert!(offences.is_empty(), "{}", offences.join("\n"));
}

#[test]
fn architecture_md_shows_the_edges_table() {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let mut missing = Vec::new();
    for (name, allowed) in EDGES {
        let row = format!(
            "| `{name}` | {} |",
            if allowed.is_empty() {
                "—".to_string()
            } else {
                allowed
                    .iter()
                    .map(|d| format!("`{d}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        );
        if !text.lines().any(|l| l.trim() == row) {
            missing.push(row);
        }
    }
    let rows = text
        .lines()
        .filter(|l| l.trim_start().starts_with("| `strata"))
        .count();
    assert_eq!(rows, EDGES.len(), "one row per crate");
    assert!(
        missing.is_empty(),
        "rows missing from ARCHITECTURE.md:\n{}",
        missing.join("\n")
    );
}

#[test]
fn core_knows_no_runtime_or_transport() {
    let core = std::fs::read_to_string(root().join("core/Cargo.toml")).expect("core manifest");
    for dep in ["strata-runtime", "iceoryx2", "zenoh", "tracing"] {
        assert!(!core.contains(dep), "core depends on {dep}");
    }
}

/// The supervisor's loop runs whatever duties a deployment needs through `Duty`; it names no
/// navigation, localization or hopper type.
#[test]
fn the_supervisor_loop_names_no_duty_of_its_own() {
    let file = root().join("services/supervisor/src/deployment.rs");
    let mut offences = Vec::new();
    for (n, line) in code_lines(&file) {
        let lower = line.to_lowercase();
        for word in [
            "nav", "mission", "replan", "hopper", "locali", "pose", "goal",
        ] {
            if lower.contains(word) {
                offences.push(format!("deployment.rs:{n}: `{word}` in {}", line.trim()));
            }
        }
    }
    assert!(offences.is_empty(), "{}", offences.join("\n"));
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
