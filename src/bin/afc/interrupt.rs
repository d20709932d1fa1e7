//! Interruption: SIGINT or SIGTERM asks every running simulation to stop at its next step
//! boundary; a second one exits at once.
//!
//! The flag is one process-wide [`AtomicBool`]. [`install`] starts a small thread that
//! receives the signals (through `signal-hook`'s self-pipe, so nothing runs in signal-handler
//! context):
//!
//! * the **first** signal sets the flag and says so on stderr. [`Simulation::run_until`] loads it
//!   (one relaxed atomic load) at the end of every control step and, when set, stops: every
//!   recorder finishes what it has (the MCAP, SVG and CSV are complete up to that step) and
//!   the run returns [`SimError::Interrupted`] with the time reached. The CLI prints the
//!   summary so far, marked interrupted, and exits with code 130. `compare` and campaigns
//!   stop all their runs, since they share the flag.
//! * the **second** signal removes every temporary output file this process has open
//!   ([`afc::record::remove_temp_files`]) and exits with code 130 at once, without waiting
//!   for the recorders. The same signal again within [`REPEAT_WINDOW`] of the first is the same
//!   request, not a second one: GNU `timeout` sends its signal to the command and then to the
//!   command's process group, so the command receives it twice, microseconds apart (and
//!   whether the two merge into one pending signal depends on scheduling).
//!
//! SIGTERM is treated like SIGINT (also exit code 130), so `timeout` and process managers get
//! the same graceful stop.
//!
//! The flag is the binary's: every run gets it through `RunOptions::stop_flag`, and campaigns
//! through their `stop` parameter; the library itself reads no process-wide flag.
//!
//! [`Simulation::run_until`]: afc::sim::Simulation::run_until
//! [`SimError::Interrupted`]: afc::sim::SimError::Interrupted

use std::sync::atomic::{AtomicBool, Ordering};

/// A repeat of the first signal within this time is taken as the same request.
pub const REPEAT_WINDOW: std::time::Duration = std::time::Duration::from_millis(100);

/// The exit code of an interrupted run (128 + SIGINT).
pub const EXIT_CODE: u8 = 130;

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// The process-wide stop flag the simulation loop checks.
pub fn flag() -> &'static AtomicBool {
    &REQUESTED
}

/// Starts the signal thread (see the [module docs](self)). Call once, before any run.
#[cfg(unix)]
pub fn install() -> std::io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    use signal_hook::iterator::Signals;
    let mut signals = Signals::new([SIGINT, SIGTERM])?;
    std::thread::Builder::new().name("afc-signals".into()).spawn(move || {
        let mut first: Option<(i32, std::time::Instant)> = None;
        for signal in signals.forever() {
            let name = if signal == SIGTERM { "SIGTERM" } else { "SIGINT" };
            if let Some((s, at)) = first {
                if s == signal && at.elapsed() < REPEAT_WINDOW {
                    continue;
                }
            }
            first.get_or_insert((signal, std::time::Instant::now()));
            if REQUESTED.swap(true, Ordering::SeqCst) {
                let removed = afc::record::remove_temp_files();
                eprintln!("afc: second {name}: exiting at once (removed {removed} temporary file(s))");
                std::process::exit(i32::from(EXIT_CODE));
            }
            eprintln!("afc: {name}: stopping at the next step and finishing the outputs (again to exit at once)");
        }
    })?;
    Ok(())
}

/// Without unix signals, only Ctrl-C's default handling exists: nothing to install.
#[cfg(not(unix))]
pub fn install() -> std::io::Result<()> {
    Ok(())
}
