//! `evwm lsp`: the language server for task files over stdio (`runtime/lsp`).

use super::{read_source, EXIT_OK, EXIT_USAGE};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Add a domain file, or override a stdlib domain of the same name (repeatable), as for
    /// `evwm compile`; editors can also pass them as `initializationOptions.domains`.
    #[arg(long = "domain", value_name = "FILE")]
    domains: Vec<PathBuf>,
    /// Accepted for editors that pass it (VS Code's client does); stdio is the only transport.
    #[arg(long, hide = true)]
    stdio: bool,
}

pub fn run(args: Args) -> u8 {
    let mut extra = Vec::new();
    for path in &args.domains {
        match read_source(path) {
            Ok(src) => extra.push((src.origin, src.text)),
            Err(e) => {
                eprintln!("{e}");
                return EXIT_USAGE;
            }
        }
    }
    match evwm_lsp::serve_stdio(extra) {
        Ok(()) => EXIT_OK,
        Err(e) => {
            eprintln!("error: evwm lsp: {e}");
            EXIT_USAGE
        }
    }
}
