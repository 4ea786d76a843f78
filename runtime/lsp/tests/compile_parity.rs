//! Every malformed spec under `tests/data/compile/err/` gives, through the server, exactly the
//! diagnostics `evwm_compiler::compile` gives for it (what `evwm compile` prints): the same
//! codes, severities, messages, primary ranges, and one related location per secondary label.
//! Domains are the stdlib plus the `; domain: FILE` headers, as in `tests/diagnostics.rs`; each
//! file is opened by its `file://` URI, so the invalid-UTF-8 case gets its E0103 from the bytes
//! on disk as `evwm compile` does.

mod common;
use common::*;
use serde_json::{json, Value};

/// LSP position of a byte offset, computed here independently of the server.
fn position(text: &str, offset: usize) -> Value {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count();
    let start = before.rfind('\n').map(|i| i + 1).unwrap_or(0);
    let character: usize = text[start..offset].chars().map(char::len_utf16).sum();
    json!({"line": line, "character": character})
}

fn headers(text: &str) -> Vec<String> {
    text.lines()
        .take_while(|l| l.starts_with(';'))
        .filter_map(|l| l.strip_prefix("; domain:").map(|f| f.trim().to_string()))
        .collect()
}

fn file_uri(path: &std::path::Path) -> String {
    let mut s = String::from("file://");
    for b in path.to_string_lossy().bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~".contains(&b) {
            s.push(b as char);
        } else {
            s.push_str(&format!("%{b:02X}"));
        }
    }
    s
}

#[test]
fn err_cases_match_the_compiler() {
    let base = repo().join("tests/data/compile").canonicalize().unwrap();
    let mut cases: Vec<_> = std::fs::read_dir(base.join("err"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "bddl"))
        .collect();
    cases.sort();
    assert!(cases.len() >= 40, "{} cases", cases.len());
    // One server per set of extra domains the cases name.
    let mut by_domains: std::collections::BTreeMap<Vec<String>, Vec<_>> = Default::default();
    for c in &cases {
        let bytes = std::fs::read(c).unwrap();
        let (text, _) = evwm_compiler::decode(&bytes);
        by_domains
            .entry(headers(&text))
            .or_default()
            .push(c.clone());
    }
    let mut failures = Vec::new();
    let mut n_diags = 0;
    for (extra, cases) in by_domains {
        let mut domains = evwm_stdlib::domain_set().0;
        let mut config = evwm_lsp::Config {
            stdlib_uris: evwm_lsp::StdlibUris::Virtual,
            ..Default::default()
        };
        for f in &extra {
            let origin = format!("domains/{f}");
            let src = std::fs::read_to_string(base.join("domains").join(f)).unwrap();
            domains.add_source(&origin, &src);
            config.extra_domains.push((origin, src));
        }
        let mut client = Client::start(config);
        client.initialize(json!({}));
        for case in cases {
            let bytes = std::fs::read(&case).unwrap();
            let (text, decode_error) = evwm_compiler::decode(&bytes);
            let mut want = evwm_compiler::compile(&text, &domains).diagnostics;
            want.splice(0..0, decode_error);
            let want: Vec<Value> = want
                .iter()
                .map(|d| {
                    let s = d.span();
                    json!({
                        "code": d.code,
                        "severity": match d.severity {
                            evwm_compiler::Severity::Error => 1,
                            evwm_compiler::Severity::Warning => 2,
                            evwm_compiler::Severity::Note => 3,
                        },
                        "message": d.message,
                        "range": {"start": position(&text, s.start as usize), "end": position(&text, s.end as usize)},
                        "related": d.labels.iter().filter(|l| !l.primary).map(|l| json!({
                            "range": {"start": position(&text, l.span.start as usize), "end": position(&text, l.span.end as usize)},
                            "message": l.message,
                        })).collect::<Vec<_>>(),
                        "help": d.help,
                    })
                })
                .collect();
            let uri = file_uri(&case);
            let got: Vec<Value> = client
                .open(&uri, &text)
                .iter()
                .map(|d| {
                    let message = d["message"].as_str().unwrap();
                    // Help comes last in the message.
                    let help = message.split_once("\nhelp: ").map(|(_, h)| h.to_string());
                    json!({
                        "code": d["code"],
                        "severity": d["severity"],
                        "message": message.lines().next().unwrap(),
                        "range": d["range"],
                        "related": d["relatedInformation"].as_array().cloned().unwrap_or_default().iter().map(|r| {
                            assert_eq!(r["location"]["uri"], uri.as_str());
                            json!({"range": r["location"]["range"], "message": r["message"]})
                        }).collect::<Vec<_>>(),
                        "help": help,
                    })
                })
                .collect();
            n_diags += got.len();
            if got != want {
                failures.push(format!(
                    "{}:\n--- compile\n{}\n--- server\n{}",
                    case.display(),
                    serde_json::to_string_pretty(&want).unwrap(),
                    serde_json::to_string_pretty(&got).unwrap()
                ));
            }
            client.send(&json!({"method": "textDocument/didClose", "params": {"textDocument": {"uri": uri}}}));
        }
        client.shutdown();
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    assert!(n_diags >= cases.len());
}
