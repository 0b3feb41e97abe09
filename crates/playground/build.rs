//! Checks that the MuJoCo library is in place, with instructions when it is not, and wires it
//! into the link: library search path, plus an absolute runpath for this crate's own tests,
//! benches and examples.
//!
//! The workspace's `.cargo/config.toml` sets `BELT_MUJOCO_LIB_DIR` (where
//! `scripts/setup-mujoco.sh` installs libmujoco.so.3.17.0), points mujoco-rs's
//! `MUJOCO_DYNAMIC_LINK_DIR` at `link/` (a linker script forwarding to that library, so that
//! mujoco-rs's own presence check passes and this one can explain what to do), and adds
//! `$ORIGIN`-relative runpaths to every executable under `target/`. The absolute runpath
//! (runpath.rs, shared with belt-eval's and belt's build scripts) is a fallback for when a
//! `RUSTFLAGS` variable replaces those flags or the binary lives outside `target/`.
use std::path::PathBuf;

mod runpath;

const LIB_FILE: &str = "libmujoco.so.3.17.0";

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-changed=runpath.rs");
    println!("cargo::rerun-if-env-changed=BELT_MUJOCO_LIB_DIR");

    let manifest_dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let shim_dir = manifest_dir.join("link");
    // Someone linking their own MuJoCo (their own MUJOCO_DYNAMIC_LINK_DIR, static, pkg-config)
    // is on their own; only the repository's setup is checked here.
    if !runpath::repository_mujoco(&shim_dir) {
        return;
    }
    let Some(lib_dir) = std::env::var_os("BELT_MUJOCO_LIB_DIR").map(PathBuf::from) else {
        panic!(
            "\n\nMUJOCO_DYNAMIC_LINK_DIR points at belt-playground's link shim, but \
             BELT_MUJOCO_LIB_DIR is not set (it comes from the repository's .cargo/config.toml).\n\n"
        );
    };
    let lib = lib_dir.join(LIB_FILE);
    println!("cargo::rerun-if-changed={}", lib.display());
    if !lib.is_file() {
        panic!(
            "\n\nMuJoCo 3.17.0 is not installed: '{}' does not exist.\n\
             Run `make setup` (or `bash scripts/setup-mujoco.sh`) in the repository root, \
             then build again.\n\n",
            lib.display()
        );
    }
    println!("cargo::rustc-link-search=native={}", lib_dir.display());
    runpath::emit(&shim_dir);
}
