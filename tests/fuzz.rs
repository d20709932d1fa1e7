//! Property tests of the scenario loader (proptest, fixed seed; `AFC_PROPTEST_SEED` picks
//! another):
//!
//! * every built-in scenario, and every valid numeric perturbation of one, round-trips: its
//!   TOML serialized again (`toml::to_string` of the parsed document) parses to the same
//!   validated configuration;
//! * random byte-level mutations (flips, insertions, deletions, duplications, truncation) and
//!   structural mutations (keys removed or added, values of another type, extreme numbers,
//!   deep nesting, values swapped) of real scenarios never panic: each gives a located
//!   `ScenarioError` (the CLI's exit 2) or a scenario that builds and runs (a few steps, in
//!   both allocation modes) to a typed result.
//!
//! Each property prints how many cases ran and how they ended.

use afc::record::{RecordError, Recorder, RunInfo, StepView};
use afc::scenario::{self, AllocationMode, Overrides, Scenario};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};
use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, Ordering};

/// Real scenarios small enough to build and step quickly (ch. 8's banks of up to 299
/// patterns are left out: building them is the slow part, and their tables are the same).
const BASES: [&str; 6] = [
    "ch4_lock_in_place_limited",
    "ch5_two_failures_tuned_limited",
    "ch6_lock_in_place_rate_limited",
    "ch6_square_wave_basis",
    "ch7_constant_failure_limited",
    "ch6_payload_change",
];

fn base(i: usize) -> &'static str {
    let name = BASES[i % BASES.len()];
    scenario::builtin::find(name).unwrap_or_else(|| panic!("built-in {name}"))
}

fn seed() -> RngSeed {
    RngSeed::Fixed(
        std::env::var("AFC_PROPTEST_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0xAFC9),
    )
}

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(Config {
        cases,
        failure_persistence: None,
        rng_seed: seed(),
        max_shrink_iters: 200,
        ..Config::default()
    })
}

/// Stops a run after `steps` steps through the flag `run_until` checks.
struct StopAfter<'a> {
    steps: u64,
    flag: &'a AtomicBool,
}

impl Recorder for StopAfter<'_> {
    fn begin(&mut self, _: &RunInfo) -> Result<(), RecordError> {
        Ok(())
    }
    fn step(&mut self, v: &StepView<'_>) -> Result<(), RecordError> {
        if v.step + 1 >= self.steps {
            self.flag.store(true, Ordering::Relaxed);
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), RecordError> {
        Ok(())
    }
}

#[derive(Default, Debug)]
struct Tally {
    cases: u64,
    rejected: u64,
    /// runs (one per allocation mode) that built and stepped
    built_and_ran: u64,
    build_rejected: u64,
    /// cases that built and stepped in at least one mode
    reached_simulator: u64,
}

impl Tally {
    /// Asserts that some mutants were rejected and that at least the share `floor` of all
    /// `mutants` reached the simulator, so that both halves of the property were exercised
    /// on many mutants.
    fn assert_reached_simulator(&self, mutants: u32, floor: f64) {
        assert!(self.rejected > 0, "no mutant was rejected: {self:?}");
        assert!(
            self.reached_simulator as f64 >= floor * f64::from(mutants),
            "{} of {mutants} mutants reached the simulator, fewer than the share {floor}: {self:?}",
            self.reached_simulator,
        );
    }
}

/// Loads `text` the way the CLI does; a rejection must be a located error naming the file and
/// a position inside the text; an accepted scenario must build and run a few steps in both
/// modes to a typed result.
fn load_and_run(text: &str, tally: &mut Tally) -> Result<(), TestCaseError> {
    tally.cases += 1;
    match scenario::parse("fuzz", "fuzz.toml", text) {
        Err(e) => {
            tally.rejected += 1;
            let lines = text.lines().count().max(1);
            prop_assert!(e.line >= 1 && e.line <= lines + 1, "line {} of {lines}: {e}", e.line);
            prop_assert!(e.column >= 1, "{e}");
            let shown = e.to_string();
            prop_assert!(shown.starts_with(&format!("fuzz.toml:{}:{}: ", e.line, e.column)), "{shown}");
            prop_assert!(!e.message.is_empty() && !shown.contains('\n'), "{shown:?}");
            Ok(())
        }
        Ok(sc) => run_a_few_steps(&sc, tally),
    }
}

fn run_a_few_steps(sc: &Scenario, tally: &mut Tally) -> Result<(), TestCaseError> {
    let mut ran = false;
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let ov = Overrides {
            allocation: Some(mode),
            solver: None,
        };
        let mut built = match sc.build(ov) {
            Ok(b) => b,
            Err(e) => {
                tally.build_rejected += 1;
                prop_assert!(e.line >= 1, "{e}");
                continue;
            }
        };
        // (a run the loader accepted may have up to 1e8 steps; the loop reserves per-step
        // storage up front, so keep the fuzzed ones to what a test should allocate)
        if sc.config().timing.steps() > 2_000_000 {
            continue;
        }
        let flag = AtomicBool::new(false);
        let mut stop = StopAfter { steps: 20, flag: &flag };
        // any typed outcome is a valid run: completed, interrupted after 20 steps, diverged,
        // stopped by the plant or the bank
        let _ = built.simulation.run_until(&built.info, &mut [&mut built.metrics, &mut stop], &flag);
        tally.built_and_ran += 1;
        ran = true;
    }
    tally.reached_simulator += u64::from(ran);
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Round trip

/// The validated configuration, as comparable text.
fn config_of(text: &str) -> Result<String, String> {
    scenario::parse("rt", "rt.toml", text)
        .map(|s| format!("{:?}", s.config()))
        .map_err(|e| e.to_string())
}

fn reserialized(text: &str) -> String {
    let doc: toml::Table = toml::from_str(text).expect("a valid scenario is valid TOML");
    toml::to_string(&doc).expect("a TOML document serializes")
}

#[test]
fn every_built_in_scenario_round_trips_through_serialize_and_parse() {
    for (name, text) in scenario::builtin::SCENARIOS {
        let original = config_of(text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let again = reserialized(text);
        assert_eq!(config_of(&again).as_ref(), Ok(&original), "{name}: round trip\n{again}");
    }
}

/// Paths of the float leaves of a document.
fn float_paths(v: &toml::Value, path: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    match v {
        toml::Value::Float(_) => out.push(path.clone()),
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(Seg::Index(i));
                float_paths(x, path, out);
                path.pop();
            }
        }
        toml::Value::Table(t) => {
            for (k, x) in t {
                path.push(Seg::Key(k.clone()));
                float_paths(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Seg {
    Key(String),
    Index(usize),
}

fn at_path<'a>(v: &'a mut toml::Value, path: &[Seg]) -> Option<&'a mut toml::Value> {
    let mut cur = v;
    for s in path {
        cur = match (s, cur) {
            (Seg::Key(k), toml::Value::Table(t)) => t.get_mut(k)?,
            (Seg::Index(i), toml::Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

const ROUND_TRIP_CASES: u32 = 1000;

#[test]
fn valid_perturbed_scenarios_round_trip_through_serialize_and_parse() {
    let mut runner = runner(ROUND_TRIP_CASES);
    let (cases, valid) = (Cell::new(0u64), Cell::new(0u64));
    let strategy = (0..BASES.len(), prop::collection::vec((any::<u32>(), 0.5f64..2.0), 1..4));
    runner
        .run(&strategy, |(b, edits)| {
            cases.set(cases.get() + 1);
            let mut doc = toml::Value::Table(toml::from_str(base(b)).unwrap());
            let mut paths = Vec::new();
            float_paths(&doc, &mut Vec::new(), &mut paths);
            for (sel, factor) in &edits {
                let p = &paths[*sel as usize % paths.len()];
                if let Some(toml::Value::Float(x)) = at_path(&mut doc, p) {
                    *x *= factor;
                }
            }
            let text = toml::to_string(&doc).unwrap();
            // perturbations may break a constraint (χ(0) ≤ 1, a time inside the run, …); the
            // valid ones must round-trip
            if let Ok(config) = config_of(&text) {
                valid.set(valid.get() + 1);
                let again = reserialized(&text);
                prop_assert_eq!(config_of(&again), Ok(config), "round trip of\n{}", text);
            }
            Ok(())
        })
        .unwrap();
    let (cases, valid) = (cases.get(), valid.get());
    eprintln!("round trip: {cases} cases, {valid} valid scenarios round-tripped");
    assert_eq!(cases, u64::from(ROUND_TRIP_CASES));
    assert!(
        valid * 3 >= cases,
        "too few valid perturbations ({valid} of {cases}) for the property to mean much"
    );
}

// ---------------------------------------------------------------------------------------
// Byte-level mutations

const BYTE_CASES: u32 = 4000;
/// The share of the byte-level mutants that must reach the simulator: 138 of 4 000 (3.5 %)
/// do with the fixed seed (a third are not UTF-8, and most of the rest are rejected by the
/// loader). The floor is about half of that, so another seed or a small change of the
/// mutations passes, while a loader that came to reject nearly every mutant, or mutants
/// that stopped reaching the run, would fail.
const BYTE_MUTANTS_RUN: f64 = 0.015;

#[derive(Debug, Clone)]
enum ByteOp {
    Flip(u32, u8),
    Insert(u32, u8),
    Delete(u32, u16),
    Duplicate(u32, u16),
    Truncate(u32),
}

fn byte_op() -> impl Strategy<Value = ByteOp> {
    prop_oneof![
        (any::<u32>(), any::<u8>()).prop_map(|(p, b)| ByteOp::Flip(p, b)),
        (
            any::<u32>(),
            prop_oneof![any::<u8>(), Just(b'['), Just(b'"'), Just(b'='), Just(b'\n'), Just(b'.')]
        )
            .prop_map(|(p, b)| ByteOp::Insert(p, b)),
        (any::<u32>(), 1u16..200).prop_map(|(p, n)| ByteOp::Delete(p, n)),
        (any::<u32>(), 1u16..200).prop_map(|(p, n)| ByteOp::Duplicate(p, n)),
        any::<u32>().prop_map(ByteOp::Truncate),
    ]
}

fn apply_bytes(bytes: &mut Vec<u8>, op: &ByteOp) {
    let len = bytes.len().max(1);
    match *op {
        ByteOp::Flip(p, b) => {
            let i = p as usize % len;
            if i < bytes.len() {
                bytes[i] ^= b.max(1);
            }
        }
        ByteOp::Insert(p, b) => bytes.insert(p as usize % (bytes.len() + 1), b),
        ByteOp::Delete(p, n) => {
            let i = p as usize % len;
            let j = (i + n as usize).min(bytes.len());
            bytes.drain(i.min(bytes.len())..j);
        }
        ByteOp::Duplicate(p, n) => {
            let i = (p as usize % len).min(bytes.len());
            let j = (i + n as usize).min(bytes.len());
            let copy = bytes[i..j].to_vec();
            bytes.splice(j..j, copy);
        }
        ByteOp::Truncate(p) => bytes.truncate(p as usize % len),
    }
}

#[test]
fn byte_level_mutations_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fuzz.toml");
    let mut runner = runner(BYTE_CASES);
    let tally = RefCell::new(Tally::default());
    let not_utf8 = Cell::new(0u64);
    let strategy = (0..BASES.len(), prop::collection::vec(byte_op(), 1..8));
    runner
        .run(&strategy, |(b, ops)| {
            let mut bytes = base(b).as_bytes().to_vec();
            for op in &ops {
                apply_bytes(&mut bytes, op);
            }
            match String::from_utf8(bytes) {
                Ok(text) => load_and_run(&text, &mut tally.borrow_mut()),
                Err(e) => {
                    // through the file, as the CLI reads it: one error naming the file
                    not_utf8.set(not_utf8.get() + 1);
                    std::fs::write(&path, e.as_bytes()).unwrap();
                    let err = scenario::load(&path).unwrap_err();
                    prop_assert!(err.to_string().contains("cannot read"), "{}", err);
                    prop_assert!(err.to_string().starts_with(&path.display().to_string()), "{}", err);
                    Ok(())
                }
            }
        })
        .unwrap();
    let (tally, not_utf8) = (tally.into_inner(), not_utf8.get());
    eprintln!("byte mutations: {BYTE_CASES} cases: {not_utf8} not UTF-8, {tally:?}");
    tally.assert_reached_simulator(BYTE_CASES, BYTE_MUTANTS_RUN);
}

// ---------------------------------------------------------------------------------------
// Structural mutations

const STRUCTURE_CASES: u32 = 4000;
/// The share of the structural mutants that must reach the simulator: 210 of 4 000 (5.3 %)
/// do with the fixed seed (most mutations break a key or a type the loader checks). The
/// floor is about half of that, for the reason given at [`BYTE_MUTANTS_RUN`].
const STRUCTURE_MUTANTS_RUN: f64 = 0.025;

#[derive(Debug, Clone)]
enum TreeOp {
    /// remove the entry at the path
    Remove(u32),
    /// replace the value at the path with another
    Replace(u32, Replacement),
    /// wrap the value at the path in `depth` arrays or inline tables
    Nest(u32, u8, bool),
    /// swap two values
    Swap(u32, u32),
    /// add an unknown key to the table at the path
    AddKey(u32),
}

#[derive(Debug, Clone)]
enum Replacement {
    Float(f64),
    Int(i64),
    Text(String),
    Bool(bool),
    EmptyArray,
    EmptyTable,
    Array(Vec<f64>),
}

fn replacement() -> impl Strategy<Value = Replacement> {
    prop_oneof![
        prop_oneof![
            Just(0.0),
            Just(-1.0),
            Just(1e308),
            Just(-1e308),
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(5e-324),
            any::<f64>()
        ]
        .prop_map(Replacement::Float),
        prop_oneof![
            Just(0i64),
            Just(-1),
            Just(i64::MAX),
            Just(i64::MIN),
            Just(1_000_000_000),
            any::<i64>()
        ]
        .prop_map(Replacement::Int),
        prop_oneof![
            Just(String::new()),
            Just("qp".to_string()),
            Just("platform_ch4".to_string()),
            "[a-z_]{0,12}"
        ]
        .prop_map(Replacement::Text),
        any::<bool>().prop_map(Replacement::Bool),
        Just(Replacement::EmptyArray),
        Just(Replacement::EmptyTable),
        prop::collection::vec(-1e3f64..1e3, 0..20).prop_map(Replacement::Array),
    ]
}

fn tree_op() -> impl Strategy<Value = TreeOp> {
    prop_oneof![
        any::<u32>().prop_map(TreeOp::Remove),
        (any::<u32>(), replacement()).prop_map(|(p, r)| TreeOp::Replace(p, r)),
        (any::<u32>(), 1u8..=120, any::<bool>()).prop_map(|(p, d, t)| TreeOp::Nest(p, d, t)),
        (any::<u32>(), any::<u32>()).prop_map(|(a, b)| TreeOp::Swap(a, b)),
        any::<u32>().prop_map(TreeOp::AddKey),
    ]
}

/// Every path in the document (the root excluded).
fn all_paths(v: &toml::Value, path: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    match v {
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(Seg::Index(i));
                out.push(path.clone());
                all_paths(x, path, out);
                path.pop();
            }
        }
        toml::Value::Table(t) => {
            for (k, x) in t {
                path.push(Seg::Key(k.clone()));
                out.push(path.clone());
                all_paths(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn value_of(r: &Replacement) -> toml::Value {
    match r {
        Replacement::Float(x) => toml::Value::Float(*x),
        Replacement::Int(i) => toml::Value::Integer(*i),
        Replacement::Text(s) => toml::Value::String(s.clone()),
        Replacement::Bool(b) => toml::Value::Boolean(*b),
        Replacement::EmptyArray => toml::Value::Array(Vec::new()),
        Replacement::EmptyTable => toml::Value::Table(toml::Table::new()),
        Replacement::Array(v) => toml::Value::Array(v.iter().map(|&x| toml::Value::Float(x)).collect()),
    }
}

fn apply_tree(doc: &mut toml::Value, op: &TreeOp) {
    let mut paths = Vec::new();
    all_paths(doc, &mut Vec::new(), &mut paths);
    if paths.is_empty() {
        return;
    }
    let pick = |sel: u32| paths[sel as usize % paths.len()].clone();
    match op {
        TreeOp::Remove(sel) => {
            let p = pick(*sel);
            let (last, parent) = p.split_last().unwrap();
            match (at_path(doc, parent), last) {
                (Some(toml::Value::Table(t)), Seg::Key(k)) => {
                    t.remove(k);
                }
                (Some(toml::Value::Array(a)), Seg::Index(i)) => {
                    a.remove(*i);
                }
                _ => {}
            }
        }
        TreeOp::Replace(sel, r) => {
            if let Some(v) = at_path(doc, &pick(*sel)) {
                *v = value_of(r);
            }
        }
        TreeOp::Nest(sel, depth, table) => {
            if let Some(v) = at_path(doc, &pick(*sel)) {
                let mut x = std::mem::replace(v, toml::Value::Boolean(false));
                for _ in 0..*depth {
                    x = if *table {
                        let mut t = toml::Table::new();
                        t.insert("kind".into(), x);
                        toml::Value::Table(t)
                    } else {
                        toml::Value::Array(vec![x])
                    };
                }
                *v = x;
            }
        }
        TreeOp::Swap(a, b) => {
            let (pa, pb) = (pick(*a), pick(*b));
            // not a value into its own subtree
            if pa.starts_with(&pb) || pb.starts_with(&pa) {
                return;
            }
            let va = at_path(doc, &pa).map(|v| std::mem::replace(v, toml::Value::Boolean(false)));
            let vb = at_path(doc, &pb).map(|v| std::mem::replace(v, toml::Value::Boolean(false)));
            if let (Some(va), Some(vb)) = (va, vb) {
                *at_path(doc, &pa).unwrap() = vb;
                *at_path(doc, &pb).unwrap() = va;
            }
        }
        TreeOp::AddKey(sel) => {
            let p = pick(*sel);
            let target = match at_path(doc, &p) {
                Some(toml::Value::Table(_)) => p,
                _ => p[..p.len() - 1].to_vec(),
            };
            if let Some(toml::Value::Table(t)) = at_path(doc, &target) {
                t.insert("seed".into(), toml::Value::Integer(42));
            } else if target.is_empty() {
                if let toml::Value::Table(t) = doc {
                    t.insert("seed".into(), toml::Value::Integer(42));
                }
            }
        }
    }
}

#[test]
fn structural_mutations_never_panic() {
    let mut runner = runner(STRUCTURE_CASES);
    let tally = RefCell::new(Tally::default());
    let unserializable = Cell::new(0u64);
    let strategy = (0..BASES.len(), prop::collection::vec(tree_op(), 1..5));
    runner
        .run(&strategy, |(b, ops)| {
            let mut doc = toml::Value::Table(toml::from_str(base(b)).unwrap());
            for op in &ops {
                apply_tree(&mut doc, op);
            }
            // (a table inside an array after a plain value, say, has no TOML form)
            let Ok(text) = toml::to_string(&doc) else {
                unserializable.set(unserializable.get() + 1);
                return Ok(());
            };
            load_and_run(&text, &mut tally.borrow_mut())
        })
        .unwrap();
    let (tally, unserializable) = (tally.into_inner(), unserializable.get());
    eprintln!("structural mutations: {STRUCTURE_CASES} cases: {unserializable} without a TOML form, {tally:?}");
    tally.assert_reached_simulator(STRUCTURE_CASES, STRUCTURE_MUTANTS_RUN);
}
