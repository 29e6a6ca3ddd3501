//! Figures: grids of x–y panels written as SVG and PNG, for `amorph ensemble gather`
//! (amorph-ensemble) and the `cargo xtask` studies.
//!
//! The caller builds [`Panel`]s of [`Series`] (measured profiles as points with error bars,
//! theory curves as lines) and [`plot_panels`] lays them out on a grid and writes
//! `<stem>.svg` and `<stem>.png`.
//!
//! Style conventions (so the caller only passes data):
//! - `points[k]` gets colour and marker k of a fixed cycle: blue filled circles, green filled
//!   squares (the paper's inflation dots and deflation squares), then orange triangles, purple
//!   circles, … Error bars (±err) are drawn in the series colour with small caps.
//! - `lines[0]` is solid red (the paper's fitted solution); `lines[k ≥ 1]` are dashed, in black,
//!   magenta, teal, … (e.g. Eq. 2, the elastic solution). A line is drawn through its points in
//!   the order given.
//! - Non-finite values are skipped (a NaN y leaves a gap in a line); a series with an empty
//!   label gets no legend entry. The legend goes into the corner with the fewest data points.
//! - A thin grey y = 0 line is drawn when 0 lies inside the y range (d_θ changes sign).
//!
//! Text is rendered with DejaVu Sans, embedded from `data/fonts/DejaVuSans.ttf` through
//! plotters' pure-Rust `ab_glyph` feature: no fontconfig, freetype or system font is needed
//! (the font's licence is `data/fonts/LICENSE-DejaVu.txt`). It covers Greek, so labels such as
//! "d_θ" or "κo" render as written.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

/// What went wrong drawing or writing a figure (the message names the file or series).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PlotError(pub String);

/// `Err(PlotError(format!(...)))` unless `cond`.
macro_rules! ensure {
    ($cond:expr, $($fmt:tt)+) => {
        if !$cond {
            return Err(PlotError(format!($($fmt)+)));
        }
    };
}

/// One data set of a panel: points (optionally with symmetric error bars) or a line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Legend entry; empty for none.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates, same length as `x`.
    pub y: Vec<f64>,
    /// Half-lengths of the error bars (e.g. standard errors), same length as `x`; ignored for
    /// lines.
    pub err: Option<Vec<f64>>,
}

impl Series {
    /// A series without error bars.
    pub fn new(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            err: None,
        }
    }

    /// A series of points with error bars ±`err`.
    pub fn with_err(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>, err: Vec<f64>) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            err: Some(err),
        }
    }

    fn check(&self, what: &str) -> Result<(), PlotError> {
        ensure!(
            self.x.len() == self.y.len(),
            "{what} {:?}: x has {} values, y has {}",
            self.label,
            self.x.len(),
            self.y.len()
        );
        if let Some(e) = &self.err {
            ensure!(
                e.len() == self.x.len(),
                "{what} {:?}: x has {} values, err has {}",
                self.label,
                self.x.len(),
                e.len()
            );
        }
        Ok(())
    }
}

/// One panel: a title, axis labels, point series and line series.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Panel {
    /// Caption above the panel, e.g. "(a) ε = 0.15".
    pub title: String,
    /// Label of the x axis, e.g. "r".
    pub x_label: String,
    /// Label of the y axis, e.g. "d_r".
    pub y_label: String,
    /// Measured data, drawn as markers with optional error bars.
    pub points: Vec<Series>,
    /// Curves: `lines[0]` solid, the others dashed.
    pub lines: Vec<Series>,
}

/// Size of one panel in pixels (PNG) or user units (SVG).
const PANEL_W: u32 = 640;
const PANEL_H: u32 = 480;
/// The family name under which the embedded font is registered.
const FONT: &str = "sans-serif";

const POINT_COLOURS: [RGBColor; 6] = [
    RGBColor(31, 90, 200),  // blue
    RGBColor(20, 150, 50),  // green
    RGBColor(230, 120, 0),  // orange
    RGBColor(130, 60, 170), // purple
    RGBColor(120, 80, 40),  // brown
    RGBColor(0, 160, 170),  // cyan
];
const LINE_COLOURS: [RGBColor; 6] = [
    RGBColor(215, 25, 28),   // red
    RGBColor(0, 0, 0),       // black
    RGBColor(200, 0, 160),   // magenta
    RGBColor(0, 128, 128),   // teal
    RGBColor(110, 110, 110), // grey
    RGBColor(160, 120, 0),   // olive
];

/// Registers the embedded DejaVu Sans once per process under the generic families plotters
/// asks for.
fn ensure_font() -> Result<(), PlotError> {
    static FONT_BYTES: &[u8] = include_bytes!("../../../data/fonts/DejaVuSans.ttf");
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            for family in [FONT, "serif", "monospace"] {
                for style in [
                    FontStyle::Normal,
                    FontStyle::Bold,
                    FontStyle::Italic,
                    FontStyle::Oblique,
                ] {
                    plotters::style::register_font(family, style, FONT_BYTES)
                        .map_err(|_| "data/fonts/DejaVuSans.ttf is not a valid font".to_string())?;
                }
            }
            Ok(())
        })
        .clone()
        .map_err(PlotError)
}

/// `stem` with `.ext` appended (not substituted: "fig_eps0.05" keeps its dot).
fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    let mut s: OsString = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// Draws `panels` on a grid of `cols` columns (rows as needed, filled row by row) and writes
/// `<path_stem>.svg` and `<path_stem>.png`, creating the parent directory if needed.
pub fn plot_panels(path_stem: &Path, panels: &[Panel], cols: usize) -> Result<(), PlotError> {
    ensure!(cols > 0, "plot_panels: cols must be at least 1");
    ensure!(!panels.is_empty(), "plot_panels: no panels to draw");
    for p in panels {
        for s in &p.points {
            s.check("point series")?;
        }
        for s in &p.lines {
            s.check("line series")?;
        }
    }
    ensure_font()?;
    if let Some(dir) = path_stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| PlotError(format!("creating {}: {e}", dir.display())))?;
    }
    let cols = cols.min(panels.len());
    let rows = panels.len().div_ceil(cols);
    let size = (PANEL_W * cols as u32, PANEL_H * rows as u32);

    let svg = with_ext(path_stem, "svg");
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_grid(&root, panels, rows, cols)
            .map_err(|e| PlotError(format!("drawing {}: {e}", svg.display())))?;
        root.present()
            .map_err(|e| PlotError(format!("writing {}: {e}", svg.display())))?;
    }
    let png = with_ext(path_stem, "png");
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw_grid(&root, panels, rows, cols)
            .map_err(|e| PlotError(format!("drawing {}: {e}", png.display())))?;
        root.present()
            .map_err(|e| PlotError(format!("writing {}: {e}", png.display())))?;
    }
    Ok(())
}

fn draw_grid<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel],
    rows: usize,
    cols: usize,
) -> Result<(), PlotError> {
    root.fill(&WHITE).map_err(|e| PlotError(e.to_string()))?;
    let areas = root.split_evenly((rows, cols));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        draw_panel(area, panel).map_err(|e| PlotError(format!("panel {:?}: {e}", panel.title)))?;
    }
    Ok(())
}

/// Finite (x, y) pairs of a series, with the error half-length (0 when absent or non-finite).
fn finite_points(s: &Series) -> impl Iterator<Item = (f64, f64, f64)> + '_ {
    s.x.iter()
        .zip(&s.y)
        .enumerate()
        .filter(|(_, (x, y))| x.is_finite() && y.is_finite())
        .map(move |(i, (&x, &y))| {
            let e = s.err.as_ref().map_or(0.0, |e| e[i]);
            (x, y, if e.is_finite() { e.abs() } else { 0.0 })
        })
}

/// A padded range containing all values; a unit range around a single value.
fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-300_f64.max(1e-12 * lo.abs().max(hi.abs())) {
        let h = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return (lo - h, hi + h);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

fn data_ranges(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (s, bars) in panel
        .points
        .iter()
        .map(|s| (s, true))
        .chain(panel.lines.iter().map(|s| (s, false)))
    {
        for (x, y, e) in finite_points(s) {
            let e = if bars { e } else { 0.0 };
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y - e);
            y1 = y1.max(y + e);
        }
    }
    (padded(x0, x1), padded(y0, y1))
}

/// The corner whose 40 % × 40 % box holds the fewest data points (ties: upper right first).
fn legend_corner(panel: &Panel, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> SeriesLabelPosition {
    let mut counts = [0usize; 4]; // UR, UL, LR, LL
    for s in panel.points.iter().chain(&panel.lines) {
        for (x, y, _) in finite_points(s) {
            let u = (x - x0) / (x1 - x0);
            let v = (y - y0) / (y1 - y0);
            if v > 0.6 && u > 0.6 {
                counts[0] += 1;
            }
            if v > 0.6 && u < 0.4 {
                counts[1] += 1;
            }
            if v < 0.4 && u > 0.6 {
                counts[2] += 1;
            }
            if v < 0.4 && u < 0.4 {
                counts[3] += 1;
            }
        }
    }
    let best = (0..4).min_by_key(|&i| counts[i]).unwrap_or(0);
    [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ][best]
        .clone()
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError(e.to_string());
    let ((x0, x1), (y0, y1)) = data_ranges(panel);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .x_labels(7)
        .y_labels(7)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210))
        .draw()
        .map_err(err)?;

    if y0 < 0.0 && y1 > 0.0 {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x0, 0.0), (x1, 0.0)],
                RGBColor(150, 150, 150),
            )))
            .map_err(err)?;
    }

    let mut any_label = false;
    for (k, s) in panel.lines.iter().enumerate() {
        let colour = LINE_COLOURS[k % LINE_COLOURS.len()];
        let style = colour.stroke_width(2);
        // A non-finite value breaks the line into segments.
        let mut segments: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for (x, y) in s.x.iter().copied().zip(s.y.iter().copied()) {
            if x.is_finite() && y.is_finite() {
                segments.last_mut().expect("never empty").push((x, y));
            } else if !segments.last().expect("never empty").is_empty() {
                segments.push(Vec::new());
            }
        }
        let mut first = true;
        for seg in segments.into_iter().filter(|seg| !seg.is_empty()) {
            let anno = if k == 0 {
                chart
                    .draw_series(LineSeries::new(seg, style))
                    .map_err(err)?
            } else {
                chart
                    .draw_series(DashedLineSeries::new(seg, 8, 5, style))
                    .map_err(err)?
            };
            if first && !s.label.is_empty() {
                any_label = true;
                let anno = anno.label(s.label.as_str());
                if k == 0 {
                    anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
                } else {
                    anno.legend(move |(x, y)| {
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(0, 0), (8, 0)], style)
                            + PathElement::new(vec![(13, 0), (21, 0)], style)
                    });
                }
            }
            first = false;
        }
    }

    for (k, s) in panel.points.iter().enumerate() {
        let colour = POINT_COLOURS[k % POINT_COLOURS.len()];
        let pts: Vec<(f64, f64, f64)> = finite_points(s).collect();
        if s.err.is_some() {
            let bar = colour.stroke_width(1);
            let with_bar = || pts.iter().filter(|p| p.2 > 0.0);
            chart
                .draw_series(
                    with_bar()
                        .map(|&(x, y, e)| PathElement::new(vec![(x, y - e), (x, y + e)], bar)),
                )
                .map_err(err)?;
            chart
                .draw_series(with_bar().flat_map(|&(x, y, e)| {
                    [y - e, y + e].map(|yc| {
                        EmptyElement::at((x, yc)) + PathElement::new(vec![(-3, 0), (3, 0)], bar)
                    })
                }))
                .map_err(err)?;
        }
        let fill = colour.filled();
        let ring = colour.stroke_width(2);
        let shape = k % 4;
        let it = pts.iter().map(|&(x, y, _)| (x, y));
        let anno = match shape {
            0 => chart.draw_series(it.map(|c| Circle::new(c, 4, fill))),
            1 => chart.draw_series(
                it.map(|c| EmptyElement::at(c) + Rectangle::new([(-3, -3), (3, 3)], fill)),
            ),
            2 => chart.draw_series(it.map(|c| TriangleMarker::new(c, 5, fill))),
            _ => chart.draw_series(it.map(|c| Circle::new(c, 4, ring))),
        }
        .map_err(err)?;
        if !s.label.is_empty() {
            any_label = true;
            let anno = anno.label(s.label.as_str());
            match shape {
                0 => anno.legend(move |(x, y)| Circle::new((x + 10, y), 4, fill)),
                1 => anno
                    .legend(move |(x, y)| Rectangle::new([(x + 6, y - 4), (x + 14, y + 4)], fill)),
                2 => anno.legend(move |(x, y)| TriangleMarker::new((x + 10, y), 5, fill)),
                _ => anno.legend(move |(x, y)| Circle::new((x + 10, y), 4, ring)),
            };
        }
    }

    if any_label {
        chart
            .configure_series_labels()
            .position(legend_corner(panel, (x0, x1), (y0, y1)))
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(120, 120, 120))
            .margin(10)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_stem(name: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        std::env::temp_dir()
            .join(format!("amorph-plot-{}-{nanos}", std::process::id()))
            .join(name)
    }

    /// A profile panel as the cycle figures build it: inflation and deflation points with
    /// error bars, a fitted curve and the dashed elastic solution.
    fn profile_panel() -> Panel {
        let (r_in, r_out, d0) = (0.65_f64, 40.0_f64, 0.0975_f64);
        let eq2 =
            |r: f64| d0 * r_in * (r * r - r_out * r_out) / (r * (r_in * r_in - r_out * r_out));
        let rs: Vec<f64> = (0..20).map(|i| r_in + 1.0 + 1.9 * i as f64).collect();
        let fine: Vec<f64> = (0..200)
            .map(|i| r_in + (r_out - r_in) * i as f64 / 199.0)
            .collect();
        Panel {
            title: "(a) ε = 0.15, d_r(r)".into(),
            x_label: "r".into(),
            y_label: "d_r".into(),
            points: vec![
                Series::with_err(
                    "inflation d1",
                    rs.clone(),
                    rs.iter()
                        .map(|&r| eq2(r) * (-(r / 15.0)).exp().cos())
                        .collect(),
                    vec![0.002; rs.len()],
                ),
                Series::with_err(
                    "−deflation −d2",
                    rs.clone(),
                    rs.iter()
                        .map(|&r| 0.95 * eq2(r) * (-(r / 15.0)).exp().cos())
                        .collect(),
                    vec![0.003; rs.len()],
                ),
            ],
            lines: vec![
                Series::new(
                    "screened fit",
                    fine.clone(),
                    fine.iter()
                        .map(|&r| eq2(r) * (-(r / 15.0)).exp().cos())
                        .collect(),
                ),
                Series::new(
                    "Eq. 2 (elastic)",
                    fine.clone(),
                    fine.iter().map(|&r| eq2(r)).collect(),
                ),
            ],
        }
    }

    #[test]
    fn writes_svg_and_png_grid() {
        let stem = temp_stem("profiles_eps0.15");
        let mut b = profile_panel();
        b.title = "(b) ε = 0.15, d_θ(r)".into();
        b.y_label = "d_θ".into();
        for s in b.points.iter_mut().chain(b.lines.iter_mut()) {
            for (y, x) in s.y.iter_mut().zip(&s.x) {
                *y = 0.02 * (x / 6.0).sin();
            }
        }
        b.lines[1].y[100] = f64::NAN; // a gap, not an error
        let fig5 = Panel {
            title: "dissipation".into(),
            x_label: "⟨κo⟩".into(),
            y_label: "⟨ΔE/I⟩".into(),
            points: vec![Series::with_err(
                "simulation",
                vec![0.0, 0.1, 0.12, 0.14],
                vec![0.0, 0.011, 0.015, 0.02],
                vec![0.0, 0.002, 0.002, 0.003],
            )],
            lines: vec![Series::new(
                "κo²",
                (0..50).map(|i| i as f64 * 0.003).collect(),
                (0..50).map(|i| (i as f64 * 0.003).powi(2)).collect(),
            )],
        };
        plot_panels(&stem, &[profile_panel(), b, fig5], 2).expect("plot");

        let svg = with_ext(&stem, "svg");
        let png = with_ext(&stem, "png");
        let svg_text = std::fs::read_to_string(&svg).expect("svg exists");
        assert!(svg_text.contains("<svg"), "not an SVG");
        assert!(
            svg_text.contains("Eq. 2 (elastic)"),
            "legend text missing from the SVG"
        );
        assert!(svg_text.contains("d_θ"), "axis label missing from the SVG");
        let png_bytes = std::fs::read(&png).expect("png exists");
        assert!(
            png_bytes.len() > 1000,
            "PNG suspiciously small: {} bytes",
            png_bytes.len()
        );
        assert_eq!(&png_bytes[..8], b"\x89PNG\r\n\x1a\n", "no PNG signature");
        if std::env::var_os("AMORPH_KEEP_PLOTS").is_none() {
            let _ = std::fs::remove_dir_all(stem.parent().expect("has a parent"));
        } else {
            eprintln!("kept {} and {}", svg.display(), png.display());
        }
    }

    #[test]
    fn extension_is_appended_not_substituted() {
        assert_eq!(
            with_ext(Path::new("out/fig_eps0.05"), "png"),
            PathBuf::from("out/fig_eps0.05.png")
        );
    }

    #[test]
    fn rejects_bad_input() {
        let stem = temp_stem("bad");
        assert!(plot_panels(&stem, &[], 2).is_err());
        assert!(plot_panels(&stem, &[profile_panel()], 0).is_err());
        let mut p = profile_panel();
        p.points[0].y.pop();
        let e = plot_panels(&stem, &[p], 1).unwrap_err();
        assert!(e.to_string().contains("inflation d1"), "{e}");
        let mut p = profile_panel();
        p.points[1].err.as_mut().expect("has err").pop();
        assert!(plot_panels(&stem, &[p], 1).is_err());
    }

    #[test]
    fn degenerate_ranges_are_padded() {
        assert_eq!(padded(f64::INFINITY, f64::NEG_INFINITY), (0.0, 1.0));
        assert_eq!(padded(0.0, 0.0), (-1.0, 1.0));
        let (a, b) = padded(2.0, 2.0);
        assert!(a < 2.0 && b > 2.0);
        let stem = temp_stem("empty");
        let empty = Panel {
            title: "empty".into(),
            ..Panel::default()
        };
        plot_panels(&stem, &[empty], 1).expect("an empty panel still draws");
        let _ = std::fs::remove_dir_all(stem.parent().expect("has a parent"));
    }
}
