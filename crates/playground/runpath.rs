//! Shared by the build scripts of the crates whose executables link MuJoCo (belt-playground,
//! belt-eval, belt): an absolute runpath to the library `scripts/setup-mujoco.sh` installs, for
//! the crate's own bins, tests, benches and examples.
//!
//! The `$ORIGIN`-relative runpaths of `.cargo/config.toml` find the library from anywhere under
//! the repository's `target/`; this one is the fallback for a binary built into another target
//! dir (`CARGO_TARGET_DIR`), installed with `cargo install`, or copied elsewhere, and for a
//! `RUSTFLAGS` variable that replaces the config's flags. A link arg applies only to the
//! crate that prints it, so each of those crates' build scripts calls [`emit`].

/// Prints the runpath of `BELT_MUJOCO_LIB_DIR` (set by the repository's `.cargo/config.toml`)
/// on Linux; nothing where it is unset (a MuJoCo of the user's own).
pub fn emit() {
    println!("cargo::rerun-if-env-changed=BELT_MUJOCO_LIB_DIR");
    let Some(dir) = std::env::var_os("BELT_MUJOCO_LIB_DIR") else {
        return;
    };
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!(
            "cargo::rustc-link-arg=-Wl,-rpath,{}",
            std::path::Path::new(&dir).display()
        );
    }
}
