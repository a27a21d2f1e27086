//! `sim-arm table1`: the paper's Table I, ours beside the published figures.

use std::io::IsTerminal as _;

use clap::Args;
use sdm_service::engine::Mode;
use sim_arm::ArmModel;
use sim_arm::daemon::DaemonFactory;
use sim_arm::eval::{BackendFactory, InProcessFactory};
use sim_arm::table1::{Table1Plan, render_csv, render_markdown, run_table1};

use super::{
    ArmArg, DaemonArgs, Failure, GridArgs, daemon_failure, parse_non_negative, print_stdout,
};

#[derive(Debug, Args)]
pub(super) struct Table1Args {
    #[command(flatten)]
    arm: ArmArg,
    /// Use memories in this process; without it, memories of a daemon (--domain, or a
    /// private one), created and dropped cell by cell.
    #[arg(long)]
    in_process: bool,
    #[command(flatten)]
    daemon: DaemonArgs,
    /// Print CSV instead of Markdown.
    #[arg(long)]
    csv: bool,
    /// Activation radii, comma-separated (default: the paper's 10,30).
    #[arg(long, value_name = "R", value_delimiter = ',', value_parser = parse_non_negative, allow_negative_numbers = true)]
    radius: Vec<f64>,
    #[command(flatten)]
    grid: GridArgs,
    /// Predictions per cell (the paper: 30).
    #[arg(long, value_name = "N", default_value_t = 30, value_parser = clap::value_parser!(u32).range(1..))]
    predictions: u32,
    /// Folds of every memory (1..=8; the paper: 1). The memories keep the paper's read.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=8))]
    folds: u32,
}

pub(super) fn table1(a: &Table1Args) -> Result<(), Failure> {
    let arm = a.arm.load_for_memory()?;
    let mut plan = Table1Plan {
        tasks: a.grid.tasks_or(&Table1Plan::default().tasks),
        folds: a.folds,
        modes: a.grid.modes.iter().map(|&m| Mode::from(m)).collect(),
        recording_seed: a.grid.seed,
        predictions: a.predictions as usize,
        ..Table1Plan::default()
    };
    if !a.radius.is_empty() {
        plan.radii = a.radius.clone();
    }
    let rows = if a.in_process {
        table1_with(&mut InProcessFactory, &arm, &plan)?
    } else {
        let (domain, private) = a.daemon.domain_or_private()?;
        let mut factory = DaemonFactory::new(&domain, "table1-", 1, a.daemon.timeout())
            .map_err(daemon_failure)?;
        let rows = table1_with(&mut factory, &arm, &plan)?;
        factory.drop_all().map_err(daemon_failure)?;
        // The connections first, then the private daemon whose shared memory they use.
        drop(factory);
        drop(private);
        rows
    };
    let text = if a.csv {
        render_csv(&rows)
    } else {
        render_markdown(&rows, &arm)
    };
    print_stdout(&text)
}

/// Computes Table I with memories from any backend, with a progress bar on a terminal.
fn table1_with<F: BackendFactory>(
    factory: &mut F,
    arm: &ArmModel,
    plan: &Table1Plan,
) -> Result<Vec<sim_arm::table1::Table1Row>, Failure> {
    let total = plan.cells().len() as u64;
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(total);
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("table1 {bar:30} {pos}/{len} cells {msg}")
        {
            bar.set_style(style);
        }
        bar
    });
    let rows = run_table1(factory, arm, plan, |done, _| {
        if let Some(b) = &bar {
            b.set_position(done as u64);
        }
    })
    .map_err(Failure::classify);
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    rows
}
