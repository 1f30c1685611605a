// An upload's validation errors beside what they are about. The 422 body locates each issue
// (core/profile.py): a JSON profile by field path ("segments[1].rate_g_s") or, when it is not
// JSON at all, by "line L, column C"; a CSV profile by "line N", "line N: column" or
// "column name". Anything else ("(file)", "(more)") is about the whole file.

import { h } from "./dom.js";

const CSV_LINE = /^line (\d+)(?::\s*(.+))?$/;
const CSV_COLUMN = /^column (.+)$/;
const JSON_POSITION = /^line (\d+), column (\d+)$/;
const CONTEXT_LINES = 1;
const MAX_SHOWN_LINES = 400;

function issueItem(issue, prefix = "") {
  const value = issue.value === null || issue.value === undefined ? "" : ` (found ${JSON.stringify(issue.value)})`;
  return h("li", { class: "issue" }, `${prefix}${issue.rule}${value}`);
}

function issueList(issues, prefix) {
  return h("ul", { class: "issues" }, issues.map((issue) => issueItem(issue, prefix(issue))));
}

// CSV: the file's lines with their issues; long files show only the lines around an issue.
export function csvIssueView(text, issues) {
  const lines = text.replace(/^\ufeff/, "").split(/\r\n|\n|\r/);
  while (lines.length > 1 && !lines[lines.length - 1].trim()) lines.pop();
  const byLine = new Map();
  const general = [];
  for (const issue of issues) {
    const line = CSV_LINE.exec(issue.field);
    const column = CSV_COLUMN.exec(issue.field);
    const number = line ? Number(line[1]) : column ? 1 : null;
    if (number === null || number < 1 || number > lines.length) {
      general.push(issue);
      continue;
    }
    if (!byLine.has(number)) byLine.set(number, []);
    byLine.get(number).push({ ...issue, column: line ? line[2] || null : column[1] });
  }
  const shown = new Set();
  for (const number of byLine.keys()) {
    for (let k = number - CONTEXT_LINES; k <= number + CONTEXT_LINES; k++) {
      if (k >= 1 && k <= lines.length) shown.add(k);
    }
  }
  shown.add(1);
  const rows = [];
  let previous = 0;
  for (const number of [...shown].sort((a, b) => a - b).slice(0, MAX_SHOWN_LINES)) {
    if (number > previous + 1) rows.push(h("tr", { class: "gap" }, h("td", { colspan: 3 }, "…")));
    previous = number;
    const found = byLine.get(number) || [];
    rows.push(
      h(
        "tr",
        { class: found.length ? "has-issue" : null, dataset: { line: number } },
        h("th", { scope: "row" }, String(number)),
        h("td", {}, h("code", {}, lines[number - 1])),
        h("td", {}, found.length ? issueList(found, (i) => (i.column ? `${i.column}: ` : "")) : null),
      ),
    );
  }
  return view(
    general,
    h(
      "table",
      { class: "issue-table" },
      h("thead", {}, h("tr", {}, h("th", {}, "Line"), h("th", {}, "Text"), h("th", {}, "Problem"))),
      h("tbody", {}, rows),
    ),
  );
}

// JSON that does not parse: the line with a caret under the column.
function syntaxView(text, issue, match) {
  const lines = text.replace(/^\ufeff/, "").split(/\r\n|\n|\r/);
  const number = Number(match[1]);
  const column = Number(match[2]);
  const line = lines[number - 1] ?? "";
  return h(
    "div",
    { class: "syntax-issue has-issue", dataset: { line: number } },
    h("p", {}, `Line ${number}, column ${column}:`),
    h("pre", {}, h("code", {}, `${line}\n${" ".repeat(Math.max(0, column - 1))}^`)),
    issueList([issue], () => ""),
  );
}

// Field rows of a parsed JSON value: objects and arrays of objects open up, arrays of numbers
// are one row.
function fieldRows(value, path, depth, rows) {
  const isObject = value !== null && typeof value === "object" && !Array.isArray(value);
  const isObjectArray = Array.isArray(value) && value.some((v) => v !== null && typeof v === "object");
  if (path) rows.push({ path, depth, value: isObject || isObjectArray ? null : value, open: isObject || isObjectArray });
  if (isObject) {
    for (const [key, child] of Object.entries(value)) {
      fieldRows(child, path ? `${path}.${key}` : key, depth + 1, rows);
    }
  } else if (isObjectArray) {
    value.forEach((child, i) => fieldRows(child, `${path}[${i}]`, depth + 1, rows));
  }
}

// The row an issue path belongs to: itself, else its closest ancestor ("segments[0].t_s[3]" ->
// the row "segments[0].t_s"), else a new row for a field that is missing.
function rowFor(rows, path) {
  let best = null;
  for (const row of rows) {
    const p = row.path;
    if (path === p || (path.startsWith(p) && (path[p.length] === "." || path[p.length] === "["))) {
      if (best === null || p.length > best.path.length) best = row;
    }
  }
  return best;
}

export function jsonIssueView(text, issues) {
  const syntax = issues.map((i) => [i, JSON_POSITION.exec(i.field)]).find(([, m]) => m);
  if (syntax) {
    const rest = issues.filter((i) => i !== syntax[0]);
    return view(rest, syntaxView(text, syntax[0], syntax[1]));
  }
  let parsed;
  try {
    parsed = JSON.parse(text.replace(/^\ufeff/, ""));
  } catch {
    return view(issues, null);
  }
  const rows = [];
  fieldRows(parsed, "", 0, rows);
  const general = [];
  for (const issue of issues) {
    if (issue.field.startsWith("(")) {
      general.push(issue);
      continue;
    }
    let row = rowFor(rows, issue.field);
    if (row === null) {
      row = { path: issue.field, depth: 1, value: undefined, open: false, missing: true };
      rows.push(row);
    }
    (row.issues ||= []).push(issue);
  }
  const body = rows.map((row) => {
    const value = row.missing ? "(missing)" : row.open ? "" : JSON.stringify(row.value);
    const found = row.issues || [];
    return h(
      "tr",
      { class: found.length ? "has-issue" : null, dataset: { field: row.path } },
      h("th", { scope: "row", style: `padding-left:${0.5 + (row.depth - 1) * 1}em` }, row.path.replace(/^.*?([^.]+)$/, "$1")),
      h("td", {}, h("code", {}, value)),
      h(
        "td",
        {},
        found.length
          ? issueList(found, (i) => (i.field !== row.path ? `${i.field.slice(row.path.length).replace(/^\./, "")}: ` : ""))
          : null,
      ),
    );
  });
  return view(
    general,
    h(
      "table",
      { class: "issue-table" },
      h("thead", {}, h("tr", {}, h("th", {}, "Field"), h("th", {}, "Value"), h("th", {}, "Problem"))),
      h("tbody", {}, body),
    ),
  );
}

function view(general, detail) {
  return h(
    "div",
    { class: "issue-view" },
    general.length ? h("div", { class: "has-issue general", dataset: { field: "(file)" } }, issueList(general, (i) => (i.field.startsWith("(") ? "" : `${i.field}: `))) : null,
    detail,
  );
}
