//! `resinflow`: the command line. A thin layer: parse arguments, load decks, call the drivers.

/// `println!` that ignores a closed stdout (`resinflow validate | head` must not panic).
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($t)*);
    }};
}
pub(crate) use out;

mod check;
mod compare;
mod driver;
mod filling;
mod interrupt;
mod permeability;
mod run;
mod run_coupled;
mod run_darcy;
mod sweep;
mod validate;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Exit code for bad input (deck, mesh, arguments).
pub const EXIT_INPUT: u8 = 2;
/// Exit code for a run that stopped on a runtime failure (instability, I/O).
pub const EXIT_RUNTIME: u8 = 1;

#[derive(Parser)]
#[command(
    name = "resinflow",
    version,
    about = "Liquid Composite Molding simulator (SPH, Darcy CV/FE, explicit FE)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case deck; results go to out/<case>/ (or [output] dir).
    Run {
        deck: PathBuf,
        /// Override a deck value, e.g. --set solver.dp=0.005 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Run even if the memory estimate exceeds this machine's available memory.
        #[arg(long)]
        force: bool,
        /// Output folder (overrides [output] dir).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue from a restart file (out/<case>/checkpoint.bin) written by this same deck
        /// (with the same --set overrides).
        #[arg(long)]
        restart: Option<PathBuf>,
    },
    /// Parse and validate a deck, print the scene summary (counts, h, dt, memory).
    Check {
        deck: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[arg(long)]
        force: bool,
    },
    /// Run the verification cases and print the table; non-zero exit on any FAIL.
    Validate {
        /// Coarse, fast versions (what the test suite runs).
        #[arg(long)]
        quick: bool,
        /// Only cases whose name contains this text.
        name: Option<String>,
        /// List the cases and exit.
        #[arg(long)]
        list: bool,
    },
    /// Virtual permeability of a periodic unit cell ([cell] deck, paper 5.4 / eq 27-28).
    Permeability {
        deck: PathBuf,
        /// Output folder (default out/<deck name>).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Compare two filling runs of the same mould (e.g. SPH vs Darcy): fill-time maps, fronts,
    /// injection pressure.
    Compare {
        run_a: PathBuf,
        run_b: PathBuf,
        /// Times (s) at which the fronts are overlaid, comma separated.
        #[arg(long, value_delimiter = ',')]
        times: Vec<f64>,
        /// Fronts "disagree" where fill times differ by more than this fraction of the fill time.
        #[arg(long, default_value_t = 0.05)]
        threshold: f64,
    },
    /// Throughput benchmarks on this machine.
    Bench {
        /// Smaller sizes only.
        #[arg(long)]
        quick: bool,
        /// Only benchmarks whose name contains this text.
        name: Option<String>,
    },
    /// Runs a deck once per value of one key and prints one table of the runs' figures
    /// (status, fill time, final injection pressure per gate, steps, wall time); also written to
    /// <out>/sweep.csv. Example: --vary fluid.eos.sound_speed=1,2,4
    Sweep {
        deck: PathBuf,
        /// KEY=V1,V2,... (a deck key as in --set, and its values)
        #[arg(long)]
        vary: String,
        /// Overrides applied to every run, as in `run`
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Run decks that exceed the memory estimate anyway
        #[arg(long)]
        force: bool,
        /// Folder of the sweep (default out/<case>_sweep); each run in <out>/<key>=<value>
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            deck,
            set,
            force,
            out,
            restart,
        } => run::main(&deck, &set, force, out, restart),
        Command::Check { deck, set, force } => check::main(&deck, &set, force),
        Command::Validate { quick, name, list } => validate::main(quick, name.as_deref(), list),
        Command::Permeability { deck, out } => permeability::main(&deck, out),
        Command::Compare {
            run_a,
            run_b,
            times,
            threshold,
        } => compare::main(&run_a, &run_b, &times, threshold),
        Command::Bench { quick, name } => validate::bench(quick, name.as_deref()),
        Command::Sweep {
            deck,
            vary,
            set,
            force,
            out,
        } => sweep::main(&deck, &vary, &set, force, out),
    }
}
