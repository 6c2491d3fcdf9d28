//! Moving AI benchmark files (Sturtevant 2012): `.map` grids and `.scen` scenario lists.

use std::path::Path;
#[cfg(test)]
use std::path::PathBuf;

use crate::grid::Grid;

/// A benchmark file could not be read (the runtime's map-file error).
use strata_core::FileError;

fn err(file: &Path, line: Option<usize>, message: impl Into<String>) -> FileError {
    FileError::at(file, line, message)
}

/// One scenario line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scenario {
    /// Index among the scenario lines, from 0.
    pub index: usize,
    /// Start (x = column, y = row from the top).
    pub start: (usize, usize),
    /// Goal.
    pub goal: (usize, usize),
    /// The published optimal length.
    pub optimal: f64,
}

/// Parses a `.map` file's text (CRLF accepted). Row 0 is the top; `.` `G` `S` are passable.
pub fn parse_map(file: &Path, text: &str) -> Result<Grid, FileError> {
    let g = strata_core::grid::parse_movingai(file, text)?;
    Ok(Grid::new(g.width, g.height, g.passable))
}

/// Reads a `.map` file.
pub fn load_map(path: &Path) -> Result<Grid, FileError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| err(path, None, format!("cannot read: {e}")))?;
    parse_map(path, &text)
}

/// Parses a `.scen` file's text and checks every scenario against `grid`'s size.
pub fn parse_scenarios(file: &Path, text: &str, grid: &Grid) -> Result<Vec<Scenario>, FileError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim_end_matches('\r');
        if line.trim().is_empty() || (i == 0 && line.starts_with("version")) {
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != 9 {
            return Err(err(
                file,
                Some(i + 1),
                format!("expected 9 tab-separated fields, found {}", f.len()),
            ));
        }
        let num = |k: usize, what: &str| -> Result<usize, FileError> {
            f[k].trim().parse().map_err(|_| {
                err(
                    file,
                    Some(i + 1),
                    format!("{what}: `{}` is not a whole number", f[k]),
                )
            })
        };
        let (w, h) = (num(2, "width")?, num(3, "height")?);
        if (w, h) != (grid.width(), grid.height()) {
            return Err(err(
                file,
                Some(i + 1),
                format!(
                    "scenario is for a {w} x {h} map, the map is {} x {}",
                    grid.width(),
                    grid.height()
                ),
            ));
        }
        let start = (num(4, "start x")?, num(5, "start y")?);
        let goal = (num(6, "goal x")?, num(7, "goal y")?);
        for (what, (x, y)) in [("start", start), ("goal", goal)] {
            if x >= w || y >= h {
                return Err(err(
                    file,
                    Some(i + 1),
                    format!("{what} ({x}, {y}) is outside the map"),
                ));
            }
        }
        let optimal: f64 = f[8].trim().parse().map_err(|_| {
            err(
                file,
                Some(i + 1),
                format!("optimal length `{}` is not a number", f[8]),
            )
        })?;
        out.push(Scenario {
            index: out.len(),
            start,
            goal,
            optimal,
        });
    }
    Ok(out)
}

/// Reads a `.scen` file for `grid`.
pub fn load_scenarios(path: &Path, grid: &Grid) -> Result<Vec<Scenario>, FileError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| err(path, None, format!("cannot read: {e}")))?;
    parse_scenarios(path, &text, grid)
}

/// Whether `length` matches `optimal` under the data's tolerance: 1e-4 absolute for 8-decimal
/// files, 1e-5 relative for older ones (the looser of the two).
pub fn matches(length: f64, optimal: f64) -> bool {
    (length - optimal).abs() <= 1e-4_f64.max(1e-5 * optimal.abs())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar::AStar;

    fn data(name: &str) -> PathBuf {
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/maps")).join(name)
    }

    #[track_caller]
    fn check_benchmark(map: &str, step: usize) -> usize {
        let grid = load_map(&data(map)).unwrap();
        let scen = load_scenarios(&data(&format!("{map}.scen")), &grid).unwrap();
        let mut astar = AStar::new(&grid);
        let mut n = 0;
        for s in scen.iter().step_by(step) {
            let length = astar
                .search(&grid, s.start, s.goal)
                .map_or(f64::NAN, |p| p.length);
            assert!(
                matches(length, s.optimal),
                "{map} scenario {}: {length} vs {}",
                s.index,
                s.optimal
            );
            n += 1;
        }
        n
    }

    // Strata's own generated maps, whose optima come from the `pathfinding` crate's Dijkstra
    // (Moving AI's published maps are outside data: the process tests check those through
    // STRATA_REFERENCE_DATA).
    #[test]
    fn every_problem_of_the_generated_rooms_map_has_its_optimum() {
        assert_eq!(check_benchmark("rooms512-32-0.map", 1), 100);
    }

    #[test]
    fn a_sample_of_the_generated_maze_problems_has_its_optimum() {
        assert!(check_benchmark("maze512-8-0.map", 7) >= 14);
    }

    #[test]
    fn bad_files_are_named_with_line() {
        let g = parse_map(
            Path::new("m.map"),
            "type octile\r\nheight 1\r\nwidth 2\r\nmap\r\n..\r\n",
        )
        .unwrap();
        let e = parse_scenarios(
            Path::new("s.scen"),
            "version 1\n0\tm\t2\t1\t0\t0\t5\t0\t1.0\n",
            &g,
        )
        .unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(e.message.contains("goal (5, 0) is outside"), "{e}");
        let e =
            parse_scenarios(Path::new("s.scen"), "version 1\n0\tm\t2\t1\t0\t0\n", &g).unwrap_err();
        assert!(e.message.contains("9 tab-separated fields"), "{e}");
        assert!(parse_map(
            Path::new("m.map"),
            "type octile\nheight 2\nwidth 2\nmap\n..\n"
        )
        .is_err());
    }
}
