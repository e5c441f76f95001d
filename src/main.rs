//! The `farm` binary; all the work is in the library (see `farm::cli`).

// Training's hot loops do not allocate; the farm's expansion and stores do, on every core.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    farm::cli::main()
}
