//! Jump point search (Harabor & Grastien 2011) on uniform-cost grids, under the rules of
//! [`crate::astar`]: 8-connected, step cost 1 / √2, no corner cutting, octile heuristic. Its
//! paths are as short as A*'s; it expands only jump points, found by scanning straight and
//! diagonal runs of cells. Pure.
//!
//! Without corner cutting a diagonal step needs both cells beside it free, so a cell reached
//! diagonally has no forced neighbours; a cell reached straight has one on a side whose cell is
//! free while the cell diagonally behind it is blocked (the way round the corner then runs
//! through this cell). A diagonal run stops where a straight run from it finds a jump point.
//!
//! [`Jps`] keeps its buffers between queries and resets them by generation stamps, as
//! [`crate::astar::AStar`] does. Given [`Landmarks`] for its map ([`Jps::set_landmarks`]), it
//! orders its jump points by their differential heuristic instead of the octile distance alone:
//! the same paths, far fewer expansions where the way winds (mazes).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::astar::{cells_length, octile, GridPath, SearchError};
use crate::grid::{Cell, Grid};
use crate::landmarks::Landmarks;

const SQRT2: f64 = std::f64::consts::SQRT_2;

/// A reusable jump point search over grids of one size.
///
/// It works on a copy of the grid with a blocked border, so that a scan needs no bounds
/// checks: a cell is an index into it, a direction an index offset. The copy is refreshed
/// whenever a query's grid differs from it.
#[derive(Debug, Clone)]
pub struct Jps {
    width: usize,
    height: usize,
    /// The grid's cells as last copied.
    copied: Vec<bool>,
    /// `(width + 2) × (height + 2)`, row-major: 1 free, 0 blocked (the border too).
    padded: Vec<u8>,
    /// The same as bitsets.
    lines: Lines,
    /// Per padded cell: one record, so that touching a node costs one cache line.
    nodes: Vec<Node>,
    generation: u32,
    /// Open jump points by f, ties to the larger g (the one nearer the goal), then index.
    heap: BinaryHeap<Reverse<(u64, u64, u32)>>,
    /// The differential heuristic, while it is valid for the grid searched.
    landmarks: Option<Landmarks>,
}

/// What a search knows of a cell.
#[derive(Debug, Clone, Copy)]
struct Node {
    /// Cost from the start.
    g: f64,
    /// The jump point it was reached from (`u32::MAX`: none, the start).
    parent: u32,
    /// `generation << 1`, plus 1 once expanded: stale records are from earlier queries.
    stamp: u32,
    /// The direction it was reached in.
    dir: (i8, i8),
}

impl Default for Node {
    fn default() -> Self {
        Self {
            g: f64::INFINITY,
            parent: u32::MAX,
            stamp: 0,
            dir: (0, 0),
        }
    }
}

/// One query's scans over the padded grid: cells are indices, directions `(dx, dy)` with
/// their index offsets.
struct Scan<'a> {
    free: &'a [u8],
    /// Row stride of the padded grid.
    stride: isize,
    goal: usize,
    lines: &'a Lines,
}

/// The padded grid as bitsets, 1 for blocked (the border and the bits past it too): every row
/// (bit = column) and every column (bit = row), for scanning runs a word at a time.
#[derive(Debug, Clone, Default)]
struct Lines {
    rows: Vec<u64>,
    row_words: usize,
    cols: Vec<u64>,
    col_words: usize,
}

impl Lines {
    fn new(padded: &[u8], stride: usize, padded_height: usize) -> Self {
        let row_words = stride.div_ceil(64);
        let col_words = padded_height.div_ceil(64);
        let mut rows = vec![u64::MAX; padded_height * row_words];
        let mut cols = vec![u64::MAX; stride * col_words];
        for y in 0..padded_height {
            for x in 0..stride {
                if padded[y * stride + x] != 0 {
                    rows[y * row_words + x / 64] &= !(1u64 << (x % 64));
                    cols[x * col_words + y / 64] &= !(1u64 << (y % 64));
                }
            }
        }
        Self {
            rows,
            row_words,
            cols,
            col_words,
        }
    }
}

#[inline]
fn bit(line: &[u64], i: usize) -> bool {
    line[i / 64] >> (i % 64) & 1 == 1
}

/// Word `k` of the stops of a run going up the line (increasing bit index): blocked cells, and
/// cells with a neighbour line free there but blocked one cell back.
#[inline]
fn stops_forward(this: &[u64], left: &[u64], right: &[u64], k: usize) -> u64 {
    let back = |a: &[u64]| (a[k] << 1) | if k > 0 { a[k - 1] >> 63 } else { 1 };
    this[k] | (!left[k] & back(left)) | (!right[k] & back(right))
}

/// Word `k` of the stops of a run going down the line: as [`stops_forward`], one cell back
/// being one bit up.
#[inline]
fn stops_backward(this: &[u64], left: &[u64], right: &[u64], k: usize) -> u64 {
    let n = this.len();
    let back = |a: &[u64]| (a[k] >> 1) | if k + 1 < n { a[k + 1] << 63 } else { 1 << 63 };
    this[k] | (!left[k] & back(left)) | (!right[k] & back(right))
}

/// The first stop at or after bit `from` (there is one: the border is blocked).
#[inline]
fn first_stop_forward(this: &[u64], left: &[u64], right: &[u64], from: usize) -> usize {
    let mut k = from / 64;
    let mut word = stops_forward(this, left, right, k) & (u64::MAX << (from % 64));
    while word == 0 {
        k += 1;
        word = stops_forward(this, left, right, k);
    }
    k * 64 + word.trailing_zeros() as usize
}

/// The last stop at or before bit `from`.
#[inline]
fn first_stop_backward(this: &[u64], left: &[u64], right: &[u64], from: usize) -> usize {
    let mut k = from / 64;
    let keep = if from % 64 == 63 {
        u64::MAX
    } else {
        (1u64 << (from % 64 + 1)) - 1
    };
    let mut word = stops_backward(this, left, right, k) & keep;
    while word == 0 {
        k -= 1;
        word = stops_backward(this, left, right, k);
    }
    k * 64 + 63 - word.leading_zeros() as usize
}

impl Scan<'_> {
    #[inline]
    fn free(&self, p: isize) -> bool {
        self.free[p as usize] != 0
    }

    #[inline]
    fn offset(&self, dx: isize, dy: isize) -> isize {
        dx + dy * self.stride
    }

    /// Whether the straight run entering `p` going `(dx, dy)` (one of them 0) has a forced
    /// neighbour there: a side cell free while the cell diagonally behind it is blocked (the
    /// rule [`Self::jump_straight`] applies a word at a time, cell by cell for the tests).
    #[cfg(test)]
    fn forced_straight(&self, p: isize, dx: isize, dy: isize) -> bool {
        let (side, back) = if dx != 0 {
            (self.stride, -dx)
        } else {
            (1, -dy * self.stride)
        };
        (self.free(p - side) && !self.free(p - side + back))
            || (self.free(p + side) && !self.free(p + side + back))
    }

    /// The first jump point of the straight run that enters `p` going `(dx, dy)`: the first
    /// cell on the run that is blocked (none), the goal or has a forced neighbour, found a
    /// word (64 cells) at a time in the rows' or columns' bitsets.
    #[inline]
    fn jump_straight(&self, p: isize, dx: isize, dy: isize) -> Option<(isize, usize)> {
        if !self.free(p) {
            return None;
        }
        let stride = self.stride as usize;
        let (px, py) = (p as usize % stride, p as usize / stride);
        let (gx, gy) = (self.goal % stride, self.goal / stride);
        let l = self.lines;
        // Along a row (horizontal) or a column (vertical): the line, its two neighbours, the
        // position on it, the goal's position when it is on this line.
        let (set, words, at, line, goal_at) = if dy == 0 {
            (&l.rows, l.row_words, px, py, (gy == py).then_some(gx))
        } else {
            (&l.cols, l.col_words, py, px, (gx == px).then_some(gy))
        };
        let get = |k: usize| &set[k * words..(k + 1) * words];
        let (this, left, right) = (get(line), get(line - 1), get(line + 1));
        let forward = dx + dy > 0;
        let stop = if forward {
            first_stop_forward(this, left, right, at)
        } else {
            first_stop_backward(this, left, right, at)
        };
        let to_index = |i: usize| {
            if dy == 0 {
                (line * stride + i) as isize
            } else {
                (i * stride + line) as isize
            }
        };
        if let Some(g) = goal_at {
            if (forward && g >= at && g <= stop) || (!forward && g <= at && g >= stop) {
                return Some((to_index(g), g.abs_diff(at)));
            }
        }
        if bit(this, stop) {
            None
        } else {
            Some((to_index(stop), stop.abs_diff(at)))
        }
    }

    /// The directions worth scanning from `p`, reached going `(dx, dy)` (or from the start,
    /// `(0, 0)`): at most 8.
    fn directions(&self, p: isize, dx: isize, dy: isize, out: &mut Vec<(isize, isize)>) {
        out.clear();
        let diagonal_ok =
            |ddx: isize, ddy: isize| self.free(p + ddx) && self.free(p + ddy * self.stride);
        if (dx, dy) == (0, 0) {
            out.extend([(1, 0), (-1, 0), (0, 1), (0, -1)]);
            for d in [(1, 1), (1, -1), (-1, 1), (-1, -1)] {
                if diagonal_ok(d.0, d.1) {
                    out.push(d);
                }
            }
        } else {
            // Every node expanded but the start was entered straight: a diagonal run's finds
            // are reached straight, and the goal, the only cell a run itself reaches, ends the
            // search.
            debug_assert!(dx == 0 || dy == 0, "expanded a node entered diagonally");
            out.push((dx, dy));
            // The sides: a forced neighbour there, and the diagonal past it.
            let sides = if dx != 0 {
                [(0, -1), (0, 1)]
            } else {
                [(-1, 0), (1, 0)]
            };
            for (sx, sy) in sides {
                let side = p + self.offset(sx, sy);
                if self.free(side) && !self.free(side - self.offset(dx, dy)) {
                    out.push((sx, sy));
                    if diagonal_ok(dx + sx, dy + sy) {
                        out.push((dx + sx, dy + sy));
                    }
                }
            }
        }
    }
}

impl Jps {
    /// Buffers for grids of `grid`'s size.
    pub fn new(grid: &Grid) -> Self {
        let n = (grid.width() + 2) * (grid.height() + 2);
        let mut j = Self {
            width: grid.width(),
            height: grid.height(),
            copied: Vec::new(),
            padded: vec![0; n],
            lines: Lines::default(),
            nodes: vec![Node::default(); n],
            generation: 0,
            heap: BinaryHeap::new(),
            landmarks: None,
        };
        j.copy(grid);
        j
    }

    /// Orders later searches by `landmarks`' differential heuristic (see [`Landmarks::new`]
    /// for their cost), or by the octile distance alone with `None`; returns the landmarks
    /// used before. They serve every query on a grid that blocks at least what theirs blocked
    /// (obstacles added); they are dropped, and searches go on with the octile distance, when
    /// the last grid searched or a later query's grid frees a cell theirs had blocked.
    pub fn set_landmarks(&mut self, landmarks: Option<Landmarks>) -> Option<Landmarks> {
        let valid = landmarks.filter(|l| l.covers(&self.copied));
        std::mem::replace(&mut self.landmarks, valid)
    }

    /// The landmarks in use, if any.
    pub fn landmarks(&self) -> Option<&Landmarks> {
        self.landmarks.as_ref()
    }

    fn copy(&mut self, grid: &Grid) {
        let stride = self.width + 2;
        for (y, row) in grid.cells().chunks(self.width.max(1)).enumerate() {
            let at = (y + 1) * stride + 1;
            for (cell, &free) in self.padded[at..at + row.len()].iter_mut().zip(row) {
                *cell = u8::from(free);
            }
        }
        self.copied.clear();
        self.copied.extend_from_slice(grid.cells());
        self.lines = Lines::new(&self.padded, stride, self.height + 2);
    }

    /// The padded index of a cell.
    fn index(&self, (x, y): Cell) -> usize {
        (y + 1) * (self.width + 2) + x + 1
    }

    /// The cell of a padded index.
    fn cell(&self, p: usize) -> Cell {
        let stride = self.width + 2;
        (p % stride - 1, p / stride - 1)
    }

    /// The shortest path from `start` to `goal`, or `None` when there is none (or either end is
    /// blocked). [`GridPath::cells`] lists every cell, as A*'s does; [`GridPath::expanded`]
    /// counts jump points.
    pub fn search(&mut self, grid: &Grid, start: Cell, goal: Cell) -> Option<GridPath> {
        self.search_bounded(grid, start, goal, usize::MAX).ok()
    }

    /// [`Jps::search`] that expands at most `max_expansions` jump points.
    pub fn search_bounded(
        &mut self,
        grid: &Grid,
        start: Cell,
        goal: Cell,
        max_expansions: usize,
    ) -> Result<GridPath, SearchError> {
        assert_eq!(
            (grid.width(), grid.height()),
            (self.width, self.height),
            "grid size changed"
        );
        if !grid.passable(start) || !grid.passable(goal) {
            return Err(SearchError::NoPath);
        }
        if grid.cells() != self.copied.as_slice() {
            self.copy(grid);
            if self.landmarks.as_ref().is_some_and(|l| !l.valid_for(grid)) {
                self.landmarks = None;
            }
        }
        let width = self.width;
        let landmarks = self.landmarks.as_ref();
        let goal_cell = goal.1 * width + goal.0;
        // The heuristic at padded `(x, y)`: the octile distance, raised by the landmarks.
        let heuristic = |(x, y): Cell| {
            let h = octile((x, y), (goal.0 + 1, goal.1 + 1));
            landmarks.map_or(h, |l| h.max(l.bound((y - 1) * width + x - 1, goal_cell)))
        };
        let h_start = heuristic((start.0 + 1, start.1 + 1));
        if h_start.is_infinite() {
            // The landmarks put the ends in different components.
            return Err(SearchError::NoPath);
        }
        // Stamps hold the generation shifted by one: 2^31 queries before a reset.
        self.generation = (self.generation + 1) & (u32::MAX >> 1);
        if self.generation == 0 {
            self.nodes.fill(Node::default());
            self.generation = 1;
        }
        let (seen, closed) = (self.generation << 1, (self.generation << 1) | 1);
        let stride = self.width + 2;
        let (s, t) = (self.index(start), self.index(goal));
        let padded = std::mem::take(&mut self.padded);
        let lines = std::mem::take(&mut self.lines);
        let scan = Scan {
            free: &padded,
            stride: stride as isize,
            goal: t,
            lines: &lines,
        };
        self.heap.clear();
        self.nodes[s] = Node {
            g: 0.0,
            parent: u32::MAX,
            stamp: seen,
            dir: (0, 0),
        };
        self.heap
            .push(Reverse((h_start.to_bits(), !0.0f64.to_bits(), s as u32)));
        let mut expanded = 0;
        let mut dirs = Vec::with_capacity(8);
        let mut result = Err(SearchError::NoPath);
        while let Some(Reverse((_, _, n))) = self.heap.pop() {
            let ni = n as usize;
            let node = self.nodes[ni];
            if node.stamp == closed {
                continue;
            }
            if expanded == max_expansions {
                result = Err(SearchError::BudgetExhausted);
                break;
            }
            self.nodes[ni].stamp = closed;
            expanded += 1;
            if ni == t {
                result = Ok(self.path(ni, expanded));
                break;
            }
            let (dx, dy) = (isize::from(node.dir.0), isize::from(node.dir.1));
            scan.directions(ni as isize, dx, dy, &mut dirs);
            // A successor: jump point `m`, `straight` cells and `diagonal` steps from `n`
            // (diagonal steps first), entered going `dir`.
            let mut reach = |m: usize, diagonal: usize, straight: usize, dir: (isize, isize)| {
                let old = self.nodes[m];
                if old.stamp == closed {
                    return;
                }
                let ng = node.g + diagonal as f64 * SQRT2 + straight as f64;
                if old.stamp != seen || ng < old.g {
                    self.nodes[m] = Node {
                        g: ng,
                        parent: n,
                        stamp: seen,
                        dir: (dir.0 as i8, dir.1 as i8),
                    };
                    let h = heuristic((m % stride, m / stride));
                    self.heap
                        .push(Reverse(((ng + h).to_bits(), !ng.to_bits(), m as u32)));
                }
            };
            for &(ddx, ddy) in &dirs {
                let first = ni as isize + scan.offset(ddx, ddy);
                if ddx == 0 || ddy == 0 {
                    if let Some((j, past)) = scan.jump_straight(first, ddx, ddy) {
                        reach(j as usize, 0, past + 1, (ddx, ddy));
                    }
                    continue;
                }
                // Diagonal: the cells of the run are not made jump points; what its straight
                // sub-runs find is a successor of `n` itself (Harabor & Grastien 2014's
                // intermediate pruning), so each sub-run is scanned once, and the run goes on
                // past them until it is blocked.
                let (h, v) = (ddx, ddy * scan.stride);
                let mut p = first;
                let mut k = 1;
                while scan.free(p) {
                    if p as usize == t {
                        reach(t, k, 0, (ddx, ddy));
                        break;
                    }
                    if let Some((j, past)) = scan.jump_straight(p + h, ddx, 0) {
                        reach(j as usize, k, past + 1, (ddx, 0));
                    }
                    if let Some((j, past)) = scan.jump_straight(p + v, 0, ddy) {
                        reach(j as usize, k, past + 1, (0, ddy));
                    }
                    // The next diagonal step needs both cells beside it.
                    if !(scan.free(p + h) && scan.free(p + v)) {
                        break;
                    }
                    p += h + v;
                    k += 1;
                }
            }
        }
        self.padded = padded;
        self.lines = lines;
        result
    }

    /// The path to `goal` through its jump points, every cell between them filled in.
    fn path(&self, goal: usize, expanded: usize) -> GridPath {
        let mut jumps = Vec::new();
        let mut n = goal as u32;
        while n != u32::MAX {
            let (x, y) = self.cell(n as usize);
            jumps.push((x as isize, y as isize));
            n = self.nodes[n as usize].parent;
        }
        jumps.reverse();
        let mut cells = vec![(jumps[0].0 as usize, jumps[0].1 as usize)];
        // Between jump points: diagonal steps first, then straight ones (a successor found by
        // a diagonal run's straight sub-run).
        for pair in jumps.windows(2) {
            let (mut x, mut y) = pair[0];
            while (x, y) != pair[1] {
                x += (pair[1].0 - x).signum();
                y += (pair[1].1 - y).signum();
                cells.push((x as usize, y as usize));
            }
        }
        GridPath {
            length: cells_length(&cells),
            cells,
            expanded,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::astar::AStar;
    use proptest::prelude::*;

    #[test]
    fn an_open_room_takes_few_expansions() {
        let g = Grid::new(64, 64, vec![true; 64 * 64]);
        let mut j = Jps::new(&g);
        let p = j.search(&g, (0, 0), (63, 40)).unwrap();
        assert!((p.length - octile((0, 0), (63, 40))).abs() < 1e-9);
        assert!(p.expanded <= 4, "{} jump points", p.expanded);
        let a = AStar::new(&g).search(&g, (0, 0), (63, 40)).unwrap();
        assert!(a.expanded > 10 * p.expanded);
    }

    #[test]
    fn landmarks_cut_a_mazes_expansions_and_go_when_a_cell_is_freed() {
        // A comb: teeth hang from the top corridor towards the goal, in the bottom corridor,
        // but end at a wall; the only way down is at the right end.
        let rows = [
            ".....................",
            ".#.#.#.#.#.#.#.#.#.#.",
            ".#.#.#.#.#.#.#.#.#.#.",
            ".#.#.#.#.#.#.#.#.#.#.",
            "####################.",
            ".....................",
        ];
        let g = Grid::from_rows(&rows);
        let (s, t) = ((10, 0), (10, 5));
        let plain = Jps::new(&g).search(&g, s, t).unwrap();
        let mut guided = Jps::new(&g);
        assert!(guided.set_landmarks(Some(Landmarks::new(&g, 2))).is_none());
        let p = guided.search(&g, s, t).unwrap();
        assert_eq!((p.length, plain.length), (25.0, 25.0));
        assert!(
            p.expanded < plain.expanded,
            "{} against {}",
            p.expanded,
            plain.expanded
        );
        // A wall across the bottom corridor: the landmarks still hold; there is no way now.
        let mut walled = g.cells().to_vec();
        walled[5 * 21 + 15] = false;
        let walled = Grid::new(21, 6, walled);
        assert!(guided.search(&walled, s, t).is_none());
        assert!(guided.landmarks().is_some());
        // A gap opened under the middle tooth: the landmarks' bound no longer holds; they go.
        let mut opened = g.cells().to_vec();
        opened[4 * 21 + 10] = true;
        let opened = Grid::new(21, 6, opened);
        let p = guided.search(&opened, s, t).unwrap();
        assert!(guided.landmarks().is_none());
        assert_eq!(p.length, 5.0, "straight down through the gap");
    }

    /// The straight run as the rules say it, cell by cell.
    fn jump_straight_by_cells(
        scan: &Scan,
        mut p: isize,
        dx: isize,
        dy: isize,
    ) -> Option<(isize, usize)> {
        let mut past = 0;
        loop {
            if !scan.free(p) {
                return None;
            }
            if p as usize == scan.goal || scan.forced_straight(p, dx, dy) {
                return Some((p, past));
            }
            p += scan.offset(dx, dy);
            past += 1;
        }
    }

    fn random_grid() -> impl Strategy<Value = (Grid, Cell, Cell)> {
        (3usize..24, 3usize..24, 0.55f64..0.95).prop_flat_map(|(w, h, p)| {
            (
                proptest::collection::vec(proptest::bool::weighted(p), w * h),
                (0..w, 0..h),
                (0..w, 0..h),
            )
                .prop_map(move |(cells, s, t)| (Grid::new(w, h, cells), s, t))
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// The word-at-a-time scan stops where the cell-by-cell one does, from every cell each
        /// way (grids wider and taller than a word, so runs cross words).
        #[test]
        fn bitset_runs_stop_where_the_rules_say(
            (w, h) in (1usize..140, 1usize..140),
            seed in any::<u64>(),
            goal in any::<(usize, usize)>(),
        ) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let cells: Vec<bool> = (0..w * h).map(|_| rng.random_bool(0.8)).collect();
            let g = Grid::new(w, h, cells);
            let j = Jps::new(&g);
            // A search's goal is free (it checks before it scans).
            let goal = (goal.0 % w, goal.1 % h);
            let goal = if g.passable(goal) { j.index(goal) } else { usize::MAX };
            let scan = Scan { free: &j.padded, stride: (w + 2) as isize, goal, lines: &j.lines };
            for y in 0..h {
                for x in 0..w {
                    let p = j.index((x, y)) as isize;
                    for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                        prop_assert_eq!(
                            scan.jump_straight(p, dx, dy),
                            jump_straight_by_cells(&scan, p, dx, dy),
                            "({}, {}) going ({}, {})", x, y, dx, dy
                        );
                    }
                }
            }
        }

        /// As short as A*'s, found exactly when A* finds one, and a valid chain of steps; with
        /// landmarks too (`k` of them, 0 for none).
        #[test]
        fn it_agrees_with_a_star((g, s, t) in random_grid(), k in 0usize..4) {
            let a = AStar::new(&g).search(&g, s, t);
            let mut search = Jps::new(&g);
            search.set_landmarks((k > 0).then(|| Landmarks::new(&g, k)));
            let j = search.search(&g, s, t);
            prop_assert_eq!(a.is_some(), j.is_some());
            if let (Some(a), Some(j)) = (a, j) {
                prop_assert!((a.length - j.length).abs() < 1e-9, "{} against {}", j.length, a.length);
                prop_assert_eq!(j.cells.first(), Some(&s));
                prop_assert_eq!(j.cells.last(), Some(&t));
                for w in j.cells.windows(2) {
                    prop_assert!(g.passable(w[0]) && g.passable(w[1]));
                    let (dx, dy) = (w[0].0.abs_diff(w[1].0), w[0].1.abs_diff(w[1].1));
                    prop_assert!(dx <= 1 && dy <= 1 && dx + dy > 0);
                    if dx == 1 && dy == 1 {
                        prop_assert!(g.passable((w[1].0, w[0].1)) && g.passable((w[0].0, w[1].1)));
                    }
                }
            }
        }
    }
}
