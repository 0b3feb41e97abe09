//! The pad world laboratory (`belt_learn::pads`): BELT's whole learned recipe on a small
//! environment that is not the playground, in seconds, with the settings that decide whether
//! learned-model plans replay exposed as flags.
//!
//! ```text
//! cargo run --release -p belt-learn --example pad_world -- [--any-goal-fraction 0.5] [--json]
//! ```
//!
//! With no flags it runs the settings `crates/learn/tests/own_environment.rs` asserts on.

use std::path::PathBuf;

use belt_learn::pads::{self, LabConfig, Row};
use clap::{Parser, ValueEnum};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum TdcData {
    /// Play and D_π, as the project's TDC.
    PlayAndRollouts,
    /// D_π alone (the paper's "trained over policy rollouts").
    Rollouts,
}

#[derive(Debug, Parser)]
#[command(
    about = "BELT's learned recipe on the pad world: play, GCBC, D_π, TDC, task model, plans, executions"
)]
struct Args {
    /// Plan seeds per row.
    #[arg(long, default_value_t = 8)]
    seeds: u64,
    /// Executions per plan found.
    #[arg(long, default_value_t = 9)]
    replays: u64,
    /// D_π rollouts.
    #[arg(long, default_value_t = 5_000)]
    rollouts: usize,
    /// Fraction of D_π whose goal is any play row, not one 32-96 steps ahead (0 to 1).
    #[arg(long, default_value_t = 0.0)]
    any_goal_fraction: f64,
    /// What the TDC is trained on.
    #[arg(long, value_enum, default_value = "play-and-rollouts")]
    tdc_data: TdcData,
    /// Task model mixture components (1: the L2 model).
    #[arg(long, default_value_t = 3)]
    components: usize,
    /// The pads' radius (0.1 by default; smaller pads are harder to touch on the way).
    #[arg(long, default_value_t = belt_learn::pads::PAD_RADIUS)]
    pad_radius: f32,
    /// TDC cutoff in control steps.
    #[arg(long, default_value_t = 64.0)]
    d_cutoff: f64,
    /// Keep the data and networks in this folder (it must be empty or absent); by default a
    /// temporary folder is used and removed.
    #[arg(long)]
    work: Option<PathBuf>,
    /// Print the report as one JSON line.
    #[arg(long)]
    json: bool,
}

fn main() -> std::process::ExitCode {
    match lab(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn lab(args: Args) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let defaults = LabConfig::default();
    let mut cfg = LabConfig {
        world: belt_learn::pads::World {
            pad_radius: args.pad_radius,
        },
        seeds: args.seeds,
        replays: args.replays,
        tdc_on_play: matches!(args.tdc_data, TdcData::PlayAndRollouts),
        d_cutoff: args.d_cutoff,
        ..defaults
    };
    cfg.rollouts.count = args.rollouts;
    cfg.rollouts.any_goal_fraction = args.any_goal_fraction;
    cfg.task_model.components = args.components;
    // A temporary folder only without --work; it is removed when `_tmp` drops.
    let (work, _tmp) = match &args.work {
        Some(dir) => {
            if dir.exists() && std::fs::read_dir(dir)?.next().is_some() {
                return Err(format!(
                    "--work {} is not empty; give an empty or new folder",
                    dir.display()
                )
                .into());
            }
            std::fs::create_dir_all(dir)?;
            (dir.clone(), None)
        }
        None => {
            let tmp = tempfile::tempdir()?;
            (tmp.path().to_path_buf(), Some(tmp))
        }
    };
    let report = pads::run(&cfg, &work)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!(
        "D_π: {:.1}% of the rollouts head for a goal with more pads lit, {:.1}% light one",
        100.0 * report.d_pi_asked,
        100.0 * report.d_pi_lit
    );
    println!(
        "TDC, held out: accuracy {:.3}, within one bin {:.3}",
        report.tdc_accuracy, report.tdc_within_one
    );
    println!(
        "| propagator, selector | plans found (of {}) | executions that succeed |",
        cfg.seeds
    );
    println!("|---|---|---|");
    let name = format!("tdc{}", cfg.d_cutoff);
    let rows: [(String, Row); 4] = [
        (format!("simulator, {name}"), report.sim_tdc),
        ("simulator, uniform".into(), report.sim_uniform),
        (format!("task model, {name}"), report.task_tdc),
        ("task model, uniform".into(), report.task_uniform),
    ];
    for (label, row) in rows {
        println!(
            "| {label} | {} | {} of {} |",
            row.found, row.successes, row.executions
        );
    }
    Ok(())
}
