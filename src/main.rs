//! `afc` — run, compare and list adaptive failure-compensation scenarios.
//!
//! Exit codes: 0 success, 2 bad input (scenario or command line), 1 a run failed.

use afc::metrics::Summary;
use afc::progress::Progress;
use afc::record::csv::CsvRecorder;
use afc::record::mcap::McapRecorder;
use afc::record::plot::read_trace;
use afc::record::svg::compare_figure;
use afc::record::svg::SvgPlotRecorder;
use afc::record::Recorder;
use afc::scenario::{self, builtin, AllocationMode, Overrides, Scenario, ScenarioError, SolverChoice};
use afc::sim::SimError;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "afc",
    version,
    about = "Adaptive actuator-failure compensation for redundant robots: fixed vs QP allocation"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

/// What `run` and `compare` share.
#[derive(clap::Args)]
struct RunArgs {
    /// scenario file, or the name of a built-in scenario (see `afc list`)
    scenario: String,
    /// `clarabel`: every QP solve through Clarabel (no closed-form shortcut)
    #[arg(long, value_enum)]
    solver: Option<SolverChoice>,
    /// output directory (default runs/<scenario>/)
    #[arg(long)]
    out: Option<PathBuf>,
    /// print the summary as JSON on stdout (the table goes to stderr)
    #[arg(long)]
    json: bool,
    /// also write the trajectory as CSV (<out>/<allocation>.csv)
    #[arg(long)]
    csv: bool,
    /// no progress bar (one is shown on a terminal for runs longer than about a second)
    #[arg(long)]
    quiet: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Run one scenario: metrics table, MCAP log and plot, optional JSON summary.
    Run {
        #[command(flatten)]
        args: RunArgs,
        /// override the scenario's allocation mode
        #[arg(long, value_enum)]
        allocation: Option<AllocationMode>,
    },
    /// Run a scenario with fixed and with QP allocation and show them side by side
    /// (JSON: {"fixed": <summary>, "qp": <summary>}).
    Compare {
        #[command(flatten)]
        args: RunArgs,
    },
    /// List the built-in scenarios (and any others in ./scenarios).
    List,
    /// Fault-injection campaign: draw variants from the scenario's [sweep] table and run them
    /// in parallel (runs.csv, runs.json, summary.json, worst/); or, with --limit-scale, a
    /// limit sweep (limits.csv, limits.json, limits.svg).
    Sweep(afc::campaign::cli::SweepArgs),
    /// Join shard folders of `afc sweep --shard` into one campaign folder.
    SweepMerge(afc::campaign::cli::MergeArgs),
    /// Redraw a run's figure from its MCAP log.
    Plot {
        /// the run's log (<out>/<allocation>.mcap)
        mcap: PathBuf,
        /// the figure to write [the log's path with .svg]
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

enum Failure {
    Input(String),
    Run(String),
}

impl From<afc::campaign::CampaignError> for Failure {
    fn from(e: afc::campaign::CampaignError) -> Self {
        match e {
            afc::campaign::CampaignError::Input(m) => Failure::Input(m),
            other => Failure::Run(other.to_string()),
        }
    }
}

impl From<ScenarioError> for Failure {
    fn from(e: ScenarioError) -> Self {
        Failure::Input(e.to_string())
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => compare(RunArgs {
            scenario: builtin::DEFAULT_SCENARIO.to_string(),
            solver: None,
            out: None,
            json: false,
            csv: false,
            quiet: false,
        }),
        Some(Command::Run { args, allocation }) => run(args, allocation),
        Some(Command::Compare { args }) => compare(args),
        Some(Command::List) => list(),
        Some(Command::Sweep(args)) => sweep(args),
        Some(Command::SweepMerge(args)) => afc::campaign::cli::sweep_merge(args).map_err(Failure::from),
        Some(Command::Plot { mcap, out }) => plot(&mcap, out),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Run(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(1)
        }
    }
}

/// A path to a file, or a built-in name.
fn load(arg: &str) -> Result<Scenario, Failure> {
    let path = Path::new(arg);
    if path.exists() {
        return Ok(scenario::load(path)?);
    }
    let stem = arg.strip_suffix(".toml").unwrap_or(arg);
    let stem = Path::new(stem)
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    match builtin::find(&stem) {
        Some(text) if !arg.contains('/') || arg.starts_with("scenarios/") => {
            Ok(scenario::parse(&stem, &format!("scenarios/{stem}.toml"), text)?)
        }
        _ => Err(Failure::Input(format!(
            "{arg}: no such file, and no built-in scenario of that name (see `afc list`)"
        ))),
    }
}

fn overrides(allocation: Option<AllocationMode>, solver: Option<SolverChoice>) -> Overrides {
    Overrides { allocation, solver }
}

/// Builds and runs one configuration, writing `<out>/<mode>.mcap` and `<mode>.svg` (and
/// `<mode>.csv` when asked), each atomically.
fn execute(sc: &Scenario, ov: Overrides, out_dir: &Path, csv: bool, progress: &Progress) -> Result<(Summary, Vec<String>), Failure> {
    let mut built = sc.build(ov)?;
    let mode = sc.mode(ov).name();
    let mcap_path = out_dir.join(format!("{mode}.mcap"));
    let svg_path = out_dir.join(format!("{mode}.svg"));
    let csv_path = out_dir.join(format!("{mode}.csv"));
    let mut mcap = McapRecorder::new(&mcap_path, built.record_period);
    let mut svg = SvgPlotRecorder::new(&svg_path, built.record_period);
    let mut csv_rec = CsvRecorder::new(&csv_path, built.record_period);
    let mut bar = progress.sim(mode);
    let outcome = {
        let mut recorders: Vec<&mut dyn Recorder> = vec![&mut built.metrics, &mut mcap, &mut svg, &mut bar];
        if csv {
            recorders.push(&mut csv_rec);
        }
        built.simulation.run(&built.info, &mut recorders)
    }
    .map_err(|e: SimError| Failure::Run(format!("{} ({mode}): {e}", sc.path)))?;
    let mut summary = built.metrics.summary(built.patterns_left_out.clone());
    summary.wall_time_s = outcome.wall_time_s;
    summary.step_latency_ns = afc::metrics::Latency::of(&outcome.step_latency_ns);
    summary.outputs.mcap = Some(mcap_path.display().to_string());
    summary.outputs.svg = Some(svg_path.display().to_string());
    summary.outputs.csv = csv.then(|| csv_path.display().to_string());
    Ok((summary, built.patterns_left_out))
}

fn default_out(sc: &Scenario, out: Option<PathBuf>) -> PathBuf {
    out.unwrap_or_else(|| PathBuf::from("runs").join(&sc.name))
}

fn run(args: RunArgs, allocation: Option<AllocationMode>) -> Result<(), Failure> {
    let RunArgs {
        scenario,
        solver,
        out,
        json,
        csv,
        quiet,
    } = args;
    let sc = load(&scenario)?;
    let out = default_out(&sc, out);
    let (summary, notes) = execute(&sc, overrides(allocation, solver), &out, csv, &Progress::new(quiet))?;
    let table = afc::report::table(&sc.config.description, &[&summary], &notes);
    if json {
        eprint!("{table}");
        println!("{}", serde_json::to_string_pretty(&summary).expect("summary serializes"));
    } else {
        print!("{table}");
    }
    Ok(())
}

fn compare(args: RunArgs) -> Result<(), Failure> {
    let RunArgs {
        scenario,
        solver,
        out,
        json,
        csv,
        quiet,
    } = args;
    let sc = load(&scenario)?;
    let out = default_out(&sc, out);
    let progress = Progress::new(quiet);
    // Two independent runs, one per core.
    let (fixed, qp) = std::thread::scope(|s| {
        let f = s.spawn(|| execute(&sc, overrides(Some(AllocationMode::Fixed), solver), &out, csv, &progress));
        let q = s.spawn(|| execute(&sc, overrides(Some(AllocationMode::Qp), solver), &out, csv, &progress));
        (f.join().expect("fixed run thread"), q.join().expect("qp run thread"))
    });
    let (fixed, notes) = fixed?;
    let (qp, _) = qp?;
    // fixed and QP overlaid, drawn from the two logs
    let compare_svg = out.join("compare.svg");
    let traces = [out.join("fixed.mcap"), out.join("qp.mcap")]
        .iter()
        .map(|p| read_trace(p))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| Failure::Run(e.to_string()))?;
    let limits = (&sc.config.limits.lower[..], &sc.config.limits.upper[..]);
    compare_figure(&[("fixed", &traces[0]), ("qp", &traces[1])], limits, &compare_svg)
        .and_then(|svg| afc::record::write_atomic(&compare_svg, svg.as_bytes()))
        .map_err(|e| Failure::Run(e.to_string()))?;
    let mut table = afc::report::table(&sc.config.description, &[&fixed, &qp], &notes);
    table.push_str(&format!("compare figure: {}\n", compare_svg.display()));
    if json {
        eprint!("{table}");
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "fixed": fixed, "qp": qp })).expect("summary serializes")
        );
    } else {
        print!("{table}");
    }
    Ok(())
}

fn sweep(args: afc::campaign::cli::SweepArgs) -> Result<(), Failure> {
    let sc = load(&args.scenario)?;
    Ok(afc::campaign::cli::sweep(sc, args)?)
}

/// `afc plot`: the run's figure, redrawn from its log.
fn plot(mcap: &Path, out: Option<PathBuf>) -> Result<(), Failure> {
    let out = out.unwrap_or_else(|| mcap.with_extension("svg"));
    let trace = read_trace(mcap).map_err(|e| Failure::Input(e.to_string()))?;
    let svg = trace.figure(&out).map_err(|e| Failure::Run(e.to_string()))?;
    afc::record::write_atomic(&out, svg.as_bytes()).map_err(|e| Failure::Run(e.to_string()))?;
    println!("written: {}", out.display());
    Ok(())
}

fn list() -> Result<(), Failure> {
    let mut rows: Vec<(String, String)> = Vec::new();
    for (name, text) in builtin::SCENARIOS {
        let sc = scenario::parse(name, &format!("scenarios/{name}.toml"), text)?;
        rows.push((name.to_string(), sc.config.description.clone()));
    }
    if let Ok(dir) = std::fs::read_dir("scenarios") {
        let mut extra: Vec<PathBuf> = dir
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        extra.sort();
        for p in extra {
            let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            if rows.iter().any(|(n, _)| *n == stem) {
                continue;
            }
            match scenario::load(&p) {
                Ok(sc) => rows.push((stem, sc.config.description.clone())),
                Err(e) => rows.push((stem, format!("(invalid: {e})"))),
            }
        }
    }
    let width = rows.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
    for (n, d) in rows {
        println!("{n:width$}  {d}");
    }
    Ok(())
}
