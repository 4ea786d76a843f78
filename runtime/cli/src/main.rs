//! The `evwm` command-line tool. Only this binary knows about argv, terminals and files; the
//! library crates take and return data.

mod cli;

/// mimalloc: the compiler allocates many small strings and vectors; measured 1.8x faster than
/// the system allocator on the corpus (docs/PERFORMANCE.md).
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    cli::main()
}
