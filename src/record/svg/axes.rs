//! Scales and ticks: the time → x mapping, the linear and log₁₀ y scales of the panels, and
//! tick steps of 1, 2 or 5 × 10ᵏ with readable labels.

use super::style::{LEFT, PLOT_W};

/// Error norms below this are drawn at this value on the log axis.
pub const ERROR_FLOOR: f64 = 1e-9;

/// The time → x mapping of every panel.
#[derive(Debug, Clone, Copy)]
pub(super) struct TimeAxis {
    t0: f64,
    t1: f64,
}

impl TimeAxis {
    pub(super) fn new(t0: f64, t1: f64) -> Self {
        if t1 > t0 {
            TimeAxis { t0, t1 }
        } else {
            TimeAxis { t0, t1: t0 + 1.0 }
        }
    }

    #[cfg(test)]
    pub(super) fn x(&self, t: f64) -> f64 {
        LEFT + (t - self.t0) / (self.t1 - self.t0) * PLOT_W
    }
}

/// A panel's vertical scale.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Scale {
    /// linear from lo to hi, in data units
    Linear { lo: f64, hi: f64 },
    /// decades lo..hi of log₁₀
    Log { lo: i32, hi: i32 },
}

impl Scale {
    /// A linear scale over the data, padded by 4 % on each side.
    pub(crate) fn linear(lo: f64, hi: f64) -> Self {
        let (lo, hi) = if hi - lo > 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
            (lo, hi)
        } else {
            let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
            (lo - d, hi + d)
        };
        let pad = 0.04 * (hi - lo);
        Scale::Linear {
            lo: lo - pad,
            hi: hi + pad,
        }
    }

    /// A log scale over whole decades covering the data (clamped at [`ERROR_FLOOR`]).
    pub(crate) fn log(lo: f64, hi: f64) -> Self {
        // a tolerance, so that an exact power of ten is its own decade bound
        let lo = (lo.max(ERROR_FLOOR).log10() + 1e-9).floor() as i32;
        let hi = (hi.max(ERROR_FLOOR).log10() - 1e-9).ceil() as i32;
        Scale::Log { lo, hi: hi.max(lo + 1) }
    }

    /// Fraction of the panel height from the bottom.
    pub(super) fn frac(&self, v: f64) -> f64 {
        match *self {
            Scale::Linear { lo, hi } => (v - lo) / (hi - lo),
            Scale::Log { lo, hi } => (v.max(ERROR_FLOOR).log10() - lo as f64) / (hi - lo) as f64,
        }
    }

    /// (value, label markup) of the ticks.
    pub(super) fn ticks(&self) -> Vec<(f64, String)> {
        match *self {
            Scale::Linear { lo, hi } => linear_ticks(lo, hi, 5),
            Scale::Log { lo, hi } => {
                let step = ((hi - lo) as f64 / 5.0).ceil().max(1.0) as i32;
                (lo..=hi)
                    .filter(|k| k.rem_euclid(step) == 0)
                    .map(|k| {
                        let exp = if k < 0 { format!("\u{2212}{}", -k) } else { k.to_string() };
                        (10f64.powi(k), format!("10<tspan dy=\"-5\" font-size=\"8\">{exp}</tspan>"))
                    })
                    .collect()
            }
        }
    }
}

/// A 1, 2 or 5 × 10ᵏ step giving about `target` intervals over `range` (between about
/// 0.7 and 1.5 times as many).
pub(super) fn nice_step(range: f64, target: usize) -> f64 {
    let raw = range / target as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    // the nearest of 1, 2, 5, 10 (on a log scale, roughly)
    let m = if f < 1.5 {
        1.0
    } else if f < 3.0 {
        2.0
    } else if f < 7.0 {
        5.0
    } else {
        10.0
    };
    m * mag
}

/// Ticks at the multiples of a nice step inside [lo, hi], with labels.
pub(crate) fn linear_ticks(lo: f64, hi: f64, target: usize) -> Vec<(f64, String)> {
    let step = nice_step(hi - lo, target);
    if !(step.is_finite() && step > 0.0) {
        return Vec::new();
    }
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    // decimals for a step of m·10^e
    let e = (step.log10() + 1e-9).floor() as i32;
    (first..=last)
        .take(100)
        .map(|k| {
            let v = k as f64 * step;
            (v, tick_label(k, step, e))
        })
        .collect()
}

/// The label of tick k·step, step = m·10^e.
fn tick_label(k: i64, step: f64, e: i32) -> String {
    if k == 0 {
        return "0".to_string();
    }
    let v = k as f64 * step;
    let text = if (-4..=5).contains(&e) {
        format!("{:.*}", (-e).max(0) as usize, v)
    } else {
        // k·m in units of 10^e, normalised to a mantissa without trailing zeros
        let mut mant = (v / 10f64.powi(e)).round() as i64;
        let mut exp = e;
        while mant % 10 == 0 {
            mant /= 10;
            exp += 1;
        }
        format!("{mant}e{exp}")
    };
    text.replace('-', "\u{2212}")
}

/// The horizontal axis shared by the panels of a chart.
pub(crate) struct Axis {
    /// left end, in data units
    pub lo: f64,
    /// right end, in data units
    pub hi: f64,
    /// axis label
    pub label: String,
    /// tick positions (data units) and their labels
    pub ticks: Vec<(f64, String)>,
}

impl Axis {
    /// The time axis from t0 to t1 (one second if that is empty).
    pub(crate) fn time(t0: f64, t1: f64) -> Self {
        let a = TimeAxis::new(t0, t1);
        Axis {
            lo: a.t0,
            hi: a.t1,
            label: "time (s)".into(),
            ticks: linear_ticks(a.t0, a.t1, 10),
        }
    }

    /// The SVG x coordinate of data value `v`.
    pub(crate) fn x(&self, v: f64) -> f64 {
        LEFT + (v - self.lo) / (self.hi - self.lo) * PLOT_W
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::svg::writer::coord;

    #[test]
    fn ticks_use_1_2_5_steps_and_readable_labels() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        for (range, target, step) in [
            (200.0, 10, 20.0),
            (1.0, 10, 0.1),
            (0.3, 4, 0.1),
            (7.0, 4, 2.0),
            (0.002, 4, 0.0005),
            (1.08, 5, 0.2),
            (3.3e-5, 5, 5e-6),
        ] {
            let got = nice_step(range, target);
            assert!(close(got, step), "nice_step({range}, {target}) = {got}");
        }
        let labels = |lo, hi, target| -> Vec<String> { linear_ticks(lo, hi, target).into_iter().map(|(_, l)| l).collect() };
        assert_eq!(labels(0.0, 200.0, 10), (0..=10).map(|k| (20 * k).to_string()).collect::<Vec<_>>());
        assert_eq!(labels(-0.95, 1.05, 4), ["\u{2212}0.5", "0", "0.5", "1.0"]);
        assert_eq!(labels(0.0009, 0.0029, 4), ["0.0010", "0.0015", "0.0020", "0.0025"]);
        assert_eq!(labels(-0.04, 1.04, 5), ["0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
        assert_eq!(labels(0.0, 3e7, 3), ["0", "1e7", "2e7", "3e7"]);
        assert_eq!(labels(0.0, 3e-6, 3), ["0", "1e\u{2212}6", "2e\u{2212}6", "3e\u{2212}6"]);
        let mut s = String::new();
        coord(&mut s, -0.001, 2);
        s.push(' ');
        coord(&mut s, 12.50, 2);
        s.push(' ');
        coord(&mut s, 3.0, 1);
        assert_eq!(s, "0 12.5 3");
    }
}
