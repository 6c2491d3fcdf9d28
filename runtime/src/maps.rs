//! Map files shared by the simulator and the planner: Moving AI `.map` grids.

use std::path::{Path, PathBuf};

/// A map file could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{}: {message}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct MapFileError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl MapFileError {
    /// An error about `file` at `line`.
    pub fn new(file: &Path, line: Option<usize>, message: impl Into<String>) -> Self {
        Self {
            file: file.to_path_buf(),
            line,
            message: message.into(),
        }
    }
}

/// A grid as the file lists it: row 0 is the file's first row (the top of the map).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileGrid {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Row-major passability, file order.
    pub passable: Vec<bool>,
}

/// Parses a Moving AI `.map` file's text: `type`, `height`, `width`, `map`, then the rows;
/// `.` `G` `S` are passable, anything else blocked; CRLF line endings are accepted.
pub fn parse_movingai(file: &Path, text: &str) -> Result<FileGrid, MapFileError> {
    let err = |line, message: String| MapFileError::new(file, line, message);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    let (mut width, mut height) = (None, None);
    loop {
        let (n, line) = lines
            .next()
            .ok_or_else(|| err(None, "missing `map` line".into()))?;
        let mut parts = line.split_whitespace();
        match (parts.next(), parts.next()) {
            (Some("type"), _) => {}
            (Some("height"), Some(v)) => {
                height = Some(
                    v.parse::<usize>()
                        .map_err(|_| err(Some(n), "bad height".into()))?,
                )
            }
            (Some("width"), Some(v)) => {
                width = Some(
                    v.parse::<usize>()
                        .map_err(|_| err(Some(n), "bad width".into()))?,
                )
            }
            (Some("map"), None) => break,
            _ => return Err(err(Some(n), format!("unexpected header line `{line}`"))),
        }
    }
    let width = width.ok_or_else(|| err(None, "missing width".into()))?;
    let height = height.ok_or_else(|| err(None, "missing height".into()))?;
    if width == 0 || height == 0 || width.saturating_mul(height) > 64 << 20 {
        return Err(err(
            None,
            "map size must be between 1 and 64 Mi cells".into(),
        ));
    }
    let mut passable = Vec::with_capacity(width * height);
    let mut rows = 0;
    for (n, line) in lines {
        if rows == height {
            if line.trim().is_empty() {
                continue;
            }
            return Err(err(Some(n), format!("more than {height} rows")));
        }
        if line.len() != width {
            return Err(err(
                Some(n),
                format!("row has {} cells, expected {width}", line.len()),
            ));
        }
        passable.extend(line.bytes().map(|b| matches!(b, b'.' | b'G' | b'S')));
        rows += 1;
    }
    if rows != height {
        return Err(err(None, format!("{rows} rows, expected {height}")));
    }
    Ok(FileGrid {
        width,
        height,
        passable,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_with_crlf_and_names_bad_rows() {
        let g = parse_movingai(
            Path::new("t.map"),
            "type octile\r\nheight 2\r\nwidth 3\r\nmap\r\n.@.\r\nGST\r\n",
        )
        .unwrap();
        assert_eq!((g.width, g.height), (3, 2));
        assert_eq!(g.passable, [true, false, true, true, true, false]);
        let e = parse_movingai(
            Path::new("t.map"),
            "type octile\nheight 2\nwidth 2\nmap\n..\n.\n",
        )
        .unwrap_err();
        assert_eq!(e.line, Some(6));
        assert!(e.to_string().starts_with("t.map:6: row has 1 cells"), "{e}");
        assert!(parse_movingai(Path::new("t.map"), "height 1\nwidth 1\n").is_err());
    }
}
