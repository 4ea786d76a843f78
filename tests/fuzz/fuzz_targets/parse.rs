//! Fuzz the whole front end: decode, parse, read, resolve, format and render diagnostics.
//! Run: `cd tests && cargo fuzz run parse` (needs cargo-fuzz; see docs/PERFORMANCE.md).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

static DOMAINS: OnceLock<evwm_compiler::DomainSet> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let domains = DOMAINS.get_or_init(|| evwm_stdlib::domain_set().0);
    let (text, _) = evwm_compiler::decode(data);
    let out = evwm_compiler::compile(&text, domains);
    for d in &out.diagnostics {
        let _ = d.render("fuzz.bddl", &text, false);
    }
    if let Ok(formatted) = evwm_compiler::fmt::format(&text) {
        // Formatting is idempotent and keeps the verdict of the compiler.
        assert_eq!(evwm_compiler::fmt::format(&formatted).ok().as_deref(), Some(formatted.as_str()));
        assert_eq!(evwm_compiler::compile(&formatted, domains).has_errors(), out.has_errors());
    }
});
