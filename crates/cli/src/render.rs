//! `belt render`: PNG pictures of playground states.

use anyhow::{Context, Result, bail};
use belt_playground::Playground;
use belt_playground::render::{Camera, render_png};
use clap::Args;
use std::path::PathBuf;

/// Arguments of `belt render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Output folder (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// First reset seed; one picture per seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of seeds to render.
    #[arg(long, default_value_t = 4)]
    count: u64,
    /// Image width in pixels.
    #[arg(long, default_value_t = 800)]
    width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 600)]
    height: u32,
}

/// Run `belt render`.
pub fn run(args: &RenderArgs) -> Result<()> {
    if args.count == 0 {
        bail!("--count 0 renders nothing; give at least 1");
    }
    crate::create_folder(&args.out)?;
    let camera = Camera {
        width: args.width,
        height: args.height,
        ..Camera::default()
    };
    let mut env = Playground::new().context("loading the playground")?;
    let end = args.seed.checked_add(args.count).with_context(|| {
        format!(
            "--seed {} --count {} runs past the last seed, {}; give a smaller seed or count",
            args.seed,
            args.count,
            u64::MAX
        )
    })?;
    for seed in args.seed..end {
        env.reset_from_seed(seed)
            .with_context(|| format!("resetting from seed {seed}"))?;
        let path = args.out.join(format!("scene_seed{seed}.png"));
        render_png(&env, &camera, &path)?;
        println!("{}", path.display());
    }
    Ok(())
}
