//! The `dembond` command: everything is in [`dembond::cli`].

fn main() -> std::process::ExitCode {
    dembond::cli::main()
}
