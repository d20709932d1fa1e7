//! The low-level SVG writing: escaped text, trimmed coordinates, lines, dash attributes.

use std::fmt::Write as _;

pub(super) fn dash_attr(dash: Option<&str>) -> String {
    dash.map(|d| format!(" stroke-dasharray=\"{d}\"")).unwrap_or_default()
}

/// Escapes text for XML content and attribute values.
pub(super) fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // characters XML 1.0 cannot hold
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// A coordinate with at most `decimals` decimals, trailing zeros trimmed.
pub(super) fn coord(out: &mut String, v: f64, decimals: usize) {
    let start = out.len();
    let _ = write!(out, "{v:.decimals$}");
    if out[start..].contains('.') {
        let trimmed = out[start..].trim_end_matches('0').trim_end_matches('.').len();
        out.truncate(start + trimmed);
    }
    if &out[start..] == "-0" {
        out.truncate(start);
        out.push('0');
    }
}

/// `<line x1 x2 y1 y2 stroke/>` and a line break, coordinates to 2 decimals.
pub(super) fn line(out: &mut String, [x1, x2]: [f64; 2], [y1, y2]: [f64; 2], stroke: &str) {
    for (name, v) in [("<line x1=\"", x1), ("\" x2=\"", x2), ("\" y1=\"", y1), ("\" y2=\"", y2)] {
        out.push_str(name);
        coord(out, v, 2);
    }
    let _ = writeln!(out, "\" stroke=\"{stroke}\"/>");
}
