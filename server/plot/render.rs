//! Draws a figure ([`super::figures`]) as SVG with plotters: one panel under the other, a
//! legend with the part names in each, the title on top.

use super::figures::Panel;
use plotters::prelude::*;

/// Width of a figure, pixels.
const WIDTH: u32 = 960;
/// Height of one time panel, pixels.
const PANEL_HEIGHT: u32 = 320;
/// Height of a plane (equal-axes) panel.
const PLANE_HEIGHT: u32 = 820;
/// Margin around each chart, pixels.
const MARGIN: u32 = 12;
/// Room for the x axis labels.
const X_LABELS: u32 = 40;
/// Room for the y axis labels.
const Y_LABELS: u32 = 70;
/// Room for the title.
const TITLE_HEIGHT: u32 = 50;

/// Line colours: the paper's red and blue first.
const COLOURS: [RGBColor; 8] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(80, 80, 80),
];

/// Why drawing failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw the figure: {0}")]
pub(crate) struct RenderError(String);

fn err<E: std::fmt::Debug>(e: E) -> RenderError {
    RenderError(format!("{e:?}"))
}

/// The range of `values`, padded by 5 % (widened when flat).
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 1e-9 {
        span * 0.05
    } else {
        (lo.abs() * 0.05).max(1e-3)
    };
    (lo - pad, hi + pad)
}

/// The SVG of `panels` under `title`.
pub(crate) fn svg(title: &str, panels: &[Panel]) -> Result<String, RenderError> {
    let heights: Vec<u32> = panels
        .iter()
        .map(|p| if p.equal { PLANE_HEIGHT } else { PANEL_HEIGHT })
        .collect();
    let height = TITLE_HEIGHT + heights.iter().sum::<u32>();
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled(title, ("sans-serif", 20).into_font())
            .map_err(err)?;
        let mut rest = root;
        for (panel, h) in panels.iter().zip(&heights) {
            let (area, below) = rest.split_vertically(*h);
            draw_panel(&area, panel)?;
            rest = below;
        }
        rest.present().map_err(err)?;
    }
    Ok(out)
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
) -> Result<(), RenderError>
where
    DB::ErrorType: 'static,
{
    let points = || panel.lines.iter().flat_map(|l| l.segments.iter().flatten());
    let (mut x0, mut x1) = range(points().map(|p| p.0));
    let (mut y0, mut y1) = range(points().map(|p| p.1));
    if panel.equal {
        // Same metres per pixel on both axes: the axis that needs more sets both.
        let (w, h) = area.dim_in_pixel();
        let px = f64::from(w.saturating_sub(2 * MARGIN + Y_LABELS).max(1));
        let py = f64::from(h.saturating_sub(2 * MARGIN + X_LABELS).max(1));
        let per_px = ((x1 - x0) / px).max((y1 - y0) / py);
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let (hx, hy) = (per_px * px / 2.0, per_px * py / 2.0);
        (x0, x1, y0, y1) = (cx - hx, cx + hx, cy - hy, cy + hy);
    }
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for l in &panel.lines {
        let colour = COLOURS[l.colour % COLOURS.len()];
        let style = colour.stroke_width(2);
        for (i, seg) in l.segments.iter().enumerate() {
            let drawn = if l.dashed {
                chart
                    .draw_series(DashedLineSeries::new(seg.iter().copied(), 8, 5, style))
                    .map_err(err)?
            } else {
                chart
                    .draw_series(LineSeries::new(seg.iter().copied(), style))
                    .map_err(err)?
            };
            if i == 0 {
                drawn.label(l.name.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            }
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .draw()
        .map_err(err)?;
    Ok(())
}
