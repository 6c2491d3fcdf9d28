//! Visibility graph over polygons (seed 004; algorithms.md §3.4): nodes are start, goal and the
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
    fn worked_case_of_algorithms_3_4() {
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

    #[test]
    fn a_walled_in_goal_has_no_path() {
        let box_ = vec![(4.0, -1.0), (6.0, -1.0), (6.0, 1.0), (4.0, 1.0)];
        // The goal is a vertex-free point inside: nothing can see it.
        let g = VisibilityGraph::build((0.0, 0.0), (5.0, 0.0), &[box_]);
        assert!(g.shortest_path().is_none());
    }
}
