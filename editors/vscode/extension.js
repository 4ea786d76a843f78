// evwm's VS Code extension: runs `evwm lsp` (setting `evwm.server.path`) for `.bddl` files.
// Stdlib domain files are opened from the cache directory the server writes them to, so
// go-to-definition into a predicate needs nothing more here. The server answers
// `evwm/domainSource` for `evwm-stdlib:` URIs should it be started with virtual ones.
const vscode = require("vscode");
const { LanguageClient, TransportKind } = require("vscode-languageclient/node");

let client;

function activate(context) {
  const config = vscode.workspace.getConfiguration("evwm");
  const command = config.get("server.path", "evwm");
  const args = ["lsp", ...config.get("server.extraArgs", [])];
  const serverOptions = {
    run: { command, args, transport: TransportKind.stdio },
    debug: { command, args, transport: TransportKind.stdio },
  };
  const clientOptions = {
    documentSelector: [{ language: "bddl" }],
    initializationOptions: { domains: config.get("domains", []) },
    // Sends `workspace/didChangeConfiguration` with `{ evwm: {...} }` when settings change.
    synchronize: { configurationSection: "evwm" },
  };
  client = new LanguageClient("evwm", "evwm language server", serverOptions, clientOptions);
  context.subscriptions.push(
    vscode.workspace.registerTextDocumentContentProvider("evwm-stdlib", {
      provideTextDocumentContent: async (uri) => {
        const r = await client.sendRequest("evwm/domainSource", { uri: uri.toString() });
        return r.text;
      },
    })
  );
  return client.start();
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
