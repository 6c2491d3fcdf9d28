//! Visibility graph over polygons (Siegwart & Nourbakhsh 2004; docs/planning.md): nodes are start, goal and the
//! (grown) polygon vertices; an edge joins two nodes when the segment between them crosses no
//! polygon interior (touching edges and vertices is allowed). Dijkstra on Euclidean lengths.
//! Pure.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

type P = (f64, f64);

fn cross(o: P, a: P, b: P) -> f64 {
    (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
}

fn dist(a: P, b: P) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

fn segment_distance(p: P, a: P, b: P) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 == 0.0 {
        0.0
    } else {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    };
    (p.0 - (a.0 + t * dx)).hypot(p.1 - (a.1 + t * dy))
}

/// Whether `p` lies strictly inside `poly` (not on its boundary).
fn strictly_inside(p: P, poly: &[P]) -> bool {
    let n = poly.len();
    if (0..n).any(|i| segment_distance(p, poly[i], poly[(i + 1) % n]) < 1e-9) {
        return false;
    }
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a.1 > p.1) != (b.1 > p.1) && p.0 < (b.0 - a.0) * (p.1 - a.1) / (b.1 - a.1) + a.0 {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Whether segment p–q is free: no proper crossing of a polygon edge and no sample point strictly
/// inside a polygon.
pub fn visible(p: P, q: P, polygons: &[Vec<P>]) -> bool {
    for poly in polygons {
        let n = poly.len();
        let (lo, hi) = bounding_box(poly);
        if p.0.max(q.0) < lo.0 || p.0.min(q.0) > hi.0 || p.1.max(q.1) < lo.1 || p.1.min(q.1) > hi.1
        {
            continue;
        }
        for i in 0..n {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            let (d1, d2) = (cross(p, q, a), cross(p, q, b));
            let (d3, d4) = (cross(a, b, p), cross(a, b, q));
            if d1 * d2 < -1e-12 && d3 * d4 < -1e-12 {
                return false;
            }
        }
        for k in 0..16 {
            let t = (f64::from(k) + 0.5) / 16.0;
            if strictly_inside((p.0 + (q.0 - p.0) * t, p.1 + (q.1 - p.1) * t), poly) {
                return false;
            }
        }
    }
    true
}

fn bounding_box(poly: &[P]) -> (P, P) {
    poly.iter().fold(
        (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        ),
        |(lo, hi), &v| {
            (
                (lo.0.min(v.0), lo.1.min(v.1)),
                (hi.0.max(v.0), hi.1.max(v.1)),
            )
        },
    )
}

/// The convex hull of `points`, counter-clockwise, without collinear points (Andrew's monotone
/// chain).
pub fn convex_hull(points: &[P]) -> Vec<P> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<P> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &P>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 1e-9
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

fn is_convex(poly: &[P]) -> bool {
    let n = poly.len();
    let signs: Vec<f64> = (0..n)
        .map(|i| cross(poly[i], poly[(i + 1) % n], poly[(i + 2) % n]))
        .filter(|c| c.abs() > 1e-12)
        .collect();
    signs.iter().all(|&c| c > 0.0) || signs.iter().all(|&c| c < 0.0)
}

/// The regular `sides`-gon circumscribed about a disc of `radius` at `centre` (it contains the
/// disc).
pub fn circumscribed(centre: P, radius: f64, sides: usize) -> Vec<P> {
    let r = radius / (std::f64::consts::PI / sides as f64).cos();
    (0..sides)
        .map(|k| {
            let a = std::f64::consts::TAU * (k as f64 + 0.5) / sides as f64;
            (centre.0 + r * a.cos(), centre.1 + r * a.sin())
        })
        .collect()
}

/// `poly` grown by `radius` (Siegwart & Nourbakhsh 2004: "grow obstacles to avoid collisions"): the Minkowski sum
/// with a disc, taken with the circumscribed `sides`-gon so the result contains the exact sum. A
/// convex polygon gives one convex piece; a non-convex one gives one piece per edge (the edge
/// swept by the disc), whose union is the grown boundary band.
pub fn grow(poly: &[P], radius: f64, sides: usize) -> Vec<Vec<P>> {
    let disc = circumscribed((0.0, 0.0), radius, sides);
    let sum = |pts: &[P]| {
        let all: Vec<P> = pts
            .iter()
            .flat_map(|p| disc.iter().map(move |d| (p.0 + d.0, p.1 + d.1)))
            .collect();
        convex_hull(&all)
    };
    if poly.len() < 3 || is_convex(poly) {
        return vec![sum(poly)];
    }
    (0..poly.len())
        .map(|i| sum(&[poly[i], poly[(i + 1) % poly.len()]]))
        .collect()
}

/// A visibility roadmap over fixed (grown) obstacle pieces inside a rectangle, built once; each
/// query adds its start, its goal and any extra pieces (obstacles seen since, blockages).
#[derive(Debug, Clone, PartialEq)]
pub struct Roadmap {
    pieces: Vec<Vec<P>>,
    bounds: (P, P),
    push_m: f64,
    nodes: Vec<P>,
    edges: Vec<(usize, usize)>,
}

impl Roadmap {
    /// The roadmap among `pieces` (convex, counter-clockwise, as [`grow`] and [`circumscribed`]
    /// make them), for paths inside the rectangle `bounds` (lower-left, upper-right; already
    /// shrunk by the growth radius). Its nodes are the pieces' vertices pushed off their corners
    /// by up to `push_m` ([`Roadmap::push_off`]); vertices outside the bounds or strictly inside
    /// another piece are no nodes.
    pub fn new(pieces: Vec<Vec<P>>, bounds: (P, P), push_m: f64) -> Self {
        let mut map = Self {
            pieces,
            bounds,
            push_m,
            nodes: Vec::new(),
            edges: Vec::new(),
        };
        let nodes = map.push_off(&map.pieces, &[]);
        map.nodes = nodes.into_iter().filter(|&v| map.free(v, &[])).collect();
        for i in 0..map.nodes.len() {
            for j in (i + 1)..map.nodes.len() {
                if visible(map.nodes[i], map.nodes[j], &map.pieces) {
                    map.edges.push((i, j));
                }
            }
        }
        map
    }

    /// Nodes of the fixed roadmap.
    pub fn n_nodes(&self) -> usize {
        self.nodes.len()
    }

    /// The vertices of `of`, each pushed outwards along its corner's bisector, so that shortest
    /// paths, which run from corner to corner, keep more than the growth from the obstacle
    /// where there is room: by `push_m`, but no more than half the way to the nearest other
    /// piece (fixed or `extra`; a narrow passage keeps its middle free) and only to a
    /// [`Roadmap::free`] point; else the vertex stays where it is.
    fn push_off(&self, of: &[Vec<P>], extra: &[Vec<P>]) -> Vec<P> {
        let mut out = Vec::with_capacity(of.iter().map(Vec::len).sum());
        for piece in of {
            let n = piece.len();
            for i in 0..n {
                let v = piece[i];
                if self.push_m <= 0.0 || n < 3 {
                    out.push(v);
                    continue;
                }
                let outward = |a: P, b: P| {
                    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
                    let len = dx.hypot(dy).max(1e-12);
                    (dy / len, -dx / len)
                };
                let (n1, n2) = (
                    outward(piece[(i + n - 1) % n], v),
                    outward(v, piece[(i + 1) % n]),
                );
                let (bx, by) = (n1.0 + n2.0, n1.1 + n2.1);
                let blen = bx.hypot(by);
                if blen < 1e-9 {
                    out.push(v);
                    continue;
                }
                let room = self
                    .pieces
                    .iter()
                    .chain(extra)
                    .filter(|other| !std::ptr::eq(*other, piece))
                    .map(|other| {
                        if strictly_inside(v, other) {
                            0.0
                        } else {
                            (0..other.len())
                                .map(|k| {
                                    segment_distance(v, other[k], other[(k + 1) % other.len()])
                                })
                                .fold(f64::INFINITY, f64::min)
                        }
                    })
                    .fold(f64::INFINITY, f64::min);
                let t = self.push_m.min(room / 2.0);
                let q = (v.0 + t * bx / blen, v.1 + t * by / blen);
                out.push(if t > 1e-3 && self.free(q, extra) {
                    q
                } else {
                    v
                });
            }
        }
        out
    }

    /// Whether `p` is inside the bounds and not strictly inside a piece (fixed or `extra`).
    pub fn free(&self, p: P, extra: &[Vec<P>]) -> bool {
        let (lo, hi) = self.bounds;
        (lo.0..=hi.0).contains(&p.0)
            && (lo.1..=hi.1).contains(&p.1)
            && !self
                .pieces
                .iter()
                .chain(extra)
                .any(|poly| strictly_inside(p, poly))
    }

    /// The nearest point to `p` that is [`Roadmap::free`] within `max_m`, searched on rings
    /// every `step_m` (32 directions each): where a start inside the grown shapes leaves them.
    pub fn nearest_free(&self, p: P, extra: &[Vec<P>], max_m: f64, step_m: f64) -> Option<P> {
        if self.free(p, extra) {
            return Some(p);
        }
        let rings = (max_m / step_m).floor() as usize;
        (1..=rings).find_map(|k| {
            let r = k as f64 * step_m;
            (0..32).find_map(|i| {
                let a = std::f64::consts::TAU * f64::from(i) / 32.0;
                let q = (p.0 + r * a.cos(), p.1 + r * a.sin());
                self.free(q, extra).then_some(q)
            })
        })
    }

    /// The shortest path from `start` to `goal` among the fixed pieces and `extra` ones: its
    /// points and length, or `None` when there is none. Both ends must be [`Roadmap::free`].
    pub fn shortest_path(&self, start: P, goal: P, extra: &[Vec<P>]) -> Option<(Vec<P>, f64)> {
        if !self.free(start, extra) || !self.free(goal, extra) {
            return None;
        }
        let mut nodes = vec![start, goal];
        nodes.extend_from_slice(&self.nodes);
        let fixed = nodes.len();
        nodes.extend(
            self.push_off(extra, extra)
                .into_iter()
                .filter(|&v| self.free(v, extra)),
        );
        let mut edges: Vec<(usize, usize)> = self
            .edges
            .iter()
            .map(|&(i, j)| (i + 2, j + 2))
            .filter(|&(i, j)| visible(nodes[i], nodes[j], extra))
            .collect();
        for i in 0..nodes.len() {
            // Edges from the ends and the extra vertices to everything; the fixed pairs are known.
            let from = if i < 2 || i >= fixed { i + 1 } else { fixed };
            for j in from..nodes.len() {
                if visible(nodes[i], nodes[j], &self.pieces) && visible(nodes[i], nodes[j], extra) {
                    edges.push((i, j));
                }
            }
        }
        VisibilityGraph { nodes, edges }.shortest_path()
    }
}

/// A visibility graph.
#[derive(Debug, Clone, PartialEq)]
pub struct VisibilityGraph {
    /// Node positions: start, goal, then every vertex.
    pub nodes: Vec<P>,
    /// Edges (i, j), i < j.
    pub edges: Vec<(usize, usize)>,
}

impl VisibilityGraph {
    /// The graph for `start`, `goal` and `polygons`.
    pub fn build(start: P, goal: P, polygons: &[Vec<P>]) -> Self {
        let mut nodes = vec![start, goal];
        for poly in polygons {
            nodes.extend_from_slice(poly);
        }
        let mut edges = Vec::new();
        for i in 0..nodes.len() {
            for j in (i + 1)..nodes.len() {
                if visible(nodes[i], nodes[j], polygons) {
                    edges.push((i, j));
                }
            }
        }
        Self { nodes, edges }
    }

    /// Shortest path from node 0 (start) to node 1 (goal): its points and length.
    pub fn shortest_path(&self) -> Option<(Vec<P>, f64)> {
        let n = self.nodes.len();
        let mut adj = vec![Vec::new(); n];
        for &(i, j) in &self.edges {
            let w = dist(self.nodes[i], self.nodes[j]);
            adj[i].push((j, w));
            adj[j].push((i, w));
        }
        let mut best = vec![f64::INFINITY; n];
        let mut parent = vec![usize::MAX; n];
        let mut heap = BinaryHeap::new();
        best[0] = 0.0;
        heap.push(Reverse((0u64, 0usize)));
        while let Some(Reverse((bits, u))) = heap.pop() {
            let d = f64::from_bits(bits);
            if d > best[u] {
                continue;
            }
            if u == 1 {
                break;
            }
            for &(v, w) in &adj[u] {
                if d + w < best[v] {
                    best[v] = d + w;
                    parent[v] = u;
                    heap.push(Reverse(((d + w).to_bits(), v)));
                }
            }
        }
        if best[1].is_infinite() {
            return None;
        }
        let mut path = vec![self.nodes[1]];
        let mut u = 1;
        while parent[u] != usize::MAX {
            u = parent[u];
            path.push(self.nodes[u]);
        }
        path.reverse();
        Some((path, best[1]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn case_g1_rectangle_and_triangle() {
        let rect = vec![(2.0, -1.0), (4.0, -1.0), (4.0, 2.0), (2.0, 2.0)];
        let tri = vec![(6.0, -2.0), (8.0, -2.0), (7.0, 1.0)];
        let g = VisibilityGraph::build((0.0, 0.0), (10.0, 0.0), &[rect, tri]);
        assert_eq!(g.nodes.len(), 9);
        let (path, length) = g.shortest_path().unwrap();
        assert!((length - 11.003897).abs() < 1e-6, "{length} via {path:?}");
        assert_eq!(
            path,
            [
                (0.0, 0.0),
                (2.0, -1.0),
                (4.0, -1.0),
                (7.0, 1.0),
                (10.0, 0.0)
            ]
        );
        assert_eq!(g.edges.len(), 17, "{:?}", g.edges);
    }

    fn square_distance(p: P, sq: &[P]) -> f64 {
        (0..sq.len())
            .map(|i| segment_distance(p, sq[i], sq[(i + 1) % sq.len()]))
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn growing_a_convex_polygon_contains_the_disc_sum() {
        let sq = vec![(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)];
        let grown = grow(&sq, 0.5, 8);
        assert_eq!(grown.len(), 1);
        let g = &grown[0];
        // The octagon's axis-parallel sides merge with the square's: an octagon again.
        assert_eq!(g.len(), 8, "{g:?}");
        let outer = 0.5 / (std::f64::consts::PI / 8.0).cos();
        for &v in g {
            let d = square_distance(v, &sq);
            assert!(d >= 0.5 - 1e-9 && d <= outer + 1e-9, "{v:?} at {d}");
        }
        // Every point just within the radius of the square is inside the grown polygon.
        for k in 0..64 {
            let a = std::f64::consts::TAU * f64::from(k) / 64.0;
            let corner = (1.0 + a.cos().signum(), 0.5 + 0.5 * a.sin().signum());
            let p = (corner.0 + 0.499 * a.cos(), corner.1 + 0.499 * a.sin());
            assert!(square_distance(p, &sq) < 0.5);
            assert!(strictly_inside(p, g), "{p:?}");
        }
        assert!(!strictly_inside((2.0 + outer + 0.01, 0.5), g));
        assert!(strictly_inside((2.49, 0.5), g));
    }

    #[test]
    fn a_non_convex_polygon_grows_edge_by_edge() {
        let l = vec![
            (0.0, 0.0),
            (3.0, 0.0),
            (3.0, 1.0),
            (1.0, 1.0),
            (1.0, 3.0),
            (0.0, 3.0),
        ];
        let grown = grow(&l, 0.25, 8);
        assert_eq!(grown.len(), 6);
        // The notch of the L stays open beyond the growth.
        let notch = (2.5, 2.5);
        assert!(!grown.iter().any(|g| strictly_inside(notch, g)));
        assert!(grown.iter().any(|g| strictly_inside((2.0, 1.2), g)));
    }

    #[test]
    fn the_roadmap_answers_the_worked_case_and_routes_round_extra_pieces() {
        let rect = vec![(2.0, -1.0), (4.0, -1.0), (4.0, 2.0), (2.0, 2.0)];
        let tri = vec![(6.0, -2.0), (8.0, -2.0), (7.0, 1.0)];
        let map = Roadmap::new(vec![rect, tri], ((-5.0, -5.0), (15.0, 5.0)), 0.0);
        assert_eq!(map.n_nodes(), 7);
        let (path, length) = map.shortest_path((0.0, 0.0), (10.0, 0.0), &[]).unwrap();
        assert!((length - 11.003897).abs() < 1e-6, "{length} via {path:?}");
        // A box put over the lower route sends the path over the top: 11.152982.
        let extra = vec![vec![(4.5, -3.0), (5.5, -3.0), (5.5, 0.5), (4.5, 0.5)]];
        let (path, length) = map.shortest_path((0.0, 0.0), (10.0, 0.0), &extra).unwrap();
        assert!((length - 11.152982).abs() < 1e-6, "{length} via {path:?}");
        // A start inside a piece leaves it for the nearest free point.
        let out = map.nearest_free((3.0, 1.8), &[], 0.5, 0.05).unwrap();
        assert!(
            (out.1 - 2.0).abs() < 0.05 + 1e-9 && map.free(out, &[]),
            "{out:?}"
        );
        assert!(map.nearest_free((3.0, 0.0), &[], 0.5, 0.05).is_none());
        // Ends outside the bounds or inside a piece have no path.
        assert!(map.shortest_path((0.0, 0.0), (20.0, 0.0), &[]).is_none());
        assert!(map.shortest_path((3.0, 0.0), (10.0, 0.0), &[]).is_none());
    }

    #[test]
    fn roadmap_vertices_are_pushed_off_their_corners_where_there_is_room() {
        // A lone box: each corner node moves out along its bisector by the whole push, and the
        // path round it keeps that much more than the growth at the corners.
        let square = vec![(4.0, -1.0), (6.0, -1.0), (6.0, 1.0), (4.0, 1.0)];
        let map = Roadmap::new(vec![square.clone()], ((-5.0, -5.0), (15.0, 5.0)), 0.2);
        assert_eq!(map.n_nodes(), 4);
        let (path, length) = map.shortest_path((0.0, 0.0), (10.0, 0.0), &[]).unwrap();
        for &corner in &path[1..path.len() - 1] {
            let d = square_distance(corner, &square);
            assert!((d - 0.2).abs() < 1e-9, "{corner:?} at {d}");
        }
        let unpushed = Roadmap::new(vec![square.clone()], ((-5.0, -5.0), (15.0, 5.0)), 0.0);
        let (_, shortest) = unpushed
            .shortest_path((0.0, 0.0), (10.0, 0.0), &[])
            .unwrap();
        assert!(
            length > shortest && length < shortest + 0.5,
            "{length} {shortest}"
        );

        // Two boxes 0.2 apart: the corners facing the gap move by half of it, the outer
        // corners by the whole push.
        let other = vec![(4.0, 1.2), (6.0, 1.2), (6.0, 3.0), (4.0, 3.0)];
        let map = Roadmap::new(
            vec![square.clone(), other.clone()],
            ((-5.0, -5.0), (15.0, 5.0)),
            0.2,
        );
        let node_at = |corner: P| {
            *map.nodes
                .iter()
                .min_by(|a, b| dist(**a, corner).total_cmp(&dist(**b, corner)))
                .unwrap()
        };
        let facing = node_at((4.0, 1.0));
        assert!(
            (square_distance(facing, &square) - 0.1).abs() < 1e-9,
            "{facing:?}"
        );
        assert!(square_distance(facing, &other) > 0.1, "{facing:?}");
        let outer = node_at((4.0, -1.0));
        assert!(
            (square_distance(outer, &square) - 0.2).abs() < 1e-9,
            "{outer:?}"
        );
    }

    mod properties {
        use super::*;
        use proptest::prelude::*;

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(64))]

            /// Among random grown boxes, a roadmap path runs between its ends, crosses no piece,
            /// and is no shorter than the straight line.
            #[test]
            fn roadmap_paths_cross_no_piece(
                boxes in proptest::collection::vec((1.0..9.0f64, 1.0..5.0f64, 0.2..1.5f64, 0.2..1.5f64), 0..6),
                gy in 0.5..5.5f64,
                push in prop_oneof![Just(0.0), 0.0..0.3f64],
            ) {
                let pieces: Vec<Vec<P>> = boxes
                    .iter()
                    .flat_map(|&(x, y, w, h)| {
                        grow(&[(x, y), (x + w, y), (x + w, y + h), (x, y + h)], 0.3, 8)
                    })
                    .collect();
                let map = Roadmap::new(pieces.clone(), ((0.0, 0.0), (10.0, 6.0)), push);
                let (start, goal) = ((0.2, 3.0), (9.8, gy));
                if let Some((path, length)) = map.shortest_path(start, goal, &[]) {
                    prop_assert_eq!(path.first(), Some(&start));
                    prop_assert_eq!(path.last(), Some(&goal));
                    prop_assert!(length >= dist(start, goal) - 1e-9);
                    for s in path.windows(2) {
                        prop_assert!(visible(s[0], s[1], &pieces), "{:?}", s);
                    }
                } else {
                    // No path only when an end is enclosed or the way is walled off; the
                    // straight line then is not free either.
                    prop_assert!(!visible(start, goal, &pieces));
                }
            }
        }
    }

    #[test]
    fn a_walled_in_goal_has_no_path() {
        let box_ = vec![(4.0, -1.0), (6.0, -1.0), (6.0, 1.0), (4.0, 1.0)];
        // The goal is a vertex-free point inside: nothing can see it.
        let g = VisibilityGraph::build((0.0, 0.0), (5.0, 0.0), &[box_]);
        assert!(g.shortest_path().is_none());
    }
}
