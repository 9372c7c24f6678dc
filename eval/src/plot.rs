//! PNG figures with `plotters`, shaped like the paper's: grouped bars (Fig. 9, Table 1) and
//! predictions against sorted true quality with polynomial fits (Fig. 10). The font (DejaVu
//! Sans) is compiled in, so plots look the same on any machine, with or without system fonts.

use crate::EvalError;
use crate::fits::PolyFit;
use plotters::prelude::*;
use std::path::Path;

const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

fn plot_err(path: &Path) -> impl Fn(String) -> EvalError + '_ {
    move |message| EvalError::Plot { path: path.into(), message }
}

/// Upper left when the first groups' bars are the lower ones, else upper right.
fn legend_corner(series: &[(String, Vec<Option<f64>>)]) -> SeriesLabelPosition {
    let max_at =
        |g: usize| series.iter().filter_map(|s| s.1.get(g).copied().flatten()).fold(0.0, f64::max);
    let n = series.iter().map(|s| s.1.len()).max().unwrap_or(0);
    if n > 1 && max_at(n - 1) < max_at(0) {
        SeriesLabelPosition::UpperRight
    } else {
        SeriesLabelPosition::UpperLeft
    }
}

/// One panel of grouped bars.
pub struct BarPanel<'a> {
    /// Panel title.
    pub title: String,
    /// Y-axis label.
    pub y_label: &'a str,
    /// Group labels along x.
    pub groups: Vec<String>,
    /// Series: name and one value per group (`None`: no bar).
    pub series: Vec<(String, Vec<Option<f64>>)>,
}

/// Draws panels of grouped bars side by side into a PNG.
pub fn grouped_bars(path: &Path, panels: &[BarPanel<'_>]) -> Result<(), EvalError> {
    register_font();
    let err = plot_err(path);
    let root = BitMapBackend::new(path, (560 * panels.len() as u32, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((1, panels.len()));
    for (panel, area) in panels.iter().zip(&areas) {
        let ng = panel.groups.len().max(1);
        let top = panel
            .series
            .iter()
            .flat_map(|s| s.1.iter().flatten())
            .copied()
            .fold(0.0f64, f64::max)
            .max(1e-9)
            * 1.15;
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(-0.5f64..ng as f64 - 0.5, 0f64..top)
            .map_err(|e| err(e.to_string()))?;
        let groups = panel.groups.clone();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(ng)
            .x_label_formatter(&|v| {
                let i = v.round();
                if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < groups.len() {
                    groups[i as usize].clone()
                } else {
                    String::new()
                }
            })
            .y_desc(panel.y_label)
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        let ns = panel.series.len().max(1);
        let width = 0.8 / ns as f64;
        for (si, (name, values)) in panel.series.iter().enumerate() {
            let color = COLORS[si % COLORS.len()];
            let bars = values.iter().enumerate().filter_map(|(g, v)| {
                v.map(|v| {
                    let x0 = g as f64 - 0.4 + si as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width * 0.92, v)], color.filled())
                })
            });
            let anno = chart.draw_series(bars).map_err(|e| err(e.to_string()))?;
            if ns > 1 {
                anno.label(name).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled())
                });
            }
        }
        if ns > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                // The legend goes over the lower end of the bars.
                .position(legend_corner(&panel.series))
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
    }
    root.present().map_err(|e| err(e.to_string()))
}

/// One σ's panel of the noise figure.
pub struct NoisePanel {
    /// Panel title.
    pub title: String,
    /// Predictions, in the order of the sorted truth.
    pub predicted: Vec<f32>,
    /// The fit of prediction against true quality.
    pub fit: Option<PolyFit>,
}

/// Fig. 10: for each σ, the predictions (dots) against the grasps sorted by true quality
/// (black line), with the polynomial fit (coloured line).
pub fn noise_figure(path: &Path, truth: &[f32], panels: &[NoisePanel]) -> Result<(), EvalError> {
    register_font();
    let err = plot_err(path);
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    let root = BitMapBackend::new(path, (440 * cols as u32, 340 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((rows, cols));
    let n = truth.len().max(2);
    let hi = truth.iter().copied().fold(0.0f32, f32::max) as f64 * 1.3 + 1e-6;
    for (i, (panel, area)) in panels.iter().zip(&areas).enumerate() {
        let color = COLORS[i % COLORS.len()];
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 15))
            .margin(10)
            .x_label_area_size(32)
            .y_label_area_size(44)
            .build_cartesian_2d(0f64..(n - 1) as f64, 0f64..hi)
            .map_err(|e| err(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("grasps sorted by true quality")
            .y_desc("quality (N)")
            .label_style(("sans-serif", 11))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        let dots = panel.predicted.iter().enumerate().map(|(j, &p)| {
            Circle::new((j as f64, (p as f64).clamp(0.0, hi)), 1, color.mix(0.35).filled())
        });
        chart.draw_series(dots).map_err(|e| err(e.to_string()))?;
        chart
            .draw_series(LineSeries::new(
                truth.iter().enumerate().map(|(j, &t)| (j as f64, t as f64)),
                BLACK.stroke_width(2),
            ))
            .map_err(|e| err(e.to_string()))?
            .label("true")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 14, y)], BLACK.stroke_width(2)));
        if let Some(fit) = &panel.fit {
            chart
                .draw_series(LineSeries::new(
                    truth
                        .iter()
                        .enumerate()
                        .map(|(j, &t)| (j as f64, fit.eval(t as f64).clamp(0.0, hi))),
                    color.stroke_width(3),
                ))
                .map_err(|e| err(e.to_string()))?
                .label("fit")
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 14, y)], color.stroke_width(3))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))
}
