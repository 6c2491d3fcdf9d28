//! `strata up --plot`: the world, the planned paths and the driven trajectory as a PNG.

use std::path::Path;

use image::{Rgb, RgbImage};
use strata_core::grid::OccupancyGrid;

use crate::navsup::Track;

/// Map-frame drawing on an image, y up.
struct Canvas {
    img: RgbImage,
    x0: f64,
    y0: f64,
    px_per_m: f64,
}

impl Canvas {
    fn new(lo: (f64, f64), hi: (f64, f64)) -> Self {
        let (w_m, h_m) = ((hi.0 - lo.0).max(0.5), (hi.1 - lo.1).max(0.5));
        let px_per_m = (1600.0 / w_m.max(h_m)).min(100.0);
        let (w, h) = (
            (w_m * px_per_m).ceil() as u32 + 1,
            (h_m * px_per_m).ceil() as u32 + 1,
        );
        Self {
            img: RgbImage::from_pixel(w, h, Rgb([255, 255, 255])),
            x0: lo.0,
            y0: lo.1,
            px_per_m,
        }
    }

    fn px(&self, p: (f64, f64)) -> (i64, i64) {
        (
            ((p.0 - self.x0) * self.px_per_m).round() as i64,
            self.img.height() as i64 - 1 - ((p.1 - self.y0) * self.px_per_m).round() as i64,
        )
    }

    fn put(&mut self, (x, y): (i64, i64), c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            self.img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    }

    fn dot(&mut self, p: (f64, f64), r_px: i64, c: [u8; 3]) {
        let (x, y) = self.px(p);
        for dy in -r_px..=r_px {
            for dx in -r_px..=r_px {
                if dx * dx + dy * dy <= r_px * r_px {
                    self.put((x + dx, y + dy), c);
                }
            }
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), width_px: i64, c: [u8; 3]) {
        let (pa, pb) = (self.px(a), self.px(b));
        let n = (pa.0 - pb.0).abs().max((pa.1 - pb.1).abs()).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let p = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            self.dot(p, width_px / 2, c);
        }
    }
}

/// Writes the plot to `out`: obstacles in dark grey, each planned path in blue (older ones
/// lighter), the driven trajectory in red, goals as green dots.
pub fn write(out: &Path, world: Option<&OccupancyGrid>, track: &Track) -> anyhow::Result<()> {
    let mut lo = (f64::INFINITY, f64::INFINITY);
    let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    let mut grow = |p: (f64, f64)| {
        lo = (lo.0.min(p.0), lo.1.min(p.1));
        hi = (hi.0.max(p.0), hi.1.max(p.1));
    };
    if let Some(g) = world {
        grow((g.origin.x_m, g.origin.y_m));
        grow((
            g.origin.x_m + g.width as f64 * g.resolution_m,
            g.origin.y_m + g.height as f64 * g.resolution_m,
        ));
    } else {
        track
            .trajectory
            .iter()
            .chain(track.paths.iter().flatten())
            .for_each(|&p| grow(p));
        lo = (lo.0 - 0.5, lo.1 - 0.5);
        hi = (hi.0 + 0.5, hi.1 + 0.5);
    }
    if !lo.0.is_finite() {
        anyhow::bail!("nothing to plot: no world and no trajectory");
    }
    let mut c = Canvas::new(lo, hi);
    if let Some(g) = world {
        for r in 0..g.height {
            for col in 0..g.width {
                if g.blocked[r * g.width + col] {
                    let (x, y) = g.centre((col, r));
                    let half = g.resolution_m / 2.0;
                    let (a, b) = (c.px((x - half, y + half)), c.px((x + half, y - half)));
                    for py in a.1..=b.1 {
                        for px in a.0..=b.0 {
                            c.put((px, py), [70, 70, 70]);
                        }
                    }
                }
            }
        }
    }
    let n = track.paths.len();
    for (i, path) in track.paths.iter().enumerate() {
        let fade = if i + 1 == n { 0 } else { 120 };
        for s in path.windows(2) {
            c.line(s[0], s[1], 3, [fade, fade + 80, 255]);
        }
    }
    for s in track.trajectory.windows(2) {
        c.line(s[0], s[1], 3, [220, 30, 30]);
    }
    for &g in &track.goals {
        c.dot(g, 6, [20, 160, 40]);
    }
    c.img
        .save(out)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", out.display()))
}
