// Who this tab is: the token (sessionStorage, this tab only) and the console id the watchdog
// knows the tab by.

const TOKEN_KEY = "centrifuge.token";
const CONSOLE_KEY = "centrifuge.console-id";
const STARTED_KEY = "centrifuge.started-run";
const MESSAGE_KEY = "centrifuge.login-message";

// A login URL (/?token=...) leaves the token in the address bar and the history: keep it for
// this tab and put the URL back without it.
export function takeTokenFromUrl() {
  const url = new URL(window.location.href);
  const token = url.searchParams.get("token");
  if (token === null) return;
  url.searchParams.delete("token");
  history.replaceState(history.state, "", url.pathname + url.search + url.hash);
  if (token) sessionStorage.setItem(TOKEN_KEY, token);
}

export function token() {
  return sessionStorage.getItem(TOKEN_KEY);
}

export function setToken(value) {
  sessionStorage.setItem(TOKEN_KEY, value);
}

export function forget() {
  sessionStorage.removeItem(TOKEN_KEY);
  sessionStorage.removeItem(STARTED_KEY);
}

// getRandomValues, not randomUUID: the console may be served over plain http on a LAN, where
// randomUUID does not exist (secure contexts only).
export function consoleId() {
  let id = sessionStorage.getItem(CONSOLE_KEY);
  if (!id) {
    const bytes = crypto.getRandomValues(new Uint8Array(12));
    id = "dash-" + Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
    sessionStorage.setItem(CONSOLE_KEY, id);
  }
  return id;
}

// The run this tab started survives a reload, so the reloaded page goes on sending heartbeats.
export function startedRun() {
  const value = Number(sessionStorage.getItem(STARTED_KEY));
  return Number.isInteger(value) && value > 0 ? value : null;
}

export function setStartedRun(runId) {
  if (runId === null) sessionStorage.removeItem(STARTED_KEY);
  else sessionStorage.setItem(STARTED_KEY, String(runId));
}

// Why the login screen shows, across the reload that leaves a dashboard.
export function setLoginMessage(text) {
  if (text) sessionStorage.setItem(MESSAGE_KEY, text);
}

export function takeLoginMessage() {
  const text = sessionStorage.getItem(MESSAGE_KEY) || "";
  sessionStorage.removeItem(MESSAGE_KEY);
  return text;
}
