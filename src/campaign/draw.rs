//! Drawing one variant of a scenario from its `[sweep]` ranges.
//!
//! Draw `i` of a campaign with seed `S` uses its own generator, ChaCha8 seeded with `S` on
//! stream `i`: it depends on nothing but `(S, i)`, so the same draw comes out whichever
//! thread, shard or machine makes it. The variant is written as a complete scenario file (the
//! base file with its `[[failure]]` list replaced, the drawn `[system]` keys and scaled
//! `[limits]` substituted, `[sweep]` removed); the campaign runs exactly that text, so the
//! file reproduces the run with `afc run`. Numbers are written in Rust's shortest
//! round-trip form, so every drawn value survives the file bit for bit.

use crate::control::AllocationMode;
use crate::scenario::sweep::{SweepConfig, SweepSignal};
use crate::scenario::Scenario;
use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use toml_edit::{value, Array, ArrayOfTables, DocumentMut, InlineTable, Item, Table};

/// One drawn failure event: these units fail together at `start` and recover at `end`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrawnEvent {
    /// 1-based unit numbers (actuator numbers when every actuator is its own unit)
    pub units: Vec<usize>,
    /// failure time, s
    pub start: f64,
    /// recovery time, s; `None`: stays failed to the end of the run
    pub end: Option<f64>,
    /// per unit: `constant` or `complete`
    pub signals: Vec<SweepSignal>,
    /// per unit: the locked value (0 for a complete failure)
    pub values: Vec<f64>,
}

/// What a draw chose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Drawn {
    /// the factor on every actuator limit (lower, upper, rate); 1 without `sweep.limit_scale`
    pub limit_scale: f64,
    /// `[system]` key → value, in key order
    pub parameters: Vec<(String, f64)>,
    /// the failure events, in time order; they replace the scenario's `[[failure]]` list
    pub events: Vec<DrawnEvent>,
}

/// The generator of draw `index` of a campaign with `seed`.
pub fn generator(seed: u64, index: u64) -> ChaCha8Rng {
    let mut g = ChaCha8Rng::seed_from_u64(seed);
    g.set_stream(index);
    g
}

/// A uniform number in [0, 1) with 53 random bits.
fn uniform(g: &mut ChaCha8Rng) -> f64 {
    (g.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// One of `0..n` (n > 0).
fn pick(g: &mut ChaCha8Rng, n: usize) -> usize {
    ((uniform(g) * n as f64) as usize).min(n - 1)
}

/// Draws variant `index`. The order in which numbers are taken from the generator is fixed:
/// event count, limit scale, parameters (key order), first start, then per event the
/// pattern, per unit the signal kind and value, and the recovery.
pub fn draw(sw: &SweepConfig, duration: f64, seed: u64, index: u64) -> Drawn {
    let mut g = generator(seed, index);
    let (lo, hi) = sw.events;
    let count = lo + pick(&mut g, hi - lo + 1);
    let limit_scale = sw.limit_scale.at(uniform(&mut g));
    let parameters = sw.parameters.iter().map(|(k, r)| (k.clone(), r.at(uniform(&mut g)))).collect();
    let mut t = sw.start.at(uniform(&mut g));
    let mut events = Vec::new();
    for e in 0..count {
        if t >= duration {
            break;
        }
        let pattern = &sw.patterns[pick(&mut g, sw.patterns.len())];
        let mut signals = Vec::with_capacity(pattern.len());
        let mut values = Vec::with_capacity(pattern.len());
        for _ in pattern {
            let kind = sw.signals[pick(&mut g, sw.signals.len())];
            let v = sw.value.at(uniform(&mut g));
            signals.push(kind);
            values.push(if kind == SweepSignal::Constant { v } else { 0.0 });
        }
        let permanent = e + 1 == count && uniform(&mut g) < sw.permanent_last;
        let end = (!permanent).then(|| t + sw.length.at(uniform(&mut g)));
        events.push(DrawnEvent {
            units: pattern.iter().map(|u| u + 1).collect(),
            start: t,
            end,
            signals,
            values,
        });
        match end {
            Some(end) => t = end + sw.gap.at(uniform(&mut g)),
            None => break,
        }
    }
    Drawn {
        limit_scale,
        parameters,
        events,
    }
}

fn float_array(v: impl IntoIterator<Item = f64>) -> Array {
    v.into_iter().collect()
}

/// Every limit the file gives (`[limits]` lower, upper, rate) multiplied by `scale`.
fn scale_limits(doc: &mut DocumentMut, base: &Scenario, scale: f64) {
    if scale == 1.0 {
        return;
    }
    let limits = &base.config().limits;
    if let Some(t) = doc.get_mut("limits").and_then(Item::as_table_like_mut) {
        for (key, list) in [("lower", &limits.lower), ("upper", &limits.upper), ("rate", &limits.rate)] {
            if t.contains_key(key) {
                t.insert(key, value(float_array(list.iter().map(|x| x * scale))));
            }
        }
    }
}

/// The scenario file `base` with every actuator limit scaled by `scale` (its failures kept,
/// `[sweep]` removed), for a limit sweep.
pub fn scaled_text(base: &Scenario, scale: f64, note: &str) -> String {
    let mut doc: DocumentMut = base.text().parse().expect("a validated scenario is valid TOML");
    doc.remove("sweep");
    scale_limits(&mut doc, base, scale);
    format!("# {note}\n{doc}")
}

/// The scenario file of a variant: `base` with the drawn failures, parameters and limit scale
/// substituted and `[sweep]` removed; with `mode`, `[allocation] mode` set to it. `note` is
/// written as a comment at the top.
pub fn variant_text(base: &Scenario, drawn: &Drawn, mode: Option<AllocationMode>, note: &str) -> String {
    let mut doc: DocumentMut = base.text().parse().expect("a validated scenario is valid TOML");
    doc.remove("sweep");
    if let Some(Item::Value(d)) = doc.get_mut("description") {
        if let Some(s) = d.as_str() {
            *d = format!("{s} [{note}]").into();
        }
    }
    if !drawn.parameters.is_empty() {
        let system = doc["system"].as_table_mut().expect("a validated scenario has [system]");
        for (k, v) in &drawn.parameters {
            system[k.as_str()] = value(*v);
        }
    }
    scale_limits(&mut doc, base, drawn.limit_scale);
    if let Some(mode) = mode {
        if !doc.contains_key("allocation") {
            doc["allocation"] = Item::Table(Table::new());
        }
        doc["allocation"]["mode"] = value(mode.name());
    }
    let singletons = base.config().schedule.units.len() == base.config().limits.lower.len();
    let mut failures = ArrayOfTables::new();
    for e in &drawn.events {
        for (k, &u) in e.units.iter().enumerate() {
            let mut t = Table::new();
            t[if singletons { "actuator" } else { "unit" }] = value(u as i64);
            t["start"] = value(e.start);
            if let Some(end) = e.end {
                t["end"] = value(end);
            }
            let mut signal = InlineTable::new();
            signal.insert("kind", e.signals[k].name().into());
            if e.signals[k] == SweepSignal::Constant {
                signal.insert("value", e.values[k].into());
            }
            t["signal"] = value(signal);
            failures.push(t);
        }
    }
    doc.remove("failure");
    // (before [simulation] in the output: tables keep their position, new ones go last)
    if !failures.is_empty() {
        doc.insert("failure", Item::ArrayOfTables(failures));
    }
    format!("# {note}\n{doc}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::sweep::Range;

    fn config() -> SweepConfig {
        SweepConfig {
            events: (1, 3),
            max_units: 2,
            start: Range { lo: 10.0, hi: 20.0 },
            length: Range { lo: 5.0, hi: 8.0 },
            gap: Range { lo: 1.0, hi: 2.0 },
            permanent_last: 0.5,
            signals: vec![SweepSignal::Constant, SweepSignal::Complete],
            value: Range { lo: -3.0, hi: 3.0 },
            limit_scale: Range { lo: 0.5, hi: 1.5 },
            parameters: vec![("m_p".into(), Range { lo: 8.0, hi: 12.0 })],
            patterns: vec![vec![0], vec![1], vec![0, 2]],
        }
    }

    #[test]
    fn a_draw_depends_only_on_seed_and_index() {
        let c = config();
        let a: Vec<Drawn> = (0..50).map(|i| draw(&c, 100.0, 7, i)).collect();
        // in another order: the same draws
        for i in (0..50).rev() {
            assert_eq!(draw(&c, 100.0, 7, i), a[i as usize]);
        }
        assert_ne!(a[0], a[1], "another index, another draw");
        assert_ne!(draw(&c, 100.0, 8, 0), a[0], "another seed, another draw");
    }

    #[test]
    fn draws_stay_in_their_ranges_and_events_follow_each_other() {
        let c = config();
        let mut counts = [0usize; 4];
        let mut permanent = 0;
        for i in 0..400 {
            let d = draw(&c, 60.0, 1, i);
            assert!((0.5..1.5).contains(&d.limit_scale));
            assert!((8.0..12.0).contains(&d.parameters[0].1));
            counts[d.events.len()] += 1;
            let mut prev_end = None;
            for (k, e) in d.events.iter().enumerate() {
                assert!(e.start < 60.0, "no event starts after the run");
                assert!(c.patterns.iter().any(|p| p.iter().map(|u| u + 1).collect::<Vec<_>>() == e.units));
                if k == 0 {
                    assert!((10.0..20.0).contains(&e.start));
                }
                if let Some(p) = prev_end {
                    let gap: f64 = e.start - p;
                    assert!((1.0..2.0 + 1e-9).contains(&gap), "{gap}");
                }
                match e.end {
                    Some(end) => assert!((5.0..8.0 + 1e-9).contains(&(end - e.start))),
                    None => {
                        assert_eq!(k + 1, d.events.len(), "only the last event stays failed");
                        permanent += 1;
                    }
                }
                for (s, v) in e.signals.iter().zip(&e.values) {
                    match s {
                        SweepSignal::Constant => assert!((-3.0..3.0).contains(v)),
                        SweepSignal::Complete => assert_eq!(*v, 0.0),
                    }
                }
                prev_end = e.end;
            }
        }
        assert!(counts[1] > 0 && counts[2] > 0 && counts[3] > 0, "{counts:?}");
        assert!(permanent > 50 && permanent < 350, "{permanent}");
    }
}
