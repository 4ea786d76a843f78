//! `evwm lsp` over real stdio, as an editor runs it: initialize, open a spec with a misspelt
//! name, read the diagnostics the server publishes, shut down, exit with status 0.

use std::io::Write;
use std::process::{Command, Stdio};

fn frame(v: &serde_json::Value) -> Vec<u8> {
    let body = v.to_string();
    let mut out = format!("Content-Length: {}\r\n\r\n", body.len()).into_bytes();
    out.extend_from_slice(body.as_bytes());
    out
}

/// The JSON bodies of every message in an LSP byte stream.
fn messages(mut bytes: &[u8]) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    while let Some(h) = bytes.windows(4).position(|w| w == b"\r\n\r\n") {
        let head = std::str::from_utf8(&bytes[..h]).unwrap();
        let len: usize = head
            .lines()
            .find_map(|l| l.strip_prefix("Content-Length: "))
            .and_then(|n| n.trim().parse().ok())
            .expect("a Content-Length header");
        let body = &bytes[h + 4..h + 4 + len];
        out.push(serde_json::from_slice(body).unwrap());
        bytes = &bytes[h + 4 + len..];
    }
    out
}

#[test]
fn diagnostics_over_stdio() {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(
        repo.join("specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl"),
    )
    .unwrap()
    .replace(
        "(On wine_bottle_1 wine_rack_1_top_region)",
        "(On wine_botle_1 wine_rack_1_top_region)",
    );
    assert!(text.contains("wine_botle_1"), "the goal line changed");
    let session = [
        serde_json::json!({"jsonrpc": "2.0", "id": 1, "method": "initialize", "params": {"capabilities": {}}}),
        serde_json::json!({"jsonrpc": "2.0", "method": "initialized", "params": {}}),
        serde_json::json!({"jsonrpc": "2.0", "method": "textDocument/didOpen", "params": {"textDocument": {
            "uri": "file:///nonexistent/x.bddl", "languageId": "bddl", "version": 1, "text": text}}}),
        serde_json::json!({"jsonrpc": "2.0", "id": 2, "method": "shutdown"}),
        serde_json::json!({"jsonrpc": "2.0", "method": "exit"}),
    ];
    let mut child = Command::new(env!("CARGO_BIN_EXE_evwm"))
        .arg("lsp")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    for m in &session {
        stdin.write_all(&frame(m)).unwrap();
    }
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let msgs = messages(&out.stdout);
    let diags = msgs
        .iter()
        .find(|m| m["method"] == "textDocument/publishDiagnostics")
        .expect("diagnostics published");
    let d = &diags["params"]["diagnostics"][0];
    assert_eq!(d["code"], "E0303");
    let line = text
        .lines()
        .position(|l| l.contains("wine_botle_1"))
        .unwrap();
    assert_eq!(d["range"]["start"]["line"], line as u64);
    let col = text
        .lines()
        .nth(line)
        .unwrap()
        .find("wine_botle_1")
        .unwrap();
    assert_eq!(d["range"]["start"]["character"], col as u64);
    assert_eq!(
        d["range"]["end"]["character"],
        (col + "wine_botle_1".len()) as u64
    );
    assert!(msgs.iter().any(|m| m["id"] == 2), "shutdown answered");
}
