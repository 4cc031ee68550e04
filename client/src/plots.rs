//! Figures as PNG and SVG (plotters): line charts, heat maps and pole maps,
//! with an embedded DejaVu Sans font so that figures render the same on any
//! machine.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::failure::Failure;

/// A colour-blind-friendly palette (Tableau 10), one colour per series.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Colour.
    pub color: RGBColor,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A series from x and y columns.
    pub fn new(name: impl Into<String>, color: RGBColor, x: impl IntoIterator<Item = f64>, y: impl IntoIterator<Item = f64>) -> Self {
        Self { name: name.into(), color, points: x.into_iter().zip(y).collect() }
    }
}

/// A chart: title, axis labels (with units) and series.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Title.
    pub title: String,
    /// x-axis label, with unit.
    pub x_label: String,
    /// y-axis label, with unit.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
}

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // the bytes are a valid TTF shipped by the dejavu crate
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

const SIZE: (u32, u32) = (1200, 700);

/// Which files a figure is written as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formats {
    /// `<stem>.png` and `<stem>.svg`.
    PngAndSvg,
    /// `<stem>.png` only (the committed figures of docs/).
    Png,
}

/// Something that draws itself on any plotters backend.
pub trait Figure {
    /// Size in pixels.
    fn size(&self) -> (u32, u32) {
        SIZE
    }

    /// Draws on `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>;

    /// Writes `<stem>.png` (and `<stem>.svg`).
    fn write_as(&self, stem: &Path, formats: Formats) -> Result<(), Failure> {
        register_font();
        if let Some(dir) = stem.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Failure::io(dir, "create folder", e))?;
        }
        let fail = |path: &Path, e: String| Failure {
            exit: crate::failure::Exit::Internal,
            code: "plot.error".into(),
            message: format!("cannot draw {}: {e}", path.display()),
        };
        let png = stem.with_extension("png");
        {
            let (w, h) = self.size();
            let mut rgb = vec![0u8; w as usize * h as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
                self.draw(&root).map_err(|e| fail(&png, e.to_string()))?;
                root.present().map_err(|e| fail(&png, e.to_string()))?;
            }
            image::save_buffer(&png, &rgb, w, h, image::ExtendedColorType::Rgb8).map_err(|e| fail(&png, e.to_string()))?;
        }
        if formats == Formats::PngAndSvg {
            let svg = stem.with_extension("svg");
            let root = SVGBackend::new(&svg, self.size()).into_drawing_area();
            self.draw(&root).map_err(|e| fail(&svg, e.to_string()))?;
            root.present().map_err(|e| fail(&svg, e.to_string()))?;
        }
        Ok(())
    }

    /// Writes `<stem>.png` and `<stem>.svg`.
    fn write(&self, stem: &Path) -> Result<(), Failure> {
        self.write_as(stem, Formats::PngAndSvg)
    }
}

impl Chart {
    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let pts = || self.series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for &(x, y) in pts() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if !x0.is_finite() {
            return ((0.0, 1.0), (0.0, 1.0));
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        let pad = ((y1 - y0) * 0.08).max(1e-6);
        ((x0, x1), (y0 - pad, y1 + pad))
    }

    fn draw_chart<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        self.draw_in(root, None, 30, SeriesLabelPosition::UpperRight)
    }

    /// Draws on `root`, with the y range `y` instead of the data's if given.
    fn draw_in<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        y: Option<(f64, f64)>,
        caption: u32,
        legend: SeriesLabelPosition,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let ((x0, x1), data_y) = self.ranges();
        let (y0, y1) = y.unwrap_or(data_y);
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", caption))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .axis_desc_style(("sans-serif", 22))
            .label_style(("sans-serif", 18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for s in &self.series {
            let color = s.color;
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), color.stroke_width(2)))?
                .label(&s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
        }
        chart.configure_series_labels().label_font(("sans-serif", 18)).background_style(WHITE.mix(0.85)).border_style(BLACK).position(legend).draw()?;
        Ok(())
    }
}

impl Figure for Chart {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        self.draw_chart(root)
    }
}

/// Charts stacked one above the other under one title, for series whose
/// scales differ too much to share an axis (one method's error of 1 rad next
/// to others' of 0.1 rad). The panels named in `shared` use one y range, so
/// that they compare by eye.
#[derive(Debug, Clone)]
pub struct Stacked {
    /// Title over every panel.
    pub title: String,
    /// The panels, top to bottom.
    pub panels: Vec<Chart>,
    /// Indices of the panels that share their y range.
    pub shared: Vec<usize>,
}

impl Figure for Stacked {
    fn size(&self) -> (u32, u32) {
        (1200, 60 + 300 * self.panels.len().max(1) as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let root = root.titled(&self.title, ("sans-serif", 28))?;
        let areas = root.split_evenly((self.panels.len().max(1), 1));
        let ranges: Vec<(f64, f64)> = self.shared.iter().filter_map(|&i| self.panels.get(i)).map(|c| c.ranges().1).collect();
        let shared = (!ranges.is_empty())
            .then(|| (ranges.iter().map(|r| r.0).fold(f64::INFINITY, f64::min), ranges.iter().map(|r| r.1).fold(f64::NEG_INFINITY, f64::max)));
        for (i, (chart, area)) in self.panels.iter().zip(&areas).enumerate() {
            let y = if self.shared.contains(&i) { shared } else { None };
            chart.draw_in(area, y, 22, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    }
}

/// A line chart or a stack of them: what a paper figure's analogue is drawn as.
#[derive(Debug, Clone)]
pub enum Drawing {
    /// One chart.
    Chart(Chart),
    /// One chart with its legend in the upper left corner (where an x-y
    /// plot rising to the right has no data).
    ChartLegendLeft(Chart),
    /// Stacked panels.
    Stacked(Stacked),
}

impl Figure for Drawing {
    fn size(&self) -> (u32, u32) {
        match self {
            Self::Chart(c) | Self::ChartLegendLeft(c) => c.size(),
            Self::Stacked(s) => s.size(),
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        match self {
            Self::Chart(c) => c.draw(root),
            Self::ChartLegendLeft(c) => c.draw_in(root, None, 30, SeriesLabelPosition::UpperLeft),
            Self::Stacked(s) => s.draw(root),
        }
    }
}

/// A sequential colour scale (light yellow to dark blue), `x` in [0, 1].
pub fn scale_color(x: f64) -> RGBColor {
    const STOPS: [(f64, (u8, u8, u8)); 5] =
        [(0.0, (255, 247, 188)), (0.25, (161, 218, 180)), (0.5, (65, 182, 196)), (0.75, (34, 94, 168)), (1.0, (37, 52, 148))];
    let x = if x.is_finite() { x.clamp(0.0, 1.0) } else { 1.0 };
    let i = STOPS.iter().rposition(|s| s.0 <= x).unwrap_or(0).min(STOPS.len() - 2);
    let ((x0, c0), (x1, c1)) = (STOPS[i], STOPS[i + 1]);
    let f = (x - x0) / (x1 - x0);
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    RGBColor(mix(c0.0, c1.0), mix(c0.1, c1.1), mix(c0.2, c1.2))
}

/// One panel of a heat map: `values[row][column]`, labelled.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Panel title.
    pub title: String,
    /// Column labels (left to right).
    pub columns: Vec<String>,
    /// Row labels (top to bottom).
    pub rows: Vec<String>,
    /// Values; NaN is drawn grey.
    pub values: Vec<Vec<f64>>,
}

/// Panels in a grid, each row of panels with its own colour range
/// (logarithmic: values span orders of magnitude where a loop is unstable),
/// every cell's value printed in it.
#[derive(Debug, Clone)]
pub struct HeatMap {
    /// Title.
    pub title: String,
    /// Axis captions: (x, y).
    pub axes: (String, String),
    /// Rows of panels; every panel in a row shares the colour range.
    pub panels: Vec<Vec<Panel>>,
}

impl Figure for HeatMap {
    fn size(&self) -> (u32, u32) {
        let cols = self.panels.iter().map(Vec::len).max().unwrap_or(1) as u32;
        (460 * cols + 40, 380 * self.panels.len() as u32 + 80)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let root = root.titled(&self.title, ("sans-serif", 28))?;
        let rows = root.split_evenly((self.panels.len().max(1), self.panels.iter().map(Vec::len).max().unwrap_or(1)));
        let cols = self.panels.iter().map(Vec::len).max().unwrap_or(1);
        for (r, line) in self.panels.iter().enumerate() {
            let finite = || line.iter().flat_map(|p| p.values.iter().flatten()).copied().filter(|v| v.is_finite() && *v > 0.0);
            let lo = finite().fold(f64::INFINITY, f64::min).ln();
            let hi = finite().fold(f64::NEG_INFINITY, f64::max).ln();
            for (c, panel) in line.iter().enumerate() {
                let area = &rows[r * cols + c];
                let (nx, ny) = (panel.columns.len(), panel.rows.len());
                let mut chart = ChartBuilder::on(area)
                    .caption(&panel.title, ("sans-serif", 20))
                    .margin(12)
                    .x_label_area_size(44)
                    .y_label_area_size(64)
                    .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)?;
                let (xl, yl) = (panel.columns.clone(), panel.rows.clone());
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_labels(nx * 2 + 1)
                    .y_labels(ny * 2 + 1)
                    .x_label_formatter(&|x| label_at(&xl, *x))
                    .y_label_formatter(&|y| label_at(&yl, ny as f64 - *y))
                    .x_desc(&self.axes.0)
                    .y_desc(&self.axes.1)
                    .axis_desc_style(("sans-serif", 16))
                    .label_style(("sans-serif", 14))
                    .draw()?;
                for (i, row) in panel.values.iter().enumerate() {
                    for (j, &v) in row.iter().enumerate() {
                        let y0 = (ny - 1 - i) as f64;
                        let color = if v.is_finite() && v > 0.0 && hi > lo {
                            scale_color((v.ln() - lo) / (hi - lo))
                        } else if v.is_finite() && v > 0.0 {
                            scale_color(0.5)
                        } else {
                            RGBColor(200, 200, 200)
                        };
                        chart.draw_series(std::iter::once(Rectangle::new([(j as f64, y0), (j as f64 + 1.0, y0 + 1.0)], color.filled())))?;
                        let ink = if (color.0 as u32 + color.1 as u32 + color.2 as u32) < 380 { WHITE } else { BLACK };
                        let label = if v.is_finite() { compact(v) } else { "-".into() };
                        let style = TextStyle::from(("sans-serif", 15).into_font()).color(&ink).pos(Pos::new(HPos::Center, VPos::Center));
                        chart.draw_series(std::iter::once(Text::new(label, (j as f64 + 0.5, y0 + 0.5), style)))?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// The label of the cell whose centre is at `x` (labels only at centres).
fn label_at(labels: &[String], x: f64) -> String {
    let i = x - 0.5;
    if (i - i.round()).abs() < 1e-6 && i >= -1e-6 { labels.get(i.round() as usize).cloned().unwrap_or_default() } else { String::new() }
}

/// Three significant digits.
fn compact(v: f64) -> String {
    if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

/// A group of poles drawn with one colour and marker size.
#[derive(Debug, Clone)]
pub struct PoleSet {
    /// Legend text.
    pub name: String,
    /// Colour.
    pub color: RGBColor,
    /// Marker radius (px).
    pub size: u32,
    /// Poles `(re, im)`.
    pub poles: Vec<(f64, f64)>,
}

/// Pole maps: one panel per title, each with the unit circle.
#[derive(Debug, Clone)]
pub struct PoleMap {
    /// Title.
    pub title: String,
    /// Panels: (title, pole sets).
    pub panels: Vec<(String, Vec<PoleSet>)>,
}

impl Figure for PoleMap {
    fn size(&self) -> (u32, u32) {
        (520 * self.panels.len().max(1) as u32, 620)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let root = root.titled(&self.title, ("sans-serif", 26))?;
        let areas = root.split_evenly((1, self.panels.len().max(1)));
        for ((title, sets), area) in self.panels.iter().zip(&areas) {
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 20))
                .margin(14)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(-1.25..1.25, -1.25..1.25)?;
            chart
                .configure_mesh()
                .x_desc("Re z")
                .y_desc("Im z")
                .axis_desc_style(("sans-serif", 16))
                .label_style(("sans-serif", 14))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            let circle = (0..=200).map(|k| {
                let a = k as f64 / 200.0 * std::f64::consts::TAU;
                (a.cos(), a.sin())
            });
            chart.draw_series(LineSeries::new(circle, BLACK.stroke_width(1)))?;
            for set in sets {
                let (color, size) = (set.color, set.size);
                chart
                    .draw_series(set.poles.iter().map(move |&p| Circle::new(p, size, color.filled())))?
                    .label(&set.name)
                    .legend(move |(x, y)| Circle::new((x + 10, y), size.max(4), color.filled()));
            }
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 14))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::LowerLeft)
                .draw()?;
        }
        Ok(())
    }
}
