//! Pictures of a sweep over two axes (PNG bytes): the basin map (each run colored by the
//! equilibrium it reached) or a heat map of one metric with a color bar.

use std::collections::BTreeMap;

use plotters::prelude::*;
use plotters::style::FontStyle;

use super::exec::{Plan, RunRecord};
use super::table::{METRICS, kind_name};

const WIDTH: u32 = 900;
const HEIGHT: u32 = 720;
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Make the embedded font plotters' `sans-serif` (once per process). plotters draws text with
/// registered fonts only (no system fonts: the container has none), for any caller in the
/// process: criterion's plots in the benches too.
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Colors of the equilibria by index (the stable ones come first in the analysis' order).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
const NONE: RGBColor = RGBColor(190, 190, 190);

fn axis(plan: &Plan, name: Option<&str>, default: usize) -> Result<usize, String> {
    match name {
        None if plan.axis_names.len() > default => Ok(default),
        None => Err("the picture needs two axes: this sweep has one".into()),
        Some(n) => plan.axis_names.iter().position(|a| a == n).ok_or_else(|| {
            format!(
                "`{n}` is not an axis of this sweep (its axes: {})",
                plan.axis_names.join(", ")
            )
        }),
    }
}

/// The typical spacing of sorted distinct values (their median gap), for cell sizes.
fn spacing(values: &[f64]) -> f64 {
    let mut gaps: Vec<f64> = values.windows(2).map(|w| w[1] - w[0]).collect();
    if gaps.is_empty() {
        return 1.0;
    }
    gaps.sort_by(f64::total_cmp);
    gaps[gaps.len() / 2]
}

/// Why there is no picture.
#[derive(Debug, Clone, PartialEq)]
pub enum PictureError {
    /// Not an axis or a metric of the sweep (the caller's mistake).
    Invalid(String),
    /// Drawing or encoding failed.
    Drawing(String),
}

/// The picture of `rows` over axes `x`, `y` (names; default the first two) colored by
/// `metric` (`equilibrium` or a metric column).
pub fn png(
    plan: &Plan,
    rows: &[RunRecord],
    x: Option<&str>,
    y: Option<&str>,
    metric: &str,
) -> Result<Vec<u8>, PictureError> {
    let (ix, iy) = (
        axis(plan, x, 0).map_err(PictureError::Invalid)?,
        axis(plan, y, 1).map_err(PictureError::Invalid)?,
    );
    if ix == iy {
        return Err(PictureError::Invalid(
            "x and y must be different axes".into(),
        ));
    }
    let value_of: Option<fn(&super::Metrics) -> Option<f64>> = if metric == "equilibrium" {
        None
    } else {
        Some(
            METRICS
                .iter()
                .find(|(n, _)| *n == metric)
                .map(|(_, f)| *f)
                .ok_or_else(|| {
                    format!(
                        "`{metric}` is not a metric (equilibrium, {})",
                        METRICS
                            .iter()
                            .map(|(n, _)| *n)
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })
                .map_err(PictureError::Invalid)?,
        )
    };
    register_font();
    let pts: Vec<(f64, f64, &RunRecord)> = rows
        .iter()
        .filter(|r| r.axes[ix].is_finite() && r.axes[iy].is_finite())
        .map(|r| (r.axes[ix], r.axes[iy], r))
        .collect();
    let distinct = |k: usize| {
        let mut v: Vec<f64> = pts.iter().map(|p| if k == 0 { p.0 } else { p.1 }).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (xs, ys) = (distinct(0), distinct(1));
    let grid = !pts.is_empty() && (xs.len() * ys.len()) as f64 <= 2.0 * pts.len() as f64;
    let (dx, dy) = (spacing(&xs), spacing(&ys));
    let lim = |v: &[f64], d: f64| match (v.first(), v.last()) {
        (Some(a), Some(b)) if grid => (a - d / 2.0, b + d / 2.0),
        (Some(a), Some(b)) if b > a => (*a, *b),
        (Some(a), _) => (a - 0.5, a + 0.5),
        _ => (0.0, 1.0),
    };
    let (x0, x1) = lim(&xs, dx);
    let (y0, y1) = lim(&ys, dy);
    let values: Vec<Option<f64>> = pts
        .iter()
        .map(|p| {
            value_of
                .and_then(|f| f(&p.2.metrics))
                .filter(|v| v.is_finite())
        })
        .collect();
    let (vmin, vmax) = values
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let color = |k: usize| -> RGBColor {
        match value_of {
            None => match pts[k].2.equilibrium {
                Some(e) => PALETTE[e.index.rem_euclid(PALETTE.len() as i32) as usize],
                None => NONE,
            },
            Some(_) => match values[k] {
                Some(v) => {
                    let s = if vmax > vmin {
                        (v - vmin) / (vmax - vmin)
                    } else {
                        0.5
                    };
                    ViridisRGB::get_color(s)
                }
                None => NONE,
            },
        }
    };

    draw(
        plan,
        ix,
        iy,
        metric,
        value_of.is_none(),
        &pts,
        (vmin, vmax),
        color,
        (x0, x1),
        (y0, y1),
        grid,
        (dx, dy),
    )
    .map_err(PictureError::Drawing)
}

#[allow(clippy::too_many_arguments)]
fn draw(
    plan: &Plan,
    ix: usize,
    iy: usize,
    metric: &str,
    basin: bool,
    pts: &[(f64, f64, &RunRecord)],
    (vmin, vmax): (f64, f64),
    color: impl Fn(usize) -> RGBColor,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    grid: bool,
    (dx, dy): (f64, f64),
) -> Result<Vec<u8>, String> {
    let mut buf = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (WIDTH, HEIGHT)).into_drawing_area();
        let e = |e: DrawingAreaErrorKind<_>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (plot, side) = root.split_horizontally(WIDTH - 190);
        let title = match basin {
            true => "basin map: the equilibrium each run converged to".to_string(),
            false => format!("{metric} over {} runs", pts.len()),
        };
        let mut chart = ChartBuilder::on(&plot)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(plan.axis_names[ix].as_str())
            .y_desc(plan.axis_names[iy].as_str())
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(e)?;
        if grid {
            chart
                .draw_series(pts.iter().enumerate().map(|(k, p)| {
                    Rectangle::new(
                        [
                            (p.0 - dx / 2.0, p.1 - dy / 2.0),
                            (p.0 + dx / 2.0, p.1 + dy / 2.0),
                        ],
                        color(k).filled(),
                    )
                }))
                .map_err(e)?;
        } else {
            chart
                .draw_series(
                    pts.iter()
                        .enumerate()
                        .map(|(k, p)| Circle::new((p.0, p.1), 3, color(k).filled())),
                )
                .map_err(e)?;
        }
        let text = ("sans-serif", 14).into_font();
        match basin {
            true => {
                let mut counts: BTreeMap<Option<i32>, (String, usize)> = BTreeMap::new();
                for p in pts {
                    let key = p.2.equilibrium.map(|e| e.index);
                    let label = match p.2.equilibrium {
                        Some(e) => format!("{} {}", e.index, kind_name(e.kind)),
                        None => "none reached".to_string(),
                    };
                    counts.entry(key).or_insert((label, 0)).1 += 1;
                }
                side.draw(&Text::new("equilibrium", (10, 40), text.clone()))
                    .map_err(e)?;
                for (k, (key, (label, n))) in counts.iter().enumerate() {
                    let yk = 70 + 26 * k as i32;
                    let c = match key {
                        Some(i) => PALETTE[i.rem_euclid(PALETTE.len() as i32) as usize],
                        None => NONE,
                    };
                    side.draw(&Rectangle::new([(10, yk), (28, yk + 18)], c.filled()))
                        .map_err(e)?;
                    side.draw(&Text::new(
                        format!("{label} ({n})"),
                        (36, yk + 2),
                        text.clone(),
                    ))
                    .map_err(e)?;
                }
            }
            false => {
                side.draw(&Text::new(metric.to_string(), (10, 40), text.clone()))
                    .map_err(e)?;
                let (top, bottom) = (70, HEIGHT as i32 - 90);
                for yk in top..bottom {
                    let s = (bottom - yk) as f64 / (bottom - top) as f64;
                    side.draw(&Rectangle::new(
                        [(10, yk), (40, yk + 1)],
                        ViridisRGB::get_color(s).filled(),
                    ))
                    .map_err(e)?;
                }
                if vmin.is_finite() {
                    for (s, v) in [(1.0, vmax), (0.5, 0.5 * (vmin + vmax)), (0.0, vmin)] {
                        let yk = bottom - (s * (bottom - top) as f64) as i32;
                        side.draw(&Text::new(format!("{v:.4}"), (48, yk - 7), text.clone()))
                            .map_err(e)?;
                    }
                }
                side.draw(&Rectangle::new(
                    [(10, bottom + 20), (28, bottom + 38)],
                    NONE.filled(),
                ))
                .map_err(e)?;
                side.draw(&Text::new("no value", (36, bottom + 22), text.clone()))
                    .map_err(e)?;
            }
        }
        root.present().map_err(e)?;
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, WIDTH, HEIGHT);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| e.to_string())?;
        w.write_image_data(&buf).map_err(|e| e.to_string())?;
    }
    Ok(out)
}
