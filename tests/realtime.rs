//! The inner loop is real-time code: once a run has started, a control step allocates nothing.
//! Checked by counting this thread's heap allocations: a run of 2N steps must allocate exactly
//! as much as a run of N steps (setup and teardown are the same, so any per-step allocation
//! shows up as a difference).

use crate::common::scenario;
use afc::scenario::{AllocationMode, Overrides, SolverChoice};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

pub(crate) fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

/// Allocations made inside `Simulation::run` (metrics recorder attached) for a run of
/// `duration` seconds, the number of Clarabel solves in it, and the steps at which an
/// allocation had a row at a bound.
fn run_allocations(name: &str, duration: &str, ov: Overrides) -> (i64, i64, i64) {
    // both failure events inside the window, so failure and recovery steps are counted too
    let sc = scenario(
        name,
        &[
            ("duration = 200.0", duration),
            ("end = 100.0", "end = 51.0"),
            ("start = 150.0", "start = 51.5"),
        ],
    );
    let mut built = sc.build(ov).unwrap();
    let mut bounded = BoundedSteps(0);
    let before = allocations();
    built.simulation.run(&built.info, &mut [&mut built.metrics, &mut bounded]).unwrap();
    let made = allocations() - before;
    (made as i64, built.metrics.summary(Vec::new()).clarabel_solves as i64, bounded.0)
}

/// Counts the steps at which some compensator's allocation has a row at a bound.
struct BoundedSteps(i64);

impl afc::record::Recorder for BoundedSteps {
    fn begin(&mut self, _: &afc::record::RunInfo) -> Result<(), afc::record::RecordError> {
        Ok(())
    }
    fn step(&mut self, v: &afc::record::StepView<'_>) -> Result<(), afc::record::RecordError> {
        if v.patterns
            .iter()
            .any(|p| p.rows.iter().any(|r| *r != afc_allocation::RowState::Free))
        {
            self.0 += 1;
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), afc::record::RecordError> {
        Ok(())
    }
}

/// (extra allocations, extra Clarabel solves, extra steps with a row at a bound) of 2000 more steps.
fn per_step_allocations(name: &str, ov: Overrides) -> (i64, i64, i64) {
    let short = run_allocations(name, "duration = 52.0", ov);
    let long = run_allocations(name, "duration = 54.0", ov);
    (long.0 - short.0, long.1 - short.1, long.2 - short.2)
}

#[test]
fn fixed_allocation_steps_do_not_allocate() {
    for name in ["ch6_lock_in_place_limited", "ch4_lock_in_place", "ch7_constant_failure"] {
        let (d, _, _) = per_step_allocations(
            name,
            Overrides {
                allocation: Some(AllocationMode::Fixed),
                solver: None,
            },
        );
        assert_eq!(d, 0, "{name}: 2000 extra fixed-allocation steps made {d} allocations");
    }
}

#[test]
fn qp_closed_form_steps_do_not_allocate() {
    // no limits: every solve takes the closed-form path
    for name in ["ch6_lock_in_place", "ch4_lock_in_place", "ch7_constant_failure"] {
        let (d, solves, _) = per_step_allocations(
            name,
            Overrides {
                allocation: Some(AllocationMode::Qp),
                solver: None,
            },
        );
        assert_eq!(solves, 0);
        assert_eq!(d, 0, "{name}: 2000 extra QP steps made {d} allocations");
    }
}

/// Clarabel 0.11 itself makes a small, fixed number of heap allocations inside every
/// `solve()` (its timers); measured here on a standalone allocator, both stages.
fn clarabel_allocations_per_solve() -> i64 {
    use afc_allocation::{Bounds, QpAllocator, QpSettings};
    use nalgebra::{DMatrix, DVector};
    let bounds = Bounds {
        lower: DVector::from_element(3, -1.0),
        upper: DVector::from_element(3, 1.0),
    };
    let mut qp = QpAllocator::new(
        2,
        DVector::from_element(3, 1.0),
        &bounds,
        QpSettings {
            solver: afc_allocation::SolverChoice::Clarabel,
            ..QpSettings::default()
        },
    )
    .unwrap();
    qp.b.copy_from(&DMatrix::from_row_slice(2, 3, &[2.0, 1.0, 0.0, 0.0, 0.0, 1.0]));
    qp.bounds = bounds;
    let mut worst = 0;
    for demand in [[2.5, 0.5], [40.0, 3.0]] {
        // attainable with a bound active (stage 1), and unattainable (stages 1 and 2)
        qp.demand.copy_from_slice(&demand);
        qp.solve().unwrap();
        let before = allocations();
        for _ in 0..10 {
            qp.solve().unwrap();
        }
        worst = worst.max((allocations() - before) as i64 / 10);
    }
    worst
}

#[test]
fn qp_steps_with_active_limits_allocate_only_inside_clarabel() {
    let per_solve = clarabel_allocations_per_solve();
    assert!(per_solve <= 4, "Clarabel now allocates {per_solve} times per solve");
    // ch6 limited: around the τ1 failure at 50 s the compensators press τ2 against its limit,
    // so Clarabel runs (two persistent solvers per pattern, data updated in place)
    let qp = |solver| Overrides {
        allocation: Some(AllocationMode::Qp),
        solver: Some(solver),
    };
    // the reference solver: every solve through Clarabel, which allocates inside its solve()
    let (d, solves, _) = per_step_allocations("ch6_lock_in_place_limited", qp(SolverChoice::Clarabel));
    assert!(solves > 100, "the window must exercise Clarabel ({solves} solves)");
    assert!(
        d <= per_solve * solves,
        "{d} allocations in 2000 steps with {solves} Clarabel solves ({per_solve} each)"
    );
    // auto: the closed form and the warm-started active set answer, with bounds active on many
    // steps of the window, and nothing allocates
    let (d, solves, at_limit) = per_step_allocations("ch6_lock_in_place_limited", qp(SolverChoice::Auto));
    assert!(
        at_limit > 100,
        "the window must press actuators against their limits ({at_limit} steps)"
    );
    assert_eq!(
        d, 0,
        "auto: {d} allocations in 2000 steps ({solves} Clarabel solves, {at_limit} steps at a limit)"
    );
}

/// The helicopter's banks: 299 patterns of up to three failed joints (`ch8_full_bank_limited`,
/// the unrolled kernels for |F| = 1, 2, 3) and 42 of up to three failed legs, six joints
/// (`ch8_leg_units`, the run-time-size kernels), with the failure at 0.1 s: (extra allocations,
/// extra steps with a row at a bound) of 100 more steps after it.
fn ch8_per_step_allocations(name: &str, mode: AllocationMode) -> (i64, i64) {
    let run = |duration: &str| {
        let mut edits = vec![("start = 50.0", "start = 0.1"); 3];
        edits.push(("time = 50.0", "time = 0.1"));
        edits.push(("duration = 200.0", duration));
        let mut built = scenario(name, &edits)
            .build(Overrides {
                allocation: Some(mode),
                solver: None,
            })
            .unwrap();
        let mut bounded = BoundedSteps(0);
        let before = allocations();
        built.simulation.run(&built.info, &mut [&mut built.metrics, &mut bounded]).unwrap();
        (allocations() as i64 - before as i64, bounded.0)
    };
    let (short, long) = (run("duration = 0.2"), run("duration = 0.3"));
    (long.0 - short.0, long.1 - short.1)
}

#[test]
fn ch8_bank_steps_do_not_allocate() {
    for name in ["ch8_full_bank_limited", "ch8_leg_units"] {
        for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
            let (d, at_limit) = ch8_per_step_allocations(name, mode);
            assert_eq!(d, 0, "{name}, {mode:?}: 100 extra steps made {d} allocations");
            if name == "ch8_full_bank_limited" && mode == AllocationMode::Qp {
                assert!(
                    at_limit > 50,
                    "the window must press joints against their limits ({at_limit} steps)"
                );
            }
        }
    }
}

/// Counts the steps from `from` (s) at which the bank's total command moved by the whole rate
/// step on some actuator (the bank's rate limit on the total acted).
struct RateBound {
    prev: Vec<f64>,
    step: f64,
    from: f64,
    count: i64,
}

impl afc::record::Recorder for RateBound {
    fn begin(&mut self, _: &afc::record::RunInfo) -> Result<(), afc::record::RecordError> {
        Ok(())
    }
    fn step(&mut self, v: &afc::record::StepView<'_>) -> Result<(), afc::record::RecordError> {
        if v.t >= self.from
            && v.command
                .iter()
                .zip(&self.prev)
                .any(|(a, b)| (a - b).abs() >= self.step * (1.0 - 1e-9))
        {
            self.count += 1;
        }
        self.prev = v.command.to_vec();
        Ok(())
    }
    fn finish(&mut self) -> Result<(), afc::record::RecordError> {
        Ok(())
    }
}

/// The bank's rate limit on the total (the compensators' changes scaled back together)
/// allocates nothing: the 2000 QP steps of ch6 rate-limited over [51.6, 53.6) s, after its τ2 lock
/// (at 51.5 s here), on some of which the total moves by the whole rate step.
#[test]
fn rate_limited_qp_steps_do_not_allocate() {
    let name = "ch6_lock_in_place_rate_limited";
    let ov = Overrides {
        allocation: Some(AllocationMode::Qp),
        solver: Some(SolverChoice::Auto),
    };
    let short = run_allocations(name, "duration = 51.6", ov);
    let long = run_allocations(name, "duration = 53.6", ov);
    let (d, solves) = (long.0 - short.0, long.1 - short.1);
    assert_eq!(d, 0, "{name}: 2000 extra QP steps made {d} allocations ({solves} Clarabel solves)");
    let sc = scenario(
        name,
        &[
            ("duration = 200.0", "duration = 53.6"),
            ("end = 100.0", "end = 51.0"),
            ("start = 150.0", "start = 51.5"),
        ],
    );
    let mut built = sc.build(ov).unwrap();
    let mut rate = RateBound {
        prev: Vec::new(),
        step: 500.0 * 1e-3,
        from: 51.6,
        count: 0,
    };
    built.simulation.run(&built.info, &mut [&mut rate]).unwrap();
    assert!(rate.count > 0, "{name}: the rate never bound in the window");
}
