//! `dembond` built with the `mpi` feature under its own name (Cargo.toml says why).

fn main() -> std::process::ExitCode {
    dembond::cli::main()
}
