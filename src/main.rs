//! The `farm` binary; all the work is in the library (see `farm::cli`).

fn main() -> std::process::ExitCode {
    farm::cli::main()
}
