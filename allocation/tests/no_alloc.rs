//! The fast paths allocate nothing: once an allocator is built, a solve that takes the closed
//! form or the active-set path makes no heap allocation (counted by a global allocator), on
//! attainable, bounded and unattainable problems and from warm and cold starts.

mod common;
#[path = "support/counting_alloc.rs"]
mod counting_alloc;

use afc_allocation::{RowState, SolvePath, SolverChoice};
use common::{allocator, draw, Rng, KINDS};
use counting_alloc::allocations;

#[test]
fn closed_form_and_active_set_solves_do_not_allocate() {
    let mut rng = Rng(99);
    let mut paths = [0usize; 2];
    for case in 0..600 {
        let p = draw(&mut rng, KINDS[case % 3]);
        let mut qp = allocator(&p, SolverChoice::Auto);
        for start in 0..3 {
            // cold, then warm from its own answer, then warm from a random set
            if start == 2 {
                let rows: Vec<RowState> = (0..p.w.len())
                    .map(|_| [RowState::Free, RowState::AtLower, RowState::AtUpper][rng.index(3)])
                    .collect();
                qp.set_warm_start(&rows, rng.chance(2)).unwrap();
            }
            let before = allocations();
            let path = qp.solve().unwrap().path;
            let made = allocations() - before;
            match path {
                SolvePath::ClosedForm => paths[0] += 1,
                SolvePath::ActiveSet => paths[1] += 1,
                _ => continue,
            }
            assert_eq!(made, 0, "case {case}, start {start}: a {path:?} solve made {made} allocations");
        }
    }
    assert!(paths[0] > 300 && paths[1] > 1000, "paths {paths:?}");
}
