//! An absolute runpath to MuJoCo for this crate's executables (see the shared file).
#[path = "../playground/runpath.rs"]
mod runpath;

fn main() {
    println!("cargo::rerun-if-changed=../playground/runpath.rs");
    runpath::emit();
}
