//! Plots drawn with `plotters`: the mission plot of `strata up --plot` (the world, the planned
//! paths, the driven trajectory, the movers' tracks, the replan points and the goals, axes in
//! metres), the hopper plot (body height against time, targets and apexes) and the UMBmark plot of `strata calibrate umbmark --sim` (end points before and after
//! calibration with their centroids, axes in millimetres, as in Borenstein & Feng's figures).
//!
//! Text is drawn with DejaVu Sans, built into the binary (`assets/fonts`, Bitstream Vera
//! licence), so a plot looks the same on a machine without fonts.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use strata_core::grid::OccupancyGrid;

use strata_supervisor::navsup::Track;

const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Registers the built-in font as `sans-serif`, once.
fn font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    anyhow::ensure!(ok, "the built-in font could not be loaded");
    Ok(())
}

/// plotters' errors borrow the backend's; keep only the message.
fn drawing<T, E: std::fmt::Display>(r: Result<T, E>) -> anyhow::Result<T> {
    r.map_err(|e| anyhow::anyhow!("drawing failed: {e}"))
}

/// A metre or second chart.
type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The series' legend, boxed, at `position`.
fn legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
    font_px: u32,
) -> anyhow::Result<()> {
    drawing(
        chart
            .configure_series_labels()
            .position(position)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", font_px))
            .draw(),
    )
}

/// What the mission plot draws besides the navigation track.
pub struct Scene<'a> {
    /// The static obstacles.
    pub world: Option<&'a OccupancyGrid>,
    /// Each mover's sampled track over the mission.
    pub movers: &'a [Vec<(f64, f64)>],
    /// The plot's title.
    pub title: &'a str,
}

const OBSTACLE: RGBColor = RGBColor(90, 90, 90);
const PATH: RGBColor = RGBColor(40, 100, 230);
const DRIVEN: RGBColor = RGBColor(220, 30, 30);
const MOVER: RGBColor = RGBColor(150, 60, 190);
const REPLAN: RGBColor = RGBColor(240, 150, 0);
const GOAL: RGBColor = RGBColor(20, 150, 40);

/// The rectangle to draw, metres: the world's, else everything the track visited.
fn extent(scene: &Scene<'_>, track: &Track) -> Option<((f64, f64), (f64, f64))> {
    if let Some(g) = scene.world {
        let (x0, y0) = (g.origin.x_m, g.origin.y_m);
        let (w, h) = (
            g.width as f64 * g.resolution_m,
            g.height as f64 * g.resolution_m,
        );
        return Some(((x0, y0), (x0 + w, y0 + h)));
    }
    let mut lo = (f64::INFINITY, f64::INFINITY);
    let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for &(x, y) in track.trajectory.iter().chain(track.paths.iter().flatten()) {
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    lo.0.is_finite()
        .then_some(((lo.0 - 0.5, lo.1 - 0.5), (hi.0 + 0.5, hi.1 + 0.5)))
}

/// Writes the mission plot to `out` (PNG).
pub fn mission(out: &Path, scene: &Scene<'_>, track: &Track) -> anyhow::Result<()> {
    font()?;
    let Some((lo, hi)) = extent(scene, track) else {
        anyhow::bail!("nothing to plot: no world and no trajectory");
    };
    let (w_m, h_m) = ((hi.0 - lo.0).max(0.5), (hi.1 - lo.1).max(0.5));
    let width = 1200u32;
    let height = ((f64::from(width - 90) * h_m / w_m) as u32 + 110).clamp(300, 1800);
    let root = BitMapBackend::new(out, (width, height)).into_drawing_area();
    draw_mission(&root, scene, track, lo, hi)?;
    drawing(root.present())
}

fn draw_mission(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    scene: &Scene<'_>,
    track: &Track,
    lo: (f64, f64),
    hi: (f64, f64),
) -> anyhow::Result<()> {
    drawing(root.fill(&WHITE))?;
    let mut chart = drawing(
        ChartBuilder::on(root)
            .caption(scene.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(lo.0..hi.0, lo.1..hi.1),
    )?;
    drawing(
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .light_line_style(RGBColor(235, 235, 235))
            .draw(),
    )?;
    if let Some(g) = scene.world {
        // One rectangle per run of blocked cells in a row.
        let res = g.resolution_m;
        let mut runs = Vec::new();
        for r in 0..g.height {
            let mut c = 0;
            while c < g.width {
                if !g.blocked[r * g.width + c] {
                    c += 1;
                    continue;
                }
                let start = c;
                while c < g.width && g.blocked[r * g.width + c] {
                    c += 1;
                }
                let (x0, y0) = (
                    g.origin.x_m + start as f64 * res,
                    g.origin.y_m + r as f64 * res,
                );
                let x1 = g.origin.x_m + c as f64 * res;
                runs.push(Rectangle::new(
                    [(x0, y0), (x1, y0 + res)],
                    OBSTACLE.filled(),
                ));
            }
        }
        drawing(chart.draw_series(runs))?
            .label("obstacles")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], OBSTACLE.filled()));
    }
    for (i, mover) in scene.movers.iter().enumerate() {
        let series = drawing(chart.draw_series(LineSeries::new(
            mover.iter().copied(),
            MOVER.mix(0.6).stroke_width(1),
        )))?;
        if i == 0 {
            series
                .label("movers' tracks")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], MOVER.stroke_width(2)));
        }
    }
    let n = track.paths.len();
    for (i, path) in track.paths.iter().enumerate() {
        let style = if i + 1 == n {
            PATH.stroke_width(2)
        } else {
            PATH.mix(0.4).stroke_width(2)
        };
        let series = drawing(chart.draw_series(LineSeries::new(path.iter().copied(), style)))?;
        if i + 1 == n {
            series
                .label("planned paths (last solid)")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], PATH.stroke_width(2)));
        }
    }
    if !track.trajectory.is_empty() {
        drawing(chart.draw_series(LineSeries::new(
            track.trajectory.iter().copied(),
            DRIVEN.stroke_width(2),
        )))?
        .label("driven (ground truth)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], DRIVEN.stroke_width(2)));
    }
    if !track.replans.is_empty() {
        drawing(
            chart.draw_series(
                track
                    .replans
                    .iter()
                    .map(|&p| Cross::new(p, 7, REPLAN.stroke_width(3))),
            ),
        )?
        .label("replans")
        .legend(|(x, y)| Cross::new((x + 8, y), 5, REPLAN.stroke_width(2)));
    }
    if !track.goals.is_empty() {
        drawing(
            chart.draw_series(
                track
                    .goals
                    .iter()
                    .map(|&p| Circle::new(p, 7, GOAL.filled())),
            ),
        )?
        .label("goals")
        .legend(|(x, y)| Circle::new((x + 8, y), 5, GOAL.filled()));
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight, 14)
}

/// End errors (x, y) of one direction's runs, metres.
pub type EndPoints<'a> = &'a [(f64, f64)];

/// Writes the UMBmark plot: the end errors of the clockwise and counter-clockwise runs before
/// and after calibration, each set's centre of gravity, axes in millimetres.
pub fn umbmark(
    out: &Path,
    before: (EndPoints<'_>, EndPoints<'_>),
    after: (EndPoints<'_>, EndPoints<'_>),
) -> anyhow::Result<()> {
    font()?;
    let mm = |p: &(f64, f64)| (p.0 * 1e3, p.1 * 1e3);
    let sets = [
        ("CW before", before.0, RGBColor(220, 30, 30), false),
        ("CCW before", before.1, RGBColor(30, 60, 220), false),
        ("CW after", after.0, RGBColor(240, 150, 0), true),
        ("CCW after", after.1, RGBColor(0, 170, 190), true),
    ];
    let extent = sets
        .iter()
        .flat_map(|s| s.1.iter().map(mm))
        .map(|(x, y)| x.abs().max(y.abs()))
        .fold(50.0, f64::max)
        * 1.15;
    let root = BitMapBackend::new(out, (800, 800)).into_drawing_area();
    drawing(root.fill(&WHITE))?;
    let mut chart = drawing(
        ChartBuilder::on(&root)
            .caption("UMBmark: return position errors", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(-extent..extent, -extent..extent),
    )?;
    drawing(
        chart
            .configure_mesh()
            .x_desc("x error (mm)")
            .y_desc("y error (mm)")
            .light_line_style(RGBColor(235, 235, 235))
            .draw(),
    )?;
    drawing(chart.draw_series(LineSeries::new(
        [(-extent, 0.0), (extent, 0.0)],
        BLACK.mix(0.4),
    )))?;
    drawing(chart.draw_series(LineSeries::new(
        [(0.0, -extent), (0.0, extent)],
        BLACK.mix(0.4),
    )))?;
    for (name, points, colour, after) in sets {
        let style = if after {
            colour.filled()
        } else {
            colour.stroke_width(2)
        };
        drawing(chart.draw_series(points.iter().map(|p| Circle::new(mm(p), 5, style))))?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 8, y), 5, style));
        if !points.is_empty() {
            let n = points.len() as f64;
            let (sx, sy) = points
                .iter()
                .fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
            let centroid = mm(&(sx / n, sy / n));
            drawing(chart.draw_series([Cross::new(centroid, 10, colour.stroke_width(3))]))?
                .label(format!("{name}: centre of gravity"))
                .legend(move |(x, y)| Cross::new((x + 8, y), 6, colour.stroke_width(2)));
        }
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft, 13)?;
    drawing(root.present())
}

/// The hopper plot of `strata up deploy/hopper.toml --plot`: body height against time, each
/// apex marked, the target each flight was planned for as a step line.
pub fn hopper(
    out: &Path,
    title: &str,
    trace: &[(f64, f64)],
    hops: &[strata_supervisor::hopper::Hop],
) -> anyhow::Result<()> {
    font()?;
    anyhow::ensure!(trace.len() >= 2, "no height trace to plot");
    let (t0, t1) = (trace[0].0, trace[trace.len() - 1].0);
    let top = trace.iter().map(|p| p.1).fold(0.0, f64::max).max(0.1) * 1.08;
    let root = BitMapBackend::new(out, (1400, 600)).into_drawing_area();
    drawing(root.fill(&WHITE))?;
    let mut chart = drawing(
        ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(t0..t1, 0.0..top),
    )?;
    drawing(
        chart
            .configure_mesh()
            .x_desc("deployment time (s)")
            .y_desc("body height (m)")
            .light_line_style(RGBColor(235, 235, 235))
            .draw(),
    )?;
    drawing(chart.draw_series(LineSeries::new(trace.iter().copied(), PATH.stroke_width(1))))?
        .label("body height")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], PATH.stroke_width(2)));
    // The target in force, hop by hop: from each apex to the next.
    let mut target_line = Vec::new();
    for (k, h) in hops.iter().enumerate() {
        if let Some(t) = h.target_m {
            let end = hops.get(k + 1).map_or(t1, |n| n.t_s);
            let start = if k == 0 { t0 } else { hops[k - 1].t_s };
            target_line.push((start, t));
            target_line.push((end, t));
        }
    }
    if !target_line.is_empty() {
        drawing(chart.draw_series(LineSeries::new(target_line, GOAL.stroke_width(2))))?
            .label("target apex")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], GOAL.stroke_width(2)));
    }
    let (on, off): (Vec<&strata_supervisor::hopper::Hop>, Vec<_>) = hops.iter().partition(|h| {
        h.error_mm
            .is_some_and(|e| e.abs() <= strata_supervisor::hopper::ON_TARGET_M * 1e3)
    });
    drawing(
        chart.draw_series(
            on.iter()
                .map(|h| Circle::new((h.t_s, h.apex_m), 4, GOAL.filled())),
        ),
    )?
    .label("apex within 1 mm of its target")
    .legend(|(x, y)| Circle::new((x + 10, y), 4, GOAL.filled()));
    drawing(
        chart.draw_series(
            off.iter()
                .map(|h| Cross::new((h.t_s, h.apex_m), 6, DRIVEN.stroke_width(2))),
        ),
    )?
    .label("apex off target (or not planned)")
    .legend(|(x, y)| Cross::new((x + 10, y), 5, DRIVEN.stroke_width(2)));
    legend(&mut chart, SeriesLabelPosition::LowerRight, 13)?;
    drawing(root.present())
}

#[cfg(test)]
mod tests {
    use super::*;
    use strata_interfaces::msg::Point2D;

    fn png_size(path: &Path) -> (u32, u32) {
        let img = image::open(path).expect("a PNG");
        (img.width(), img.height())
    }

    #[test]
    fn the_mission_plot_draws_every_layer_into_a_png() {
        let dir = std::env::temp_dir().join(format!("strata-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut blocked = vec![false; 100 * 50];
        blocked[..100].fill(true);
        let world = OccupancyGrid {
            origin: Point2D::default(),
            width: 100,
            height: 50,
            resolution_m: 0.1,
            blocked,
        };
        let track = Track {
            paths: vec![vec![(1.0, 1.0), (5.0, 3.0)], vec![(2.0, 1.5), (8.0, 4.0)]],
            trajectory: vec![(1.0, 1.0), (2.0, 1.5), (8.0, 4.0)],
            goals: vec![(8.0, 4.0)],
            replans: vec![(2.0, 1.5)],
            end_s: 10.0,
        };
        let movers = vec![vec![(3.0, 0.5), (3.0, 4.5)]];
        let scene = Scene {
            world: Some(&world),
            movers: &movers,
            title: "test mission",
        };
        let out = dir.join("mission.png");
        mission(&out, &scene, &track).unwrap();
        let (w, h) = png_size(&out);
        assert_eq!(w, 1200);
        assert!(h > 500 && h < 700, "the aspect of a 10 m × 5 m world: {h}");
        let none = Scene {
            world: None,
            movers: &[],
            title: "",
        };
        assert!(
            mission(&out, &none, &Track::default()).is_err(),
            "nothing to plot"
        );
        let out = dir.join("umbmark.png");
        let cw = [(-0.2, -0.1), (-0.25, -0.12)];
        let ccw = [(0.05, 0.2), (0.06, 0.18)];
        umbmark(&out, (&cw, &ccw), (&[(0.01, 0.0)], &[(-0.01, 0.005)])).unwrap();
        assert_eq!(png_size(&out), (800, 800));
        let out = dir.join("hopper.png");
        let trace: Vec<_> = (0..500)
            .map(|k| (k as f64 * 0.01, 0.6 + 0.2 * (k as f64 * 0.1).sin().abs()))
            .collect();
        let hop = |t_s: f64, apex_m: f64, target: Option<f64>| strata_supervisor::hopper::Hop {
            t_s,
            apex_m,
            target_m: target,
            error_mm: target.map(|t| (apex_m - t) * 1e3),
            ..Default::default()
        };
        let hops = [
            hop(0.5, 0.79, None),
            hop(1.0, 0.8, Some(0.8)),
            hop(1.5, 0.85, Some(0.9)),
        ];
        hopper(&out, "hop", &trace, &hops).unwrap();
        assert_eq!(png_size(&out), (1400, 600));
        assert!(hopper(&out, "hop", &[], &hops).is_err(), "nothing to plot");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
