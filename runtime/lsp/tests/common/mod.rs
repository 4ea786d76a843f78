//! A test client: the server on one end of `Connection::memory()`, every message passed
//! through the wire format (`Content-Length` framing and JSON-RPC 2.0) both ways, as over
//! stdio.
#![allow(dead_code)]

use evwm_lsp::{Config, Connection};
use lsp_server::Message;
use serde_json::{json, Value};
use std::time::Duration;

pub struct Client {
    conn: Connection,
    server: Option<std::thread::JoinHandle<Result<(), String>>>,
    barrier: u64,
}

/// Encode a message as the stdio transport does and decode it again.
fn through_wire(msg: &Message) -> (Message, Value) {
    let mut buf = Vec::new();
    msg.write(&mut buf).expect("encode");
    let text = String::from_utf8(buf.clone()).expect("utf-8");
    let body = text.split_once("\r\n\r\n").expect("framed").1;
    let value: Value = serde_json::from_str(body).expect("json body");
    let back = Message::read(&mut &buf[..])
        .expect("decode")
        .expect("a message");
    (back, value)
}

pub fn repo() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

impl Client {
    pub fn start(config: Config) -> Client {
        let (server, client) = Connection::memory();
        let handle =
            std::thread::spawn(move || evwm_lsp::serve(server, config).map_err(|e| e.to_string()));
        Client {
            conn: client,
            server: Some(handle),
            barrier: 0,
        }
    }

    fn recv(&self) -> Value {
        let msg = self
            .conn
            .receiver
            .recv_timeout(Duration::from_secs(20))
            .expect("the server replies");
        through_wire(&msg).1
    }

    fn push(&self, v: &Value) {
        let mut v = v.clone();
        v["jsonrpc"] = json!("2.0");
        let msg: Message = serde_json::from_value(v).expect("a JSON-RPC message");
        self.conn
            .sender
            .send(through_wire(&msg).0)
            .expect("server is running");
    }

    /// Send one message and return everything the server sends in answer: up to the response
    /// of a request, or up to a barrier request after a notification (the server handles
    /// messages in order, so the barrier's reply comes after every message the notification
    /// caused). `exit` returns nothing.
    pub fn send(&mut self, v: &Value) -> Vec<Value> {
        self.push(v);
        let mut out = Vec::new();
        if v["method"] == "exit" {
            return out;
        }
        let want = match v.get("id") {
            Some(id) => id.clone(),
            None => {
                self.barrier += 1;
                let id = json!(format!("barrier-{}", self.barrier));
                self.push(&json!({"id": id, "method": "$/evwm/barrier"}));
                id
            }
        };
        loop {
            let m = self.recv();
            if m.get("id") == Some(&want) && m.get("method").is_none() {
                if v.get("id").is_some() {
                    out.push(m);
                }
                return out;
            }
            out.push(m);
        }
    }

    /// Send and expect exactly one response: its `result`.
    pub fn request(&mut self, id: u64, method: &str, params: Value) -> Value {
        let got = self.send(&json!({"id": id, "method": method, "params": params}));
        let resp = got.last().expect("a response").clone();
        assert!(resp.get("error").is_none(), "{method}: {resp}");
        resp["result"].clone()
    }

    pub fn initialize(&mut self, options: Value) -> Value {
        let r = self.request(
            0,
            "initialize",
            json!({"capabilities": {}, "initializationOptions": options}),
        );
        assert!(self
            .send(&json!({"method": "initialized", "params": {}}))
            .is_empty());
        r
    }

    /// Open a document and return the diagnostics published for it.
    pub fn open(&mut self, uri: &str, text: &str) -> Vec<Value> {
        let got = self.send(&json!({"method": "textDocument/didOpen", "params": {
            "textDocument": {"uri": uri, "languageId": "bddl", "version": 1, "text": text}}}));
        published(&got, uri)
    }

    /// Wait for the server thread (after `exit`) and return how it ended.
    pub fn join(mut self) -> Result<(), String> {
        self.server.take().unwrap().join().expect("server thread")
    }

    pub fn shutdown(mut self) {
        let got = self.send(&json!({"id": 9999, "method": "shutdown"}));
        assert_eq!(got.last().unwrap()["result"], Value::Null);
        self.send(&json!({"method": "exit"}));
        let r = self.server.take().unwrap().join().expect("server thread");
        assert_eq!(r, Ok(()));
    }
}

/// The diagnostics of the last `publishDiagnostics` for `uri` among `msgs`.
pub fn published(msgs: &[Value], uri: &str) -> Vec<Value> {
    msgs.iter()
        .rev()
        .find(|m| m["method"] == "textDocument/publishDiagnostics" && m["params"]["uri"] == uri)
        .and_then(|m| m["params"]["diagnostics"].as_array().cloned())
        .unwrap_or_else(|| panic!("no diagnostics for {uri} in {msgs:?}"))
}

/// What may differ between runs and machines: the crate version.
pub fn normalise(mut v: Value) -> Value {
    if let Some(s) = v.pointer_mut("/result/serverInfo/version") {
        *s = json!("VERSION");
    }
    v
}
