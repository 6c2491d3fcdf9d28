//! Folders of the process's own under the system's temporary directory, removed when dropped —
//! passed or failed, returned early or not.

use std::path::{Path, PathBuf};

/// `strata-{label}-{pid}` under [`std::env::temp_dir`], removed (with what is in it) on drop.
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates the folder (and any missing parents).
    pub fn new(label: &str) -> std::io::Result<Self> {
        let dir = std::env::temp_dir().join(format!("strata-{label}-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        Ok(Self(dir))
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
