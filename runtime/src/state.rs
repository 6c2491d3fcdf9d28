//! What a deployment keeps on disk across the lives of its processes and of its supervisor:
//! files in its state folder ([`crate::Manifest::state_dir_for`]), each written atomically.
//!
//! Today that is the executive's mission journal, the supervisor's record of the mission
//! (for the summary over every life), the hopper controller's progress through its profile and
//! the localizer's last correction. The supervisor removes them when the
//! deployment ends normally (stopped, or its mission done), so the next `strata up` starts
//! afresh; after a crash or a SIGKILL it stays, and the next `strata up` resumes from it.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The executive's mission journal, in the state folder.
pub const MISSION_JOURNAL: &str = "mission.json";
/// The supervisor's record of the mission (the summary so far, over every life).
pub const MISSION_RECORD: &str = "mission-record.json";
/// The hopper controller's progress through its height profile (hops flown, as a number).
pub const HOPPER_PROGRESS: &str = "hopper-progress";
/// The localizer's last correction and pose, so that a restarted localizer carries on.
pub const LOCALIZATION_POSE: &str = "localization-pose.json";
/// Where the simulated robot stands, so that a restarted simulator (a restarted driver) finds
/// the robot where it was: the world does not move when a process restarts.
pub const SIM_POSE: &str = "sim-pose.json";

/// Writes `bytes` to `path` so that a reader (or the next life, after a crash or a power cut)
/// finds either the old file or the new one whole: a temporary file beside it, flushed to disk,
/// then renamed over it. Creates the folder if needed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let written = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable once the folder is.
        std::fs::File::open(dir)?.sync_all()
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Writes `bytes` to `path` through a temporary beside it renamed over it, without syncing to
/// disk: a reader finds the old file or the new one whole, and a power cut may lose the last
/// writes. For state written many times a second (where the robot stands, the localizer's
/// correction), which a power cut makes moot anyway.
pub fn write_replace(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Moves an unreadable file aside (`<name>.unreadable`), so it is neither used nor lost.
pub fn set_aside(path: &Path) -> std::io::Result<PathBuf> {
    let mut aside = path.as_os_str().to_owned();
    aside.push(".unreadable");
    let aside = PathBuf::from(aside);
    std::fs::rename(path, &aside)?;
    Ok(aside)
}

/// The files of the state folder this module knows.
const KNOWN: [&str; 5] = [
    MISSION_JOURNAL,
    MISSION_RECORD,
    HOPPER_PROGRESS,
    LOCALIZATION_POSE,
    SIM_POSE,
];

/// Whether `name` is a temporary that [`write_atomic`] leaves behind when its writer is killed
/// between creating it and renaming it (`.<known name>.<pid>.tmp`).
fn is_leftover_temporary(name: &str) -> bool {
    KNOWN.iter().any(|known| {
        name.strip_prefix('.')
            .and_then(|rest| rest.strip_prefix(known))
            .and_then(|rest| rest.strip_prefix('.'))
            .and_then(|rest| rest.strip_suffix(".tmp"))
            .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
    })
}

/// Removes what a normally ended deployment leaves in `dir` (the mission journal, and the
/// temporaries of writers killed mid-write in an earlier life), and the folder itself if
/// nothing else is in it. Missing files are not an error.
pub fn clear(dir: &Path) -> std::io::Result<()> {
    for name in KNOWN {
        match std::fs::remove_file(dir.join(name)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
            _ => {}
        }
    }
    if let Ok(entries) = std::fs::read_dir(dir) {
        for entry in entries.flatten() {
            if is_leftover_temporary(&entry.file_name().to_string_lossy()) {
                match std::fs::remove_file(entry.path()) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
                    _ => {}
                }
            }
        }
    }
    // Fails when the folder holds something else, or is already gone: both fine.
    let _ = std::fs::remove_dir(dir);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("strata-state-test-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn an_atomic_write_replaces_the_file_whole_and_leaves_no_temporary() {
        let dir = scratch("write");
        let path = dir.join(MISSION_JOURNAL);
        write_atomic(&path, b"first").unwrap();
        write_atomic(&path, b"second, longer").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second, longer");
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
        assert_eq!(names.len(), 1, "{names:?}");
        clear(&dir).unwrap();
        assert!(!dir.exists());
        // Clearing twice is fine.
        clear(&dir).unwrap();
    }

    #[test]
    fn clearing_removes_the_temporaries_of_writers_killed_mid_write_and_nothing_else() {
        let dir = scratch("leftover");
        write_atomic(&dir.join(MISSION_JOURNAL), b"{}").unwrap();
        // What a writer killed between create and rename leaves, in two earlier lives.
        std::fs::write(dir.join(".mission.json.4646.tmp"), b"{ half").unwrap();
        std::fs::write(dir.join(".mission-record.json.17.tmp"), b"").unwrap();
        clear(&dir).unwrap();
        assert!(!dir.exists(), "leftover temporaries keep no folder");

        // Files that only look alike are the user's and keep the folder.
        for name in [".mission.json.tmp", ".mission.json.12x.tmp", ".other.1.tmp"] {
            write_atomic(&dir.join(MISSION_JOURNAL), b"{}").unwrap();
            std::fs::write(dir.join(name), b"mine").unwrap();
            clear(&dir).unwrap();
            assert!(dir.join(name).exists(), "{name} was removed");
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }

    #[test]
    fn clearing_keeps_a_folder_that_holds_other_things_and_unreadable_files_are_set_aside() {
        let dir = scratch("keep");
        let path = dir.join(MISSION_JOURNAL);
        write_atomic(&path, b"{ not json").unwrap();
        let aside = set_aside(&path).unwrap();
        assert!(aside.exists() && !path.exists());
        clear(&dir).unwrap();
        assert!(dir.exists(), "the set-aside file keeps the folder");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
