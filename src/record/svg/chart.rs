//! A chart: stacked panels of curves and reference lines sharing a horizontal axis, with a
//! title, a subtitle and shaded spans, rendered as one SVG document.

use std::fmt::Write as _;

use super::axes::{Axis, Scale};
use super::style::{BOTTOM, FAILURE_FILL, FAILURE_TEXT, FRAME, GAP, GRID, LEFT, PANEL_H, PLOT_W, TOP, WIDTH};
use super::writer::{coord, dash_attr, esc, line};

/// A curve of a panel.
pub(crate) struct Line {
    /// legend entry
    pub label: String,
    /// stroke colour
    pub color: &'static str,
    /// `stroke-dasharray`, None for solid
    pub dash: Option<&'static str>,
    /// (x, y) in data units
    pub points: Vec<(f64, f64)>,
    /// draw a marker at every point: filled (true) or hollow (false)
    pub markers: Option<Vec<bool>>,
}

/// A horizontal (`y`) or vertical (`x`) reference line across a panel, with its legend label
/// (`None`: no legend entry).
pub(crate) struct Rule {
    /// position in data units (x for a vertical rule, y otherwise)
    pub at: f64,
    /// vertical (at an x) rather than horizontal (at a y)
    pub vertical: bool,
    /// stroke colour
    pub color: &'static str,
    /// `stroke-dasharray`, None for solid
    pub dash: Option<&'static str>,
    /// legend entry
    pub label: Option<String>,
}

/// One panel of a chart: its curves and reference lines on a vertical scale of their own.
pub(crate) struct Panel {
    /// vertical axis label
    pub ylabel: String,
    /// vertical scale
    pub scale: Scale,
    /// the curves
    pub lines: Vec<Line>,
    /// the reference lines
    pub rules: Vec<Rule>,
}

impl Panel {
    /// A panel of these curves, without reference lines.
    pub(crate) fn new(ylabel: String, scale: Scale, lines: Vec<Line>) -> Self {
        Panel {
            ylabel,
            scale,
            lines,
            rules: Vec::new(),
        }
    }

    /// Rows of the legend.
    fn legend_rows(&self) -> usize {
        self.lines.len() + self.rules.iter().filter(|r| r.label.is_some()).count()
    }

    /// The panel's height: [`PANEL_H`], taller when the legend needs it.
    fn height(&self) -> f64 {
        PANEL_H.max(12.0 + 16.0 * self.legend_rows() as f64)
    }
}

/// A shaded span of the horizontal axis with its label above the first panel.
pub(crate) struct Shade {
    /// start, in horizontal data units
    pub from: f64,
    /// end, in horizontal data units
    pub to: f64,
    /// text above the span
    pub label: String,
}

/// Stacked panels sharing a horizontal axis, with a title, a subtitle and shaded spans.
pub(crate) struct Chart {
    /// first heading line
    pub title: String,
    /// second heading line
    pub subtitle: String,
    /// the shared horizontal axis
    pub x: Axis,
    /// shaded spans (e.g. failure intervals)
    pub shaded: Vec<Shade>,
    /// the panels, top to bottom
    pub panels: Vec<Panel>,
}

impl Chart {
    /// The document, or the series, x and value of a point that cannot be drawn.
    pub(crate) fn render(&self) -> Result<String, (String, f64, f64)> {
        let axis = &self.x;
        let mut tops = Vec::with_capacity(self.panels.len());
        let mut y = TOP;
        for p in &self.panels {
            tops.push(y);
            y += p.height() + GAP;
        }
        let height = y - GAP + BOTTOM;

        let mut o = String::with_capacity(64 * 1024);
        let _ = writeln!(o, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
        let _ = writeln!(
            o,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{WIDTH}\" \
             height=\"{height}\" viewBox=\"0 0 {WIDTH} {height}\" font-family=\"sans-serif\" \
             font-size=\"11\">"
        );
        let _ = writeln!(o, "<title>{}</title>", esc(&self.title));
        let _ = writeln!(o, "<rect x=\"0\" y=\"0\" width=\"{WIDTH}\" height=\"{height}\" fill=\"white\"/>");
        let _ = writeln!(
            o,
            "<text x=\"{}\" y=\"24\" text-anchor=\"middle\" font-size=\"16\" \
             font-weight=\"bold\">{}</text>",
            WIDTH / 2.0,
            esc(&self.title)
        );
        let _ = writeln!(
            o,
            "<text x=\"{}\" y=\"42\" text-anchor=\"middle\" fill=\"#555555\">{}</text>",
            WIDTH / 2.0,
            esc(&self.subtitle)
        );
        // shade labels, above the first panel
        for w in &self.shaded {
            o.push_str("<text class=\"failure-label\" x=\"");
            coord(&mut o, axis.x(w.from) + 2.0, 2);
            let _ = writeln!(
                o,
                "\" y=\"{}\" font-size=\"11\" fill=\"{FAILURE_TEXT}\">{}</text>",
                TOP - 6.0,
                esc(&w.label)
            );
        }

        for (k, panel) in self.panels.iter().enumerate() {
            let top = tops[k];
            let ph = panel.height();
            let bottom = top + ph;
            let y_of = |v: f64| top + (1.0 - panel.scale.frac(v)) * ph;
            let _ = writeln!(o, "<g class=\"panel\">");
            // shading, behind everything
            for w in &self.shaded {
                let (x0, x1) = (axis.x(w.from), axis.x(w.to));
                o.push_str("<rect class=\"failure\" x=\"");
                coord(&mut o, x0, 2);
                let _ = write!(o, "\" y=\"{top}\" width=\"");
                coord(&mut o, x1 - x0, 2);
                let _ = writeln!(o, "\" height=\"{ph}\" fill=\"{FAILURE_FILL}\"/>");
            }
            // grid
            let y_ticks = panel.scale.ticks();
            for (v, _) in &y_ticks {
                let y = y_of(*v);
                line(&mut o, [LEFT, LEFT + PLOT_W], [y, y], GRID);
            }
            for (t, _) in &axis.ticks {
                let x = axis.x(*t);
                line(&mut o, [x, x], [top, bottom], GRID);
            }
            // reference lines
            for r in &panel.rules {
                let (x1, x2, y1, y2) = if r.vertical {
                    let x = axis.x(r.at);
                    (x, x, top, bottom)
                } else {
                    let y = y_of(r.at);
                    (LEFT, LEFT + PLOT_W, y, y)
                };
                if !(x1.is_finite() && y1.is_finite()) {
                    return Err((r.label.clone().unwrap_or_default(), r.at, r.at));
                }
                o.push_str("<line class=\"rule\" x1=\"");
                coord(&mut o, x1, 2);
                o.push_str("\" x2=\"");
                coord(&mut o, x2, 2);
                o.push_str("\" y1=\"");
                coord(&mut o, y1, 2);
                o.push_str("\" y2=\"");
                coord(&mut o, y2, 2);
                let _ = writeln!(o, "\" stroke=\"{}\" stroke-width=\"1.2\"{}/>", r.color, dash_attr(r.dash));
            }
            // curves
            for line in &panel.lines {
                let _ = write!(
                    o,
                    "<polyline class=\"series\" data-series=\"{}\" fill=\"none\" \
                     stroke=\"{}\" stroke-width=\"1.3\" stroke-linejoin=\"round\"{} points=\"",
                    esc(&line.label),
                    line.color,
                    dash_attr(line.dash)
                );
                let mut previous = String::new();
                let mut point = String::new();
                let mut first = true;
                for &(t, v) in &line.points {
                    let (x, y) = (axis.x(t), y_of(v));
                    if !(x.is_finite() && y.is_finite()) {
                        return Err((line.label.clone(), t, v));
                    }
                    point.clear();
                    coord(&mut point, x, 1);
                    point.push(',');
                    coord(&mut point, y, 1);
                    if point != previous {
                        if !first {
                            o.push(' ');
                        }
                        o.push_str(&point);
                        first = false;
                        std::mem::swap(&mut point, &mut previous);
                    }
                }
                o.push_str("\"/>\n");
                if let Some(filled) = &line.markers {
                    for (&(t, v), &full) in line.points.iter().zip(filled) {
                        o.push_str("<circle class=\"marker\" cx=\"");
                        coord(&mut o, axis.x(t), 2);
                        o.push_str("\" cy=\"");
                        coord(&mut o, y_of(v), 2);
                        let fill = if full { line.color } else { "white" };
                        let _ = writeln!(o, "\" r=\"3.5\" fill=\"{fill}\" stroke=\"{}\" stroke-width=\"1.3\"/>", line.color);
                    }
                }
            }
            // frame, ticks and labels
            let _ = writeln!(
                o,
                "<rect class=\"frame\" x=\"{LEFT}\" y=\"{top}\" width=\"{PLOT_W}\" \
                 height=\"{ph}\" fill=\"none\" stroke=\"{FRAME}\"/>"
            );
            for (v, label) in &y_ticks {
                let y = y_of(*v);
                line(&mut o, [LEFT - 4.0, LEFT], [y, y], FRAME);
                let _ = write!(o, "<text x=\"{}\" y=\"", LEFT - 7.0);
                coord(&mut o, y + 4.0, 2);
                let _ = writeln!(o, "\" text-anchor=\"end\">{label}</text>");
            }
            let last_panel = k + 1 == self.panels.len();
            for (t, label) in &axis.ticks {
                let x = axis.x(*t);
                line(&mut o, [x, x], [bottom, bottom + 4.0], FRAME);
                if last_panel {
                    o.push_str("<text x=\"");
                    coord(&mut o, x, 2);
                    let _ = writeln!(o, "\" y=\"{}\" text-anchor=\"middle\">{label}</text>", bottom + 17.0);
                }
            }
            let _ = writeln!(
                o,
                "<text transform=\"translate(22,{}) rotate(-90)\" text-anchor=\"middle\" \
                 font-size=\"12\">{}</text>",
                top + ph / 2.0,
                esc(&panel.ylabel)
            );
            // legend, right of the frame
            let lx = LEFT + PLOT_W + 14.0;
            let entries = panel.lines.iter().map(|l| (&l.label, l.color, l.dash)).chain(
                panel
                    .rules
                    .iter()
                    .filter_map(|r| r.label.as_ref().map(|label| (label, r.color, r.dash))),
            );
            for (r, (label, color, dash)) in entries.enumerate() {
                let y = top + 12.0 + 16.0 * r as f64;
                let _ = writeln!(
                    o,
                    "<line x1=\"{lx}\" x2=\"{}\" y1=\"{y}\" y2=\"{y}\" stroke=\"{}\" \
                     stroke-width=\"2\"{}/>\n<text x=\"{}\" y=\"{}\">{}</text>",
                    lx + 24.0,
                    color,
                    dash_attr(dash),
                    lx + 30.0,
                    y + 4.0,
                    esc(label)
                );
            }
            let _ = writeln!(o, "</g>");
        }
        let _ = writeln!(
            o,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" font-size=\"12\">{}</text>",
            LEFT + PLOT_W / 2.0,
            height - 12.0,
            esc(&axis.label)
        );
        o.push_str("</svg>\n");
        Ok(o)
    }
}
