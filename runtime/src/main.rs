//! The `evwm` command-line tool. Only this binary knows about argv, terminals and files; the
//! library crates take and return data.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
