-- A real client: Neovim's built-in LSP client (0.7+) runs `$EVWM_LSP`, opens `$EVWM_FILE`,
-- prints the diagnostics it receives, then breaks the last name of the goal with one keystroke
-- and prints the diagnostics that come back and how long they took, then a hover and a
-- definition. Exit status 0 when all of it arrived. Run by nvim_client.sh.
local server = assert(os.getenv("EVWM_LSP"), "set EVWM_LSP")
local file = assert(os.getenv("EVWM_FILE"), "set EVWM_FILE")
local out = function(s) io.stdout:write(s .. "\n") end

vim.cmd("edit " .. vim.fn.fnameescape(file))
local buf = vim.api.nvim_get_current_buf()
local last = nil
local count = 0
local client_id = vim.lsp.start_client({
  name = "evwm",
  cmd = { server },
  root_dir = vim.fn.getcwd(),
  flags = { debounce_text_changes = 0 },
  handlers = {
    ["textDocument/publishDiagnostics"] = function(err, result, ctx, config)
      last = result
      count = count + 1
      vim.lsp.diagnostic.on_publish_diagnostics(err, result, ctx, config)
    end,
  },
})
vim.lsp.buf_attach_client(buf, client_id)

local function show(result)
  for _, d in ipairs(result.diagnostics) do
    local s, e = d.range.start, d.range["end"]
    out(string.format("  %d:%d-%d:%d %s %s", s.line + 1, s.character + 1, e.line + 1,
      e.character + 1, d.code, (d.message:gsub("\n", " | "))))
  end
end

local function fail(msg)
  out("FAILED: " .. msg)
  vim.cmd("cquit 1")
end

if not vim.wait(15000, function() return count >= 1 end, 5) then fail("no diagnostics") end
out(string.format("opened %s: %d diagnostic(s)", file, #last.diagnostics))
show(last)

-- One keystroke: an `x` after the first name of the goal that ends a list.
local lines = vim.api.nvim_buf_get_lines(buf, 0, -1, false)
local row, col, pred
local goal = 1
for i = 1, #lines do
  if lines[i]:find(":goal", 1, true) then goal = i; break end
end
for i = goal, #lines do
  local _, e = lines[i]:find("%a[%w_]*%)")
  if e then
    row, col = i - 1, e - 1
    -- The `(` of the atom holding that name (1-based, so the predicate's 0-based column).
    pred = lines[i]:sub(1, e - 1):find("%(%a[%w_]* [^()]*$")
    break
  end
end
if not row then fail("no name to break") end
local before = count
local t0 = vim.loop.hrtime()
vim.api.nvim_buf_set_text(buf, row, col, row, col, { "x" })
if not vim.wait(15000, function() return count > before end, 1) then fail("no diagnostics after the edit") end
local ms = (vim.loop.hrtime() - t0) / 1e6
out(string.format("after typing `x` at %d:%d: %d diagnostic(s) in %.2f ms", row + 1, col + 1,
  #last.diagnostics, ms))
show(last)
if #last.diagnostics == 0 then fail("the typo was not reported") end

local uri = vim.uri_from_bufnr(buf)
if pred then
  local at = { textDocument = { uri = uri }, position = { line = row, character = pred } }
  for _, r in pairs(vim.lsp.buf_request_sync(buf, "textDocument/hover", at, 5000) or {}) do
    if r.result then out("hover at the predicate: " .. (r.result.contents.value:gsub("\n+", " | "))) end
  end
  for _, r in pairs(vim.lsp.buf_request_sync(buf, "textDocument/definition", at, 5000) or {}) do
    local loc = r.result and (r.result[1] or r.result)
    if loc and loc.uri then
      out(string.format("definition of the predicate: %s line %d", loc.uri, loc.range.start.line + 1))
    end
  end
end
vim.lsp.stop_client(client_id)
vim.wait(5000, function() return vim.lsp.client_is_stopped(client_id) end, 10)
vim.cmd("qall!")
