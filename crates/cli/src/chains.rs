//! `belt chains`: the playground's valid Chain-k task sequences.

use anyhow::{Result, bail};
use belt_playground::symbolic::{self, chains};
use belt_playground::task::Task;
use clap::Args;

/// Arguments of `belt chains`.
#[derive(Debug, Args)]
pub struct ChainsArgs {
    /// Chain length k (1 to 6).
    #[arg(long, default_value_t = 4)]
    length: usize,
    /// Print every chain, one per line, its tasks joined by commas as `--chain` takes them.
    #[arg(long)]
    list: bool,
    /// Print `{"length":k,"count":N}` as the last line.
    #[arg(long)]
    json: bool,
}

/// Refuses a `--length` outside the chain lengths the playground enumerates.
pub(crate) fn check_length(length: usize) -> Result<()> {
    let max = symbolic::MAX_ENUMERATED_LENGTH;
    if length == 0 || length > max {
        bail!(
            "--length {length} is out of range; accepted: 1 to {max} (the paper: 4; longer \
             chains are too many to enumerate)"
        );
    }
    Ok(())
}

/// Run `belt chains`.
pub fn run(args: &ChainsArgs) -> Result<()> {
    check_length(args.length)?;
    let all = chains(args.length);
    if args.list {
        for c in &all {
            println!("{}", Task::join_names(&c.tasks));
        }
    }
    if args.json {
        #[derive(serde::Serialize)]
        struct Count {
            length: usize,
            count: usize,
        }
        println!(
            "{}",
            serde_json::to_string(&Count {
                length: args.length,
                count: all.len()
            })?
        );
    } else {
        println!(
            "{} valid chains of length {} over {} reset states (the paper reports {} for length 4)",
            all.len(),
            args.length,
            symbolic::reset_states().len(),
            symbolic::PAPER_CHAIN4_COUNT
        );
    }
    Ok(())
}
