//! Charts with axes and labels (plotters, with the DejaVu font bundled by the `dejavu`
//! crate so that no system font is needed): the loss curve of a training, the success
//! rates of an ablation, and learning curves of held-out metrics.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use vlia_train::error::{Result, RunError};
use vlia_train::metrics_log::{self, StepRecord};
use vlia_train::{CheckpointHook, Phase, ProgressOutput};

static FONT: Once = Once::new();

pub(crate) fn register_font() {
    FONT.call_once(|| {
        // The bundled font is a valid TTF; failure would only mean unlabelled charts.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// The boxed legend of every chart here.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    font_size: u32,
) -> std::result::Result<(), String> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", font_size))
        .draw()
        .map_err(|e| e.to_string())
}

fn plot_error(path: &Path) -> impl Fn(String) -> RunError + '_ {
    move |e| RunError::file(path, format!("cannot draw the chart: {e}"))
}

/// The loss curve of the training run in `run_dir` (its `metrics.jsonl`), drawn as
/// `run_dir/loss_curve.png`; `None` when the run logged no step yet.
pub fn draw_run_loss_curve(run_dir: &Path) -> Result<Option<std::path::PathBuf>> {
    let records = metrics_log::read(&run_dir.join("metrics.jsonl"))?;
    if records.is_empty() {
        return Ok(None);
    }
    let path = run_dir.join("loss_curve.png");
    loss_curve(&records, &path)?;
    Ok(Some(path))
}

/// A checkpoint hook that redraws `<run>/loss_curve.png` after every checkpoint, so a
/// long run can be looked at before it ends. A chart that cannot be drawn is said once;
/// the training goes on.
pub fn loss_curve_refresh(progress: ProgressOutput) -> CheckpointHook {
    let warned = std::sync::atomic::AtomicBool::new(false);
    CheckpointHook::new(move |run_dir, step| {
        if let Err(e) = draw_run_loss_curve(run_dir)
            && !warned.swap(true, std::sync::atomic::Ordering::Relaxed)
        {
            progress.say(&format!(
                "step {step}: the loss curve was not redrawn ({e}); training goes on"
            ));
        }
    })
}

/// Total, action and intention losses against the step, with the starts of pre- and
/// post-training marked (grounding has no action loss: it shows as 0).
pub fn loss_curve(records: &[StepRecord], path: &Path) -> Result<()> {
    register_font();
    let err = plot_error(path);
    type Series = (&'static str, RGBColor, fn(&StepRecord) -> f64);
    let series: [Series; 3] = [
        ("total", BLACK, |r| f64::from(r.loss)),
        ("action (flow matching)", BLUE, |r| f64::from(r.action_loss)),
        ("intention (CE)", RED, |r| f64::from(r.intent_loss)),
    ];
    // A linear axis from 0 to the largest value, so that every tick is labelled.
    let lo = 0.0;
    let largest = records
        .iter()
        .map(|r| f64::from(r.loss.max(r.action_loss).max(r.intent_loss)))
        .fold(0.0, f64::max);
    let hi = if largest.is_finite() && largest > 0.0 {
        largest
    } else {
        1.0
    };
    let last = records.last().map_or(1, |r| r.step + 1);
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("training losses", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0..last, lo..hi * 1.05)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc("loss")
        .y_labels(10)
        .light_line_style(WHITE)
        .y_label_formatter(&|v| format!("{v:.2}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    // Smooth over a window so the trend is readable; the JSONL keeps every step.
    let window = (records.len() / 100).max(1);
    for (name, colour, value) in &series {
        let points: Vec<(usize, f64)> = records
            .chunks(window)
            .map(|c| {
                let mean = c.iter().map(*value).sum::<f64>() / c.len() as f64;
                (c[c.len() / 2].step, mean)
            })
            .collect();
        let colour = *colour;
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(|e| err(e.to_string()))?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    let phase_starts = [
        (
            Phase::Pretrain,
            "pre-training starts",
            RGBColor(200, 120, 0),
        ),
        (
            Phase::Posttrain,
            "post-training starts",
            RGBColor(0, 150, 0),
        ),
    ];
    for (phase, label, colour) in phase_starts {
        let Some(first) = records
            .iter()
            .find(|r| r.phase == phase)
            .filter(|r| r.step > 0)
        else {
            continue;
        };
        let x = first.step;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x, lo), (x, hi * 1.05)],
                colour.stroke_width(2),
            )))
            .map_err(|e| err(e.to_string()))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    draw_legend(&mut chart, SeriesLabelPosition::LowerLeft, 14).map_err(&err)?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// One bar of a grouped bar chart: a rate with its 95% interval.
#[derive(Clone, Debug)]
pub struct RateBar {
    pub rate: f64,
    pub low: f64,
    pub high: f64,
}

/// Size of [`grouped_rates`]' axis labels, pixels.
const LABEL_FONT_PX: u32 = 13;

/// Grouped bars: one group per row (variant), one bar per column (split), with
/// interval whiskers.
pub fn grouped_rates(
    title: &str,
    rows: &[(String, Vec<RateBar>)],
    columns: &[&str],
    path: &Path,
) -> Result<()> {
    register_font();
    let err = plot_error(path);
    let colours = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    let groups = rows.len().max(1);
    // Each group as wide as its longest name needs (a character of the sans-serif
    // label font is about 0.55 of its size), so that neighbouring names never meet.
    let longest = rows
        .iter()
        .map(|(n, _)| n.chars().count())
        .max()
        .unwrap_or(0) as u32;
    let group_px = (LABEL_FONT_PX * 11 / 20 * longest + 24).max(160);
    let root = BitMapBackend::new(path, (group_px * groups as u32 + 200, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(70)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..groups as f64, 0.0..1.05)
        .map_err(|e| err(e.to_string()))?;
    let labels: Vec<String> = rows.iter().map(|(n, _)| n.clone()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(groups * 2 + 1)
        .x_label_formatter(&|x| {
            let i = x.floor() as usize;
            if (x - i as f64 - 0.5).abs() < 1e-6 && i < labels.len() {
                labels[i].clone()
            } else {
                String::new()
            }
        })
        .y_desc("success rate")
        .y_labels(11)
        .light_line_style(WHITE)
        .label_style(("sans-serif", LABEL_FONT_PX))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    let width = 0.8 / columns.len().max(1) as f64;
    for (c, column) in columns.iter().enumerate() {
        let colour = colours[c % colours.len()];
        let bars = rows.iter().enumerate().filter_map(|(g, (_, bars))| {
            bars.get(c).map(|b| {
                let x0 = g as f64 + 0.1 + c as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width * 0.9, b.rate)], colour.filled())
            })
        });
        chart
            .draw_series(bars)
            .map_err(|e| err(e.to_string()))?
            .label(*column)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
        let whiskers = rows.iter().enumerate().filter_map(|(g, (_, bars))| {
            bars.get(c).map(|b| {
                let x = g as f64 + 0.1 + c as f64 * width + width * 0.45;
                PathElement::new(vec![(x, b.low), (x, b.high)], BLACK.stroke_width(1))
            })
        });
        chart
            .draw_series(whiskers)
            .map_err(|e| err(e.to_string()))?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 13).map_err(&err)?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// One line of a learning-curve panel: (step, value) points.
pub struct CurveLine {
    pub name: String,
    pub colour: RGBColor,
    pub points: Vec<(usize, f64)>,
}

/// One panel of [`learning_curves`]: a title, the y axis and its lines.
pub struct CurvePanel {
    pub title: String,
    pub y_desc: String,
    pub lines: Vec<CurveLine>,
}

/// Held-out metrics against the training step, one panel above the other.
pub fn learning_curves(panels: &[CurvePanel], path: &Path) -> Result<()> {
    register_font();
    let err = plot_error(path);
    let last = panels
        .iter()
        .flat_map(|p| p.lines.iter().flat_map(|l| l.points.iter().map(|p| p.0)))
        .max()
        .unwrap_or(1)
        .max(1);
    let root =
        BitMapBackend::new(path, (900, 330 * panels.len().max(1) as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    for (panel, area) in panels
        .iter()
        .zip(root.split_evenly((panels.len().max(1), 1)))
    {
        let hi = panel
            .lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.1))
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        let hi = if hi > 0.0 { hi * 1.1 } else { 1.0 };
        let lines: Vec<Vec<(f64, f64)>> = panel
            .lines
            .iter()
            .map(|l| {
                l.points
                    .iter()
                    .filter(|p| p.1.is_finite())
                    .map(|&(x, y)| (x as f64 / last as f64, y / hi))
                    .collect()
            })
            .collect();
        let (corner, headroom) = legend_place(&lines, panel.lines.len());
        // Room on the right for the last step's tick label.
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(10)
            .margin_right(30)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0..last, 0.0..hi * headroom)
            .map_err(|e| err(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("training step")
            .y_desc(&panel.y_desc)
            .light_line_style(WHITE)
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        for line in &panel.lines {
            let colour = line.colour;
            let points: Vec<(usize, f64)> = line
                .points
                .iter()
                .copied()
                .filter(|p| p.1.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
                .map_err(|e| err(e.to_string()))?
                .label(line.name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(
                    points
                        .into_iter()
                        .map(|p| Circle::new(p, 3, colour.filled())),
                )
                .map_err(|e| err(e.to_string()))?;
        }
        draw_legend(&mut chart, corner, 13).map_err(&err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Where a learning-curve panel's legend of `rows` lines covers no line: the first empty
/// corner, else the upper right with the y axis raised by the returned factor so that
/// the lines stay below the box. `lines` are in the plot's unit square (x and y in 0..1).
fn legend_place(lines: &[Vec<(f64, f64)>], rows: usize) -> (SeriesLabelPosition, f64) {
    // The box's size as a share of a 900 x 330 panel's plot area (about 245 px high):
    // about 22 px a row with its border and offset, and at most ~45% of the width for
    // the labels used here.
    let height = (22.0 * rows as f64 + 20.0) / 245.0;
    let (left, right) = (0.0..0.5, 0.5..1.0);
    let (bottom, top) = (0.0..height, 1.0 - height..1.0);
    let corners = [
        (SeriesLabelPosition::UpperRight, &right, &top),
        (SeriesLabelPosition::LowerRight, &right, &bottom),
        (SeriesLabelPosition::UpperLeft, &left, &top),
        (SeriesLabelPosition::LowerLeft, &left, &bottom),
    ];
    // Each line sampled along its segments, so that a line crossing a box counts.
    let samples: Vec<(f64, f64)> = lines
        .iter()
        .flat_map(|l| {
            let single = l.first().map(|&p| vec![p]).unwrap_or_default();
            let along = l.windows(2).flat_map(|w| {
                (0..=20).map(move |k| {
                    let t = k as f64 / 20.0;
                    (
                        w[0].0 + t * (w[1].0 - w[0].0),
                        w[0].1 + t * (w[1].1 - w[0].1),
                    )
                })
            });
            single.into_iter().chain(along)
        })
        .collect();
    for (corner, xs, ys) in corners {
        if !samples
            .iter()
            .any(|(x, y)| xs.contains(x) && ys.contains(y))
        {
            return (corner, 1.0);
        }
    }
    // Lines reach every corner: raise the axis so that the highest stays below the box.
    let highest = samples.iter().map(|p| p.1).fold(0.0, f64::max);
    (
        SeriesLabelPosition::UpperRight,
        (highest / (1.0 - height)).max(1.0),
    )
}

/// One set of points on a [`table_map`]: positions (metres on the table) drawn as dots,
/// or as crosses when `cross`.
pub struct TablePoints<'a> {
    pub label: &'a str,
    pub points: &'a [(f64, f64)],
    pub colour: RGBColor,
    pub size: u32,
    pub cross: bool,
}

/// The table from above (x to the right, y away from the camera, in centimetres) with
/// each set of points in its colour, later sets drawn over earlier ones. The view spans
/// the table's centre 60 x 32 cm, widened to every point.
pub fn table_map(title: &str, sets: &[TablePoints], path: &Path) -> Result<()> {
    register_font();
    let err = plot_error(path);
    let root = BitMapBackend::new(path, (900, 620)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let all = || sets.iter().flat_map(|s| s.points.iter());
    let span = |lo: f64, hi: f64, coordinate: fn(&(f64, f64)) -> f64| {
        let (min, max) = all().map(coordinate).fold((lo, hi), |(a, b), v| {
            (a.min(v * 100.0 - 2.0), b.max(v * 100.0 + 2.0))
        });
        min..max
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(span(-30.0, 30.0, |p| p.0), span(-16.0, 16.0, |p| p.1))
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("x (cm, to the right)")
        .y_desc("y (cm, away from the camera)")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    let cm = |p: &(f64, f64)| (p.0 * 100.0, p.1 * 100.0);
    for set in sets {
        let (colour, size) = (set.colour, set.size);
        if set.cross {
            let style = colour.stroke_width(2);
            chart
                .draw_series(set.points.iter().map(|p| Cross::new(cm(p), size, style)))
                .map_err(|e| err(e.to_string()))?
                .label(set.label)
                .legend(move |(x, y)| Cross::new((x, y), size, style));
        } else {
            chart
                .draw_series(
                    set.points
                        .iter()
                        .map(|p| Circle::new(cm(p), size, colour.filled())),
                )
                .map_err(|e| err(e.to_string()))?
                .label(set.label)
                .legend(move |(x, y)| Circle::new((x, y), size.max(3), colour.filled()));
        }
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 13).map_err(&err)?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn covers(position: &SeriesLabelPosition, expected: &SeriesLabelPosition) -> bool {
        std::mem::discriminant(position) == std::mem::discriminant(expected)
    }

    #[test]
    fn the_legend_goes_where_no_line_runs() {
        // A rising curve ends in the upper right: the lower right is free.
        let rising = vec![vec![(0.25, 0.4), (0.5, 0.8), (1.0, 0.95)]];
        let (corner, headroom) = legend_place(&rising, 2);
        assert!(covers(&corner, &SeriesLabelPosition::LowerRight));
        assert_eq!(headroom, 1.0);
        // A falling one leaves the upper right free.
        let falling = vec![vec![(0.0, 0.9), (0.5, 0.3), (1.0, 0.1)]];
        assert!(covers(
            &legend_place(&falling, 2).0,
            &SeriesLabelPosition::UpperRight
        ));
        // Flat lines across the top and the bottom: the axis is raised for the box.
        let flat = vec![vec![(0.0, 0.9), (1.0, 0.9)], vec![(0.0, 0.05), (1.0, 0.05)]];
        let (corner, headroom) = legend_place(&flat, 3);
        assert!(covers(&corner, &SeriesLabelPosition::UpperRight));
        let height = (22.0 * 3.0 + 20.0) / 245.0;
        assert!(0.9 / headroom <= 1.0 - height + 1e-12 && headroom > 1.0);
    }
}
