//! `evwm lsp`: a language server for task files.
//!
//! It speaks the Language Server Protocol over stdio (rust-analyzer's `lsp-server` scaffold and
//! the `lsp-types` protocol types) and gives an editor what `evwm compile` knows: the same
//! diagnostics (codes, ranges, help, secondary labels as related information) on every change,
//! hover (entity category and types, predicate signature and doc comment, region target and
//! box, `:verifier` option meaning and default), go-to-definition and references (entities,
//! region instances, variables, predicates into their domain file), completion (predicates in
//! formula position, entities of a fitting type in argument position, section keywords,
//! verifier options), formatting through [`evwm_compiler::fmt`], document symbols and
//! did-you-mean quick fixes. See `runtime/lsp/README.md` for editor set-up.
//!
//! Domains are resolved as `evwm compile` resolves them: the stdlib, then the extra domain
//! files (`evwm lsp --domain FILE`, `initializationOptions.domains`, the `evwm.domains`
//! setting), each replacing a stdlib domain of the same name. How stdlib sources get URIs is
//! [`StdlibUris`].
//!
//! The server never stops on a bad input: every request runs under `catch_unwind`, and a panic
//! becomes an error response.

mod analysis;
mod domains;
mod features;
mod line_index;
mod server;

pub use domains::{StdlibUris, STDLIB_SCHEME};
pub use lsp_server::Connection;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// What the server is started with.
#[derive(Clone, Debug, Default)]
pub struct Config {
    /// Extra domain sources, `(origin, text)`: what `--domain FILE` hands `evwm compile`. An
    /// origin that is a path on disk gets that file's `file://` URI.
    pub extra_domains: Vec<(String, String)>,
    /// How stdlib domain sources are addressed; `initializationOptions.stdlibUris`
    /// (`"file"` or `"virtual"`) overrides it.
    pub stdlib_uris: StdlibUris,
}

/// Serve one client over a connection until it shuts down (`shutdown` then `exit`), or the
/// connection closes. Tests pass one end of [`Connection::memory`].
pub fn serve(connection: Connection, config: Config) -> Result<(), Error> {
    server::run(&connection, config)
}

/// `evwm lsp`: serve over stdin and stdout. `extra_domains` are the `--domain` files as
/// `(origin, source text)`.
pub fn serve_stdio(extra_domains: Vec<(String, String)>) -> Result<(), Error> {
    let (connection, io) = Connection::stdio();
    let config = Config {
        extra_domains,
        ..Config::default()
    };
    server::run(&connection, config)?;
    drop(connection);
    io.join()?;
    Ok(())
}

/// The capabilities the server announces in its `initialize` reply.
pub fn capabilities() -> lsp_types::ServerCapabilities {
    server::capabilities()
}
