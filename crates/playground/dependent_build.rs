//! The build script of belt-eval and belt (their manifests' `build` key points here): an
//! absolute runpath to MuJoCo for their executables (see runpath.rs).
mod runpath;

fn main() {
    println!("cargo::rerun-if-changed=../playground/runpath.rs");
    let manifest = std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default();
    runpath::emit(&std::path::Path::new(&manifest).join("../playground/link"));
}
