//! The main loop: one thread, messages in order. Every document change is recompiled at once
//! (a LIBERO or BEHAVIOR file compiles in well under a millisecond, so there is nothing to
//! debounce) and its diagnostics are published. Each request and notification runs under
//! `catch_unwind`: a panic becomes an error response (or a log message) and the loop goes on.

use crate::analysis::{panic_message, Analysis};
use crate::domains::{self, Domains, StdlibUris};
use crate::features;
use crate::Config;
use lsp_server::{Connection, ErrorCode, Message, Notification, Request, Response, ResponseError};
use lsp_types as lsp;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

type Error = Box<dyn std::error::Error + Send + Sync>;

struct Doc {
    version: i32,
    analysis: Analysis,
}

struct Server<'c> {
    conn: &'c Connection,
    /// From the command line: (origin, text).
    cli_domains: Vec<(String, String)>,
    /// Paths from `initializationOptions.domains` or the `evwm.domains` setting.
    setting_domains: Vec<String>,
    root: Option<PathBuf>,
    stdlib_uris: Vec<String>,
    domains: Domains,
    docs: BTreeMap<String, Doc>,
}

pub fn capabilities() -> lsp::ServerCapabilities {
    lsp::ServerCapabilities {
        position_encoding: Some(lsp::PositionEncodingKind::UTF16),
        text_document_sync: Some(lsp::TextDocumentSyncCapability::Options(
            lsp::TextDocumentSyncOptions {
                open_close: Some(true),
                change: Some(lsp::TextDocumentSyncKind::FULL),
                ..Default::default()
            },
        )),
        hover_provider: Some(lsp::HoverProviderCapability::Simple(true)),
        definition_provider: Some(lsp::OneOf::Left(true)),
        references_provider: Some(lsp::OneOf::Left(true)),
        document_formatting_provider: Some(lsp::OneOf::Left(true)),
        document_symbol_provider: Some(lsp::OneOf::Left(true)),
        code_action_provider: Some(lsp::CodeActionProviderCapability::Options(
            lsp::CodeActionOptions {
                code_action_kinds: Some(vec![lsp::CodeActionKind::QUICKFIX]),
                ..Default::default()
            },
        )),
        completion_provider: Some(lsp::CompletionOptions {
            trigger_characters: Some(vec!["(".into(), " ".into(), ":".into()]),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// `domains` (paths) and `stdlibUris` from initialization options or settings, read at the
/// top level or under `evwm`.
fn option<'v>(v: &'v Value, key: &str) -> Option<&'v Value> {
    v.get(key).or_else(|| v.get("evwm")?.get(key))
}

fn string_list(v: &Value) -> Vec<String> {
    match v {
        Value::Array(a) => a
            .iter()
            .filter_map(|x| x.as_str().map(str::to_string))
            .collect(),
        Value::String(s) => vec![s.clone()],
        _ => Vec::new(),
    }
}

pub fn run(conn: &Connection, config: Config) -> Result<(), Error> {
    let (id, params) = conn.initialize_start()?;
    let init: lsp::InitializeParams = serde_json::from_value(params.clone()).unwrap_or_default();
    let opts = init.initialization_options.clone().unwrap_or(Value::Null);
    let mode = match option(&opts, "stdlibUris").and_then(Value::as_str) {
        Some("virtual") => StdlibUris::Virtual,
        Some("file") => StdlibUris::File,
        _ => config.stdlib_uris,
    };
    #[allow(deprecated)] // `root_uri`: older clients send only that
    let root = init
        .workspace_folders
        .as_ref()
        .and_then(|f| f.first())
        .map(|f| f.uri.as_str().to_string())
        .or_else(|| init.root_uri.as_ref().map(|u| u.as_str().to_string()))
        .and_then(|u| domains::uri_path(&u));
    let stdlib_uris = domains::stdlib_uris(mode);
    let mut server = Server {
        conn,
        cli_domains: config.extra_domains,
        setting_domains: option(&opts, "domains")
            .map(string_list)
            .unwrap_or_default(),
        root,
        domains: Domains::build(&[], &stdlib_uris),
        stdlib_uris,
        docs: BTreeMap::new(),
    };
    let result = json!({
        "capabilities": capabilities(),
        "serverInfo": { "name": "evwm-lsp", "version": env!("CARGO_PKG_VERSION") },
    });
    conn.initialize_finish(id, result)?;
    server.rebuild_domains();
    let mut shutting_down = false;
    for msg in &conn.receiver {
        match msg {
            Message::Request(req) if req.method == "shutdown" => {
                shutting_down = true;
                conn.sender.send(Response::new_ok(req.id, ()).into())?;
            }
            Message::Request(req) if shutting_down => {
                let e = "the server is shutting down".to_string();
                conn.sender
                    .send(Response::new_err(req.id, ErrorCode::InvalidRequest as i32, e).into())?;
            }
            Message::Request(req) => {
                let id = req.id.clone();
                let method = req.method.clone();
                let resp = match catch_unwind(AssertUnwindSafe(|| server.request(req))) {
                    Ok(Ok(result)) => Response::new_ok(id, result),
                    Ok(Err(error)) => Response {
                        id,
                        response_result: Err(error),
                    },
                    Err(panic) => Response::new_err(
                        id,
                        ErrorCode::InternalError as i32,
                        format!("evwm-lsp: `{method}` failed: {}", panic_message(&*panic)),
                    ),
                };
                conn.sender.send(resp.into())?;
            }
            Message::Notification(n) if n.method == "exit" => {
                // The protocol's exit status 1 for an `exit` without `shutdown`.
                return if shutting_down {
                    Ok(())
                } else {
                    Err("`exit` before `shutdown`".into())
                };
            }
            Message::Notification(n) => {
                let method = n.method.clone();
                if let Err(panic) = catch_unwind(AssertUnwindSafe(|| server.notification(n))) {
                    server.log(
                        lsp::MessageType::ERROR,
                        format!("evwm-lsp: `{method}` failed: {}", panic_message(&*panic)),
                    );
                }
            }
            Message::Response(_) => {}
        }
    }
    // The client went away (end of input): nothing is left to do.
    Ok(())
}

fn invalid(e: impl std::fmt::Display) -> ResponseError {
    ResponseError {
        code: ErrorCode::InvalidParams as i32,
        message: e.to_string(),
        data: None,
    }
}

fn params<P: serde::de::DeserializeOwned>(v: Value) -> Result<P, ResponseError> {
    serde_json::from_value(v).map_err(invalid)
}

fn to_value(v: impl serde::Serialize) -> Result<Value, ResponseError> {
    serde_json::to_value(v).map_err(invalid)
}

impl Server<'_> {
    fn send(&self, method: &str, params: impl serde::Serialize) {
        let _ = self
            .conn
            .sender
            .send(Notification::new(method.to_string(), params).into());
    }

    fn log(&self, typ: lsp::MessageType, message: String) {
        self.send("window/logMessage", lsp::LogMessageParams { typ, message });
    }

    fn doc(&self, uri: &lsp::Uri) -> Result<&Analysis, ResponseError> {
        self.docs
            .get(uri.as_str())
            .map(|d| &d.analysis)
            .ok_or_else(|| invalid(format!("document not open: {}", uri.as_str())))
    }

    fn offset(a: &Analysis, pos: lsp::Position) -> usize {
        a.lines.offset(&a.text, pos)
    }

    fn request(&mut self, req: Request) -> Result<Value, ResponseError> {
        match req.method.as_str() {
            "textDocument/hover" => {
                let p: lsp::HoverParams = params(req.params)?;
                let tp = p.text_document_position_params;
                let a = self.doc(&tp.text_document.uri)?;
                to_value(features::hover(
                    a,
                    &self.domains,
                    Self::offset(a, tp.position),
                ))
            }
            "textDocument/definition" => {
                let p: lsp::GotoDefinitionParams = params(req.params)?;
                let tp = p.text_document_position_params;
                let a = self.doc(&tp.text_document.uri)?;
                let off = Self::offset(a, tp.position);
                to_value(features::definition(
                    a,
                    tp.text_document.uri.as_str(),
                    &self.domains,
                    off,
                ))
            }
            "textDocument/references" => {
                let p: lsp::ReferenceParams = params(req.params)?;
                let tp = p.text_document_position;
                let a = self.doc(&tp.text_document.uri)?;
                let off = Self::offset(a, tp.position);
                let docs: Vec<(&str, &Analysis)> = self
                    .docs
                    .iter()
                    .map(|(u, d)| (u.as_str(), &d.analysis))
                    .collect();
                to_value(features::references(
                    tp.text_document.uri.as_str(),
                    &docs,
                    &self.domains,
                    off,
                    p.context.include_declaration,
                ))
            }
            "textDocument/completion" => {
                let p: lsp::CompletionParams = params(req.params)?;
                let tp = p.text_document_position;
                let a = self.doc(&tp.text_document.uri)?;
                let items = features::completion(a, &self.domains, Self::offset(a, tp.position));
                to_value(lsp::CompletionResponse::Array(items))
            }
            "textDocument/formatting" => {
                let p: lsp::DocumentFormattingParams = params(req.params)?;
                let a = self.doc(&p.text_document.uri)?;
                to_value(features::formatting(a))
            }
            "textDocument/documentSymbol" => {
                let p: lsp::DocumentSymbolParams = params(req.params)?;
                let a = self.doc(&p.text_document.uri)?;
                to_value(lsp::DocumentSymbolResponse::Nested(
                    features::document_symbols(a),
                ))
            }
            "textDocument/codeAction" => {
                let p: lsp::CodeActionParams = params(req.params)?;
                to_value(features::code_actions(p.text_document.uri.as_str(), &p))
            }
            // The text of a domain source (for `evwm-stdlib:` URIs): `{ "uri": ... }`.
            "evwm/domainSource" => {
                let uri = req
                    .params
                    .get("uri")
                    .and_then(Value::as_str)
                    .ok_or_else(|| invalid("expected `{ \"uri\": ... }`"))?;
                let f = self
                    .domains
                    .file_by_uri(uri)
                    .ok_or_else(|| invalid(format!("not a domain source: {uri}")))?;
                Ok(json!({ "text": f.text }))
            }
            // Exercises the panic guard (the tests call it).
            "evwm/internalPanic" => panic!("evwm/internalPanic was asked to panic"),
            _ => Err(ResponseError {
                code: ErrorCode::MethodNotFound as i32,
                message: format!("unhandled method {}", req.method),
                data: None,
            }),
        }
    }

    fn notification(&mut self, n: Notification) {
        match n.method.as_str() {
            "textDocument/didOpen" => {
                let Ok(p) = serde_json::from_value::<lsp::DidOpenTextDocumentParams>(n.params)
                else {
                    return;
                };
                let d = p.text_document;
                self.update(d.uri.as_str(), d.text, d.version);
            }
            "textDocument/didChange" => {
                let Ok(p) = serde_json::from_value::<lsp::DidChangeTextDocumentParams>(n.params)
                else {
                    return;
                };
                let uri = p.text_document.uri.as_str().to_string();
                let Some(doc) = self.docs.get(&uri) else {
                    return;
                };
                let mut text = doc.analysis.text.clone();
                for c in p.content_changes {
                    match c.range {
                        None => text = c.text,
                        Some(r) => {
                            // Incremental edits, should a client send them anyway.
                            let li = crate::line_index::LineIndex::new(&text);
                            let a = li.offset(&text, r.start);
                            let b = li.offset(&text, r.end).max(a);
                            text.replace_range(a..b, &c.text);
                        }
                    }
                }
                self.update(&uri, text, p.text_document.version);
            }
            "textDocument/didClose" => {
                let Ok(p) = serde_json::from_value::<lsp::DidCloseTextDocumentParams>(n.params)
                else {
                    return;
                };
                let uri = p.text_document.uri.as_str().to_string();
                if self.docs.remove(&uri).is_some() {
                    self.publish_empty(&uri);
                    if self.is_extra_domain(&uri) {
                        self.rebuild_domains();
                    }
                }
            }
            "workspace/didChangeConfiguration" => {
                let Ok(p) = serde_json::from_value::<lsp::DidChangeConfigurationParams>(n.params)
                else {
                    return;
                };
                if let Some(d) = option(&p.settings, "domains") {
                    self.setting_domains = string_list(d);
                    self.rebuild_domains();
                }
            }
            _ => {}
        }
    }

    fn publish_empty(&self, uri: &str) {
        self.send(
            "textDocument/publishDiagnostics",
            lsp::PublishDiagnosticsParams::new(features::uri(uri), Vec::new(), None),
        );
    }

    fn publish(&self, uri: &str) {
        if let Some(d) = self.docs.get(uri) {
            self.send(
                "textDocument/publishDiagnostics",
                lsp::PublishDiagnosticsParams::new(
                    features::uri(uri),
                    features::diagnostics(&d.analysis, uri),
                    Some(d.version),
                ),
            );
        }
    }

    fn update(&mut self, uri: &str, text: String, version: i32) {
        let decode_error = decode_error(uri, &text);
        let analysis = Analysis::new(
            text,
            &self.domains,
            decode_error,
            self.is_domain_source(uri),
        );
        self.docs.insert(uri.to_string(), Doc { version, analysis });
        if self.is_extra_domain(uri) {
            // Problems see the domain as it is in the editor.
            self.rebuild_domains();
        } else {
            self.publish(uri);
        }
    }

    /// A stdlib source or an extra domain file.
    fn is_domain_source(&self, uri: &str) -> bool {
        self.domains.file_by_uri(uri).is_some()
    }

    fn is_extra_domain(&self, uri: &str) -> bool {
        self.domains.files.iter().any(|f| !f.stdlib && f.uri == uri)
    }

    fn resolve(&self, path: &str) -> PathBuf {
        let p = Path::new(path);
        match (&self.root, p.is_absolute()) {
            (Some(r), false) => r.join(p),
            _ => p.to_path_buf(),
        }
    }

    /// Rebuild the domain set from the command line's and the settings' files (their text in
    /// the editor when open), then recompile and republish every open document.
    fn rebuild_domains(&mut self) {
        let mut extra = Vec::new();
        let text_of = |uri: &str, fallback: Option<String>| {
            self.docs
                .get(uri)
                .map(|d| d.analysis.text.clone())
                .or(fallback)
        };
        for (origin, text) in &self.cli_domains {
            let path = Path::new(origin);
            let uri = if path.exists() {
                domains::file_uri(path)
            } else {
                format!("evwm-domain:///{origin}")
            };
            let text = text_of(&uri, Some(text.clone())).unwrap_or_default();
            extra.push((origin.clone(), text, uri));
        }
        let mut problems = Vec::new();
        for path in &self.setting_domains {
            let full = self.resolve(path);
            let uri = domains::file_uri(&full);
            let disk = std::fs::read(&full)
                .map(|b| evwm_compiler::decode(&b).0)
                .map_err(|e| problems.push(format!("{}: {e}", full.display())))
                .ok();
            if let Some(text) = text_of(&uri, disk) {
                extra.push((path.clone(), text, uri));
            }
        }
        self.domains = Domains::build(&extra, &self.stdlib_uris);
        for (uri, r) in &self.domains.reports {
            if r.diagnostics.iter().any(|d| d.is_error()) {
                problems.push(format!(
                    "domain `{}` has errors and was not added (open {uri} to see them)",
                    r.origin
                ));
            }
        }
        for p in problems {
            self.send(
                "window/showMessage",
                lsp::ShowMessageParams {
                    typ: lsp::MessageType::WARNING,
                    message: format!("evwm: {p}"),
                },
            );
        }
        let uris: Vec<String> = self.docs.keys().cloned().collect();
        for uri in uris {
            if let Some(d) = self.docs.remove(&uri) {
                let text = d.analysis.text;
                let decode_error = decode_error(&uri, &text);
                let source = self.is_domain_source(&uri);
                let analysis = Analysis::new(text, &self.domains, decode_error, source);
                self.docs.insert(
                    uri.clone(),
                    Doc {
                        version: d.version,
                        analysis,
                    },
                );
            }
            self.publish(&uri);
        }
    }
}

/// The protocol carries text, so a file with invalid UTF-8 arrives with U+FFFD where the bad
/// bytes were. When the file on disk decodes to exactly this text, report the E0103 that
/// `evwm compile` reports for it.
fn decode_error(uri: &str, text: &str) -> Option<evwm_compiler::Diagnostic> {
    if !text.contains('\u{FFFD}') {
        return None;
    }
    let bytes = std::fs::read(domains::uri_path(uri)?).ok()?;
    let (decoded, err) = evwm_compiler::decode(&bytes);
    (decoded == text).then_some(err).flatten()
}
