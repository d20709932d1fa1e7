//! `runs.csv`: one line per row, columns as docs/campaigns.md lists them.
//!
//! The columns depend on the campaign (one per drawn parameter, five per event slot), so the
//! header is built from the campaign and every line written as a record of fields. Numbers
//! are in Rust's shortest round-trip form (`{:?}`), a missing one is an empty field; the `csv`
//! crate quotes a field only when it holds a comma, a quote or a line break.

use super::row::Row;

/// A number in its shortest round-trip form (empty when absent).
fn num(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| format!("{x:?}"))
}

/// The columns of `runs.csv` for a campaign whose variants have up to `events` failure
/// events and these drawn parameters.
pub fn csv_columns(events: usize, parameters: &[String]) -> Vec<String> {
    let mut c: Vec<String> = ["draw", "allocation", "status", "limit_scale"].map(String::from).to_vec();
    c.extend(parameters.iter().map(|p| format!("param_{p}")));
    c.push("events".into());
    for k in 1..=events {
        for f in ["units", "start", "end", "signals", "values"] {
            c.push(format!("e{k}_{f}"));
        }
    }
    c.extend(
        [
            "settled",
            "segments",
            "segments_settled",
            "rms",
            "peak",
            "final",
            "worst_tail_ratio",
            "max_settling_time_s",
            "saturation_fraction",
            "limit_fraction",
            "force_error_rms",
            "solver_fallbacks",
            "estimates_inside_boxes",
            "error",
        ]
        .map(String::from),
    );
    c
}

/// The fields of one row, in the order of [`csv_columns`].
fn fields(r: &Row, events: usize, parameters: &[String]) -> Vec<String> {
    let join = |v: Vec<String>| v.join(" ");
    let o = &r.outcome;
    let mut f: Vec<String> = vec![
        r.draw.to_string(),
        r.allocation.name().into(),
        o.status.name().into(),
        num(Some(r.limit_scale)),
    ];
    for p in parameters {
        f.push(num(r.parameters.iter().find(|(k, _)| k == p).map(|(_, v)| *v)));
    }
    f.push(r.events.len().to_string());
    for k in 0..events {
        match r.events.get(k) {
            Some(e) => {
                f.push(join(e.units.iter().map(|u| u.to_string()).collect()));
                f.push(num(Some(e.start)));
                f.push(num(e.end));
                f.push(join(e.signals.iter().map(|s| s.name().to_string()).collect()));
                f.push(join(e.values.iter().map(|v| format!("{v:?}")).collect()));
            }
            None => f.extend(std::iter::repeat_n(String::new(), 5)),
        }
    }
    f.push(o.settled.to_string());
    f.push(o.segments.to_string());
    f.push(o.segments_settled.to_string());
    for v in [o.rms, o.peak, o.last, o.worst_tail_ratio, o.max_settling_time_s] {
        f.push(num(v));
    }
    for v in [o.saturation_fraction, o.limit_fraction, o.force_error_rms] {
        f.push(num(v));
    }
    f.push(o.solver_fallbacks.map_or_else(String::new, |v| v.to_string()));
    f.push(o.estimates_inside_boxes.map_or_else(String::new, |v| v.to_string()));
    f.push(o.error.clone().unwrap_or_default());
    f
}

/// `runs.csv`: a header and one line per row (see [`csv_columns`]).
pub fn runs_csv(rows: &[Row], events: usize, parameters: &[String]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    // (writing into memory cannot fail)
    w.write_record(csv_columns(events, parameters)).expect("in memory");
    for r in rows {
        w.write_record(fields(r, events, parameters)).expect("in memory");
    }
    w.into_inner().expect("in memory")
}
