//! `evwm fmt`.

use super::{print_diagnostics, read_source, EXIT_FAIL, EXIT_OK, EXIT_USAGE};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Change no file; list the files that are not formatted and exit 1 if there are any.
    #[arg(long)]
    check: bool,
    /// Task specs or domain files to format, or directories (every task `.bddl` below them); `-`
    /// formats standard input to standard output.
    #[arg(required = true, value_name = "SPEC")]
    specs: Vec<PathBuf>,
}

pub fn run(args: Args, color: bool) -> u8 {
    let mut status = EXIT_OK;
    for path in &super::expand_specs(&args.specs) {
        let src = match read_source(path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{e}");
                return EXIT_USAGE;
            }
        };
        if let Some(d) = &src.decode_error {
            print_diagnostics(&src.origin, &src.text, std::slice::from_ref(d), color);
            status = EXIT_FAIL;
            continue;
        }
        let formatted = match evwm_compiler::fmt::format(&src.text) {
            Ok(f) => f,
            Err(diags) => {
                print_diagnostics(&src.origin, &src.text, &diags, color);
                eprintln!("{}: not formatted: fix the syntax errors first", src.origin);
                status = EXIT_FAIL;
                continue;
            }
        };
        if path.as_os_str() == "-" {
            print!("{formatted}");
            continue;
        }
        if formatted == src.text {
            continue;
        }
        if args.check {
            println!("{}", src.origin);
            status = EXIT_FAIL;
        } else if let Err(e) = std::fs::write(path, &formatted) {
            eprintln!("error: cannot write `{}`: {e}", path.display());
            return EXIT_USAGE;
        } else {
            eprintln!("formatted {}", src.origin);
        }
    }
    status
}
