//! Diagnostics latency after a keystroke: the server in-process on a memory connection, one
//! `didChange` (full text) at a time, timed from sending it to receiving its
//! `publishDiagnostics`. Keystrokes alternate between breaking a name (an E0303 with a
//! did-you-mean) and fixing it again.
//!
//! `cargo run --release -p evwm-lsp --example latency -- FILE...`
//! (default: the largest BEHAVIOR activity and the largest LIBERO task of `../shared/corpus`,
//! and the BEHAVIOR activity that compiles slowest).

use lsp_server::{Connection, Message, Notification};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn bddl_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            bddl_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "bddl") {
            out.push(p);
        }
    }
}

fn defaults() -> Vec<PathBuf> {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/corpus");
    let corpus = corpus.canonicalize().unwrap_or(corpus);
    let (domains, _) = evwm_stdlib::domain_set();
    let mut picks = Vec::new();
    for sub in ["behavior", "libero"] {
        let mut files = Vec::new();
        bddl_files(&corpus.join(sub), &mut files);
        files.sort();
        let size = |p: &PathBuf| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        if let Some(p) = files.iter().max_by_key(|p| size(p)) {
            picks.push(p.clone());
        }
        if sub == "behavior" {
            let cost = |p: &PathBuf| {
                let text = std::fs::read_to_string(p).unwrap_or_default();
                let t = Instant::now();
                for _ in 0..5 {
                    evwm_compiler::compile(&text, &domains);
                }
                t.elapsed()
            };
            if let Some(p) = files.iter().max_by_key(|p| cost(p)) {
                if !picks.contains(p) {
                    picks.push(p.clone());
                }
            }
        }
    }
    picks
}

fn notify(c: &Connection, method: &str, params: serde_json::Value) {
    c.sender
        .send(Notification::new(method.to_string(), params).into())
        .unwrap();
}

fn wait_diagnostics(c: &Connection) -> usize {
    loop {
        match c.receiver.recv_timeout(Duration::from_secs(10)).unwrap() {
            Message::Notification(n) if n.method == "textDocument/publishDiagnostics" => {
                return n.params["diagnostics"].as_array().map_or(0, |a| a.len())
            }
            _ => {}
        }
    }
}

fn main() {
    let files: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let files = if files.is_empty() { defaults() } else { files };
    let (server, client) = Connection::memory();
    let handle = std::thread::spawn(move || evwm_lsp::serve(server, evwm_lsp::Config::default()));
    client
        .sender
        .send(
            lsp_server::Request::new(
                0.into(),
                "initialize".into(),
                json!({"capabilities": {}, "initializationOptions": {"stdlibUris": "virtual"}}),
            )
            .into(),
        )
        .unwrap();
    client.receiver.recv().unwrap();
    notify(&client, "initialized", json!({}));
    for (i, path) in files.iter().enumerate() {
        let text = std::fs::read_to_string(path).expect("readable");
        let uri = format!("file:///latency/{i}.bddl");
        notify(
            &client,
            "textDocument/didOpen",
            json!({"textDocument": {
            "uri": uri, "languageId": "bddl", "version": 0, "text": text}}),
        );
        wait_diagnostics(&client);
        // The last name in the goal, broken by one extra letter.
        let goal = text.rfind(":goal").unwrap_or(0);
        let at = text[goal..]
            .rfind(|c: char| c.is_ascii_alphanumeric())
            .map_or(text.len(), |k| goal + k);
        let mut broken = text.clone();
        broken.insert(at, 'x');
        let n = 400;
        let mut times = Vec::with_capacity(n);
        let mut diags = (0, 0);
        for v in 1..=n {
            let t = if v % 2 == 1 { &broken } else { &text };
            let start = Instant::now();
            notify(
                &client,
                "textDocument/didChange",
                json!({
                "textDocument": {"uri": uri, "version": v}, "contentChanges": [{"text": t}]}),
            );
            let d = wait_diagnostics(&client);
            times.push(start.elapsed());
            if v % 2 == 1 {
                diags.0 = d
            } else {
                diags.1 = d
            }
        }
        times.sort();
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        println!(
            "{}: {} bytes, {} lines; {n} keystrokes: median {:.3} ms, p95 {:.3} ms, max {:.3} ms ({} diagnostics broken, {} fixed)",
            path.display(),
            text.len(),
            text.lines().count(),
            ms(times[n / 2]),
            ms(times[n * 95 / 100]),
            ms(times[n - 1]),
            diags.0,
            diags.1,
        );
    }
    client
        .sender
        .send(lsp_server::Request::new(1.into(), "shutdown".into(), json!(null)).into())
        .unwrap();
    notify(&client, "exit", json!(null));
    drop(client);
    let _ = handle.join();
}
