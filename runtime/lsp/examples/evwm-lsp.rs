//! The server on stdio, for editors and scripts until `evwm lsp` is wired into the CLI:
//! `cargo run --release -p evwm-lsp --example evwm-lsp -- [--domain FILE]...`.

fn main() {
    let mut extra = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let path = match a.as_str() {
            "--domain" => args.next(),
            _ => a.strip_prefix("--domain=").map(str::to_string),
        };
        let Some(path) = path else {
            eprintln!("usage: evwm-lsp [--domain FILE]...");
            std::process::exit(2);
        };
        match std::fs::read(&path) {
            Ok(bytes) => extra.push((path, evwm_compiler::decode(&bytes).0)),
            Err(e) => {
                eprintln!("error: {path}: {e}");
                std::process::exit(2);
            }
        }
    }
    if let Err(e) = evwm_lsp::serve_stdio(extra) {
        eprintln!("evwm-lsp: {e}");
        std::process::exit(1);
    }
}
