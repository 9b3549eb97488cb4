//! Empty on purpose: the package has a build script only so that its
//! `[build-dependencies]` (see Cargo.toml) pin the features of the proc-macros' `syn`
//! to one set with and without the `mpi` feature, and `--features mpi` reuses every
//! dependency the default build compiled.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
}
