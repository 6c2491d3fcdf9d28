//! Bug2 (Lumelsky & Stepanov; Siegwart & Nourbakhsh 2004; docs/local-avoidance.md) among polygons, turning left at a
//! hit point (the obstacle stays on the robot's right: clockwise around it). Pure.

type P = (f64, f64);

fn dist(a: P, b: P) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

fn cross(o: P, a: P, b: P) -> f64 {
    (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
}

/// Counter-clockwise copy of `poly`.
fn ccw(poly: &[P]) -> Vec<P> {
    let area: f64 = (0..poly.len())
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            a.0 * b.1 - b.0 * a.1
        })
        .sum();
    let mut v = poly.to_vec();
    if area < 0.0 {
        v.reverse();
    }
    v
}

fn inside(p: P, poly: &[P]) -> bool {
    let mut inside = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[j]);
        if (a.1 > p.1) != (b.1 > p.1) && p.0 < (b.0 - a.0) * (p.1 - a.1) / (b.1 - a.1) + a.0 {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Intersection parameter t ∈ [0, 1] along p→q with segment a–b.
fn hit(p: P, q: P, a: P, b: P) -> Option<f64> {
    let d = (q.0 - p.0, q.1 - p.1);
    let e = (b.0 - a.0, b.1 - a.1);
    let den = d.0 * e.1 - d.1 * e.0;
    if den.abs() < 1e-12 {
        return None;
    }
    let w = (a.0 - p.0, a.1 - p.1);
    let t = (w.0 * e.1 - w.1 * e.0) / den;
    let u = (w.0 * d.1 - w.1 * d.0) / den;
    ((0.0..=1.0).contains(&t) && (-1e-12..=1.0 + 1e-12).contains(&u)).then_some(t)
}

/// The path Bug2 drives from `start` to `goal`: its points and length, or `None` when the goal
/// is unreachable (the hit point is met again).
pub fn bug2(start: P, goal: P, polygons: &[Vec<P>]) -> Option<(Vec<P>, f64)> {
    let polys: Vec<Vec<P>> = polygons.iter().map(|p| ccw(p)).collect();
    if polys.iter().any(|p| inside(goal, p)) {
        return None;
    }
    let mut at = start;
    let mut points = vec![start];
    let mut length = 0.0;
    for _ in 0..1000 {
        // First hit on the way to the goal, beyond the current point.
        let mut first: Option<(f64, usize, usize)> = None;
        for (pi, poly) in polys.iter().enumerate() {
            for i in 0..poly.len() {
                if let Some(t) = hit(at, goal, poly[i], poly[(i + 1) % poly.len()]) {
                    let step = t * dist(at, goal);
                    // Ignore touching where we stand unless the way ahead enters the polygon.
                    let probe = (
                        at.0 + (goal.0 - at.0) * (t + 1e-6),
                        at.1 + (goal.1 - at.1) * (t + 1e-6),
                    );
                    if step < 1e-9 && !inside(probe, poly) {
                        continue;
                    }
                    if first.is_none_or(|f| t < f.0) {
                        first = Some((t, pi, i));
                    }
                }
            }
        }
        let Some((t, pi, edge)) = first else {
            length += dist(at, goal);
            points.push(goal);
            return Some((points, length));
        };
        let h = (at.0 + (goal.0 - at.0) * t, at.1 + (goal.1 - at.1) * t);
        length += dist(at, h);
        points.push(h);
        // Follow the boundary clockwise: towards vertex `edge`, then backwards.
        let poly = &polys[pi];
        let n = poly.len();
        let d_hit = dist(h, goal);
        let mut cur = h;
        let mut next_vertex = edge;
        let mut walked = 0.0;
        let mut left_at = None;
        for _ in 0..=n {
            let v = poly[next_vertex];
            // Leave where the boundary crosses the M-line closer to the goal than H.
            if let Some(u) = hit(cur, v, start, goal).or_else(|| {
                // The M-line as an infinite line: solve on the segment cur→v.
                let den = cross(start, goal, v) - cross(start, goal, cur);
                (den.abs() > 1e-12)
                    .then(|| -cross(start, goal, cur) / den)
                    .filter(|u| (0.0..=1.0).contains(u))
            }) {
                let x = (cur.0 + (v.0 - cur.0) * u, cur.1 + (v.1 - cur.1) * u);
                let towards = (x.0 + (goal.0 - x.0) * 1e-6, x.1 + (goal.1 - x.1) * 1e-6);
                if dist(x, goal) < d_hit - 1e-9
                    && !inside(towards, poly)
                    && cross(start, goal, x).abs() < 1e-6
                {
                    walked += dist(cur, x);
                    left_at = Some(x);
                    break;
                }
            }
            walked += dist(cur, v);
            points.push(v);
            cur = v;
            next_vertex = (next_vertex + n - 1) % n;
        }
        let x = left_at?;
        length += walked;
        points.push(x);
        at = x;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn case_b1_round_a_square() {
        let square = vec![(4.0, -1.0), (6.0, -1.0), (6.0, 1.0), (4.0, 1.0)];
        let (points, length) =
            bug2((0.0, 0.0), (10.0, 0.0), std::slice::from_ref(&square)).unwrap();
        assert!((length - 12.0).abs() < 1e-9, "{length} via {points:?}");
        // Turned left: over the top.
        assert!(points.iter().any(|p| (p.1 - 1.0).abs() < 1e-12));
        // The same square given clockwise gives the same path.
        let mut cw = square;
        cw.reverse();
        let (_, length) = bug2((0.0, 0.0), (10.0, 0.0), &[cw]).unwrap();
        assert!((length - 12.0).abs() < 1e-9);
    }

    #[test]
    fn free_space_is_a_straight_line_and_an_enclosed_goal_is_unreachable() {
        let (_, length) = bug2((0.0, 0.0), (3.0, 4.0), &[]).unwrap();
        assert!((length - 5.0).abs() < 1e-12);
        let ring = vec![(4.0, -1.0), (6.0, -1.0), (6.0, 1.0), (4.0, 1.0)];
        assert!(bug2((0.0, 0.0), (5.0, 0.0), &[ring]).is_none());
    }
}
