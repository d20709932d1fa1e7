//! Allocate a demanded force over redundant actuators with `afc-allocation` alone:
//! `cargo run --release -p afc-allocation --example allocate`.
//!
//! Three actuators deliver a planar force `d = B u`; actuator 3 is limited to ±1. The
//! weighted pseudo-inverse would ask it for more, so the QP
//! `min ½ uᵀWu  s.t.  B u = d,  lo ≤ u ≤ hi` pins it at its limit and re-distributes the rest.

use afc_allocation::{Bounds, QpAllocator, QpSettings, RowState, SolverChoice};
use nalgebra::{dmatrix, dvector, DVector};

fn main() -> Result<(), afc_allocation::AllocError> {
    let b = dmatrix![1.0, 0.0, 1.0;
                     0.0, 1.0, 1.0];
    let weights = dvector![1.0, 1.0, 1.0];
    let bounds = Bounds {
        lower: dvector![f64::NEG_INFINITY, f64::NEG_INFINITY, -1.0],
        upper: dvector![f64::INFINITY, f64::INFINITY, 1.0],
    };
    let d = dvector![3.0, 3.0];
    let settings = QpSettings {
        solver: SolverChoice::Auto,
        ..QpSettings::default()
    };
    let mut qp = QpAllocator::new(2, weights, &bounds, settings)?;
    qp.b.copy_from(&b);
    qp.demand.copy_from(&d);
    qp.bounds = bounds;
    let solution = qp.solve()?;
    let (u, path) = (solution.u.clone(), solution.path);
    let delivered: DVector<f64> = &b * &u;
    println!("u = {:?}", u.as_slice());
    println!("B u = {:?} (demanded {:?})", delivered.as_slice(), d.as_slice());
    println!("path {path:?}, active rows {:?}", qp.active_rows());
    assert!((delivered - d).norm() < 1e-9, "the demand is attainable, so it is met");
    assert!(u[2] <= 1.0 + 1e-12, "the limit holds");
    assert!(qp.active_rows()[2] != RowState::Free, "the limited actuator is at its bound");
    Ok(())
}
