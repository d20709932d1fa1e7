//! Run a built-in scenario through the library's entry point and read its summary:
//! `cargo run --release --example run_scenario [SCENARIO]`.
//!
//! The same scenario runs with fixed and with QP allocation; nothing is written to disk.

use afc::{AllocationMode, RunOptions, Status};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args().nth(1).unwrap_or_else(|| "ch4_lock_in_place_limited".into());
    let scenario = afc::scenario::builtin::open(&name)?;
    for mode in [AllocationMode::Fixed, AllocationMode::Qp] {
        let report = afc::run(&scenario, RunOptions::default().allocation(mode))?;
        let s = &report.summary;
        println!(
            "{} {:>5}: {:?}, tracking rms {:.3e}, peak {:.3e}, force lost to clipping {:.3e}, {} QP solves",
            s.scenario, s.allocation, report.status, s.tracking.rms, s.tracking.peak, s.force_error_rms, s.qp_solves
        );
        if report.status != Status::Completed {
            return Err(format!("{} did not complete: {:?}", s.scenario, report.stop).into());
        }
    }
    Ok(())
}
