//! Shared by the build scripts of the crates whose executables link MuJoCo (belt-playground,
//! belt-eval, belt): an absolute runpath to the library `scripts/setup-mujoco.sh` installs, for
//! the crate's own bins, tests, benches and examples.
//!
//! The `$ORIGIN`-relative runpaths of `.cargo/config.toml` find the library from anywhere under
//! the repository's `target/`; this one is the fallback for a binary built into another target
//! dir (`CARGO_TARGET_DIR`), installed with `cargo install`, or copied elsewhere, and for a
//! `RUSTFLAGS` variable that replaces the config's flags. A link arg applies only to the
//! crate that prints it, so each of those crates' build scripts calls [`emit`].

use std::path::{Path, PathBuf};

/// Whether mujoco-rs links through the repository's shim (`.cargo/config.toml` points
/// `MUJOCO_DYNAMIC_LINK_DIR` at `shim_dir`, belt-playground's `link/`), that is, the MuJoCo
/// `scripts/setup-mujoco.sh` installs; false for a MuJoCo of the user's own.
pub fn repository_mujoco(shim_dir: &Path) -> bool {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let link_dir = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(PathBuf::from);
    link_dir.as_deref().map(canonical) == Some(canonical(shim_dir))
}

/// Prints the runpath of `BELT_MUJOCO_LIB_DIR` (set by the repository's `.cargo/config.toml`)
/// on Linux, where mujoco-rs links the repository's MuJoCo (`shim_dir`: belt-playground's
/// `link/`); nothing for a MuJoCo of the user's own.
pub fn emit(shim_dir: &Path) {
    println!("cargo::rerun-if-env-changed=BELT_MUJOCO_LIB_DIR");
    let Some(dir) = std::env::var_os("BELT_MUJOCO_LIB_DIR") else {
        return;
    };
    if repository_mujoco(shim_dir) && std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux")
    {
        println!(
            "cargo::rustc-link-arg=-Wl,-rpath,{}",
            Path::new(&dir).display()
        );
    }
}

fn canonical(path: &Path) -> PathBuf {
    path.canonicalize().unwrap_or_else(|_| path.to_path_buf())
}
