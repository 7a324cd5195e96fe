// squeal service page: a small client of the /v1 API (no framework, no network access beyond the service).
"use strict";

const KEY_STORAGE = "squeal.apiKey";
const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);
const $ = (sel, root = document) => root.querySelector(sel);
const $$ = (sel, root = document) => Array.from(root.querySelectorAll(sel));

// ---------------------------------------------------------------- API access
class ApiFailure extends Error {
  constructor(status, detail) {
    super(typeof detail === "string" ? detail : formatDetail(detail));
    this.status = status;
    this.detail = detail;
  }
}

function formatDetail(detail) {
  if (Array.isArray(detail)) {
    return detail.map((d) => `${(d.loc || []).filter((p) => p !== "body").join(".") || "request"}: ${d.msg}`).join("; ");
  }
  return String(detail);
}

function apiKey() {
  return sessionStorage.getItem(KEY_STORAGE);
}

// JSON text of a request body; values wrapped by rawNumber() are written digit for digit (seeds up to 2^63 - 1).
function rawNumber(text) {
  return { __raw: text };
}
function toJson(body) {
  const raws = [];
  const text = JSON.stringify(body, (k, v) => {
    if (v && typeof v === "object" && "__raw" in v) {
      raws.push(v.__raw);
      return `\u0000raw${raws.length - 1}\u0000`;
    }
    return v;
  });
  return text.replace(/"\\u0000raw(\d+)\\u0000"/g, (m, i) => raws[Number(i)]);
}

async function api(path, { method = "GET", body, headers = {}, signal, key } = {}) {
  const h = { Authorization: `Bearer ${key || apiKey()}`, ...headers };
  const init = { method, headers: h, signal };
  if (body !== undefined) {
    h["Content-Type"] = "application/json";
    init.body = toJson(body);
  }
  let r;
  try {
    r = await fetch(path, init);
  } catch (err) {
    if (err.name === "AbortError") throw err;
    throw new ApiFailure(0, `the service did not answer (${err.message})`);
  }
  if (!r.ok) {
    let detail = `${r.status} ${r.statusText}`;
    try {
      const j = await r.json();
      if (j && j.detail !== undefined) detail = j.detail;
    } catch (_) { /* not JSON */ }
    if (r.status === 401 && !key) signOut(`Signed out: ${formatDetail(detail)}`);
    throw new ApiFailure(r.status, detail);
  }
  return r;
}

async function apiJson(path, opts) {
  return (await api(path, opts)).json();
}

// The synchronous requests (analyses, sweeps, figures) are computed under the service's cap on them
// (SQUEAL_MAX_SYNC_REQUESTS): while it is full they are refused with 429, for example while this page's
// own figures of a study are rendering. call() is tried again, 1, 2, 4 then every 8 s, for up to
// BUSY_RETRY_S and while wanted() holds; onWait(seconds) says when the next try is.
const BUSY_RETRY_S = 120;
async function whenNotBusy(call, { wanted = () => true, onWait = () => {} } = {}) {
  const start = Date.now();
  for (let attempt = 0; ; attempt++) {
    try {
      return await call();
    } catch (err) {
      const waitS = Math.min(2 ** attempt, 8);
      if (err.status !== 429 || !wanted() || (Date.now() - start) / 1000 + waitS > BUSY_RETRY_S) throw err;
      onWait(waitS);
      await new Promise((resolve) => { setTimeout(resolve, waitS * 1000); });
      if (!wanted()) throw err;
    }
  }
}

// --------------------------------------------------------------- following a study
// Server-Sent Events through fetch (EventSource cannot send the Authorization header); polling when the
// stream cannot be opened, breaks off before its "end" event, or stays silent longer than the service's
// keep-alive interval (15 s). At most MAX_STREAMS studies are streamed at once: a browser opens about six
// HTTP/1.1 connections to one host, and open streams must leave some for the page's other requests.
const MAX_STREAMS = 3;
const STREAM_SILENCE_MS = 35000;
let openStreams = 0;

class Follower {
  constructor(id, onStatus) {
    this.id = id;
    this.onStatus = onStatus;
    this.abort = new AbortController();
    this.stopped = false;
    this.mode = "stream";
    this.run();
  }

  stop() {
    this.stopped = true;
    this.abort.abort();
  }

  async run() {
    if (openStreams < MAX_STREAMS) {
      openStreams += 1;
      try {
        if (await this.stream()) return;
      } catch (err) {
        if (this.stopped) return;
      } finally {
        openStreams -= 1;
      }
    }
    this.mode = "polling";
    await this.poll();
  }

  // true when the study ended on the stream
  async stream() {
    const silence = new AbortController();
    const stopStream = () => silence.abort();
    this.abort.signal.addEventListener("abort", stopStream);
    let timer = setTimeout(stopStream, STREAM_SILENCE_MS);
    try {
      const r = await api(studyUrl(this.id, "/events"), {
        signal: silence.signal,
        headers: { Accept: "text/event-stream" },
      });
      if (!r.body || !r.body.getReader) return false;
      return await this.read(r.body.pipeThrough(new TextDecoderStream()).getReader(), () => {
        clearTimeout(timer);
        timer = setTimeout(stopStream, STREAM_SILENCE_MS);
      });
    } finally {
      clearTimeout(timer);
      this.abort.signal.removeEventListener("abort", stopStream);
    }
  }

  async read(reader, heard) {
    let buffer = "";
    for (;;) {
      const { value, done } = await reader.read();
      if (done) return false;
      heard();
      buffer += value.replace(/\r\n/g, "\n");
      let cut;
      while ((cut = buffer.indexOf("\n\n")) >= 0) {
        const block = buffer.slice(0, cut);
        buffer = buffer.slice(cut + 2);
        let event = "message";
        const data = [];
        for (const line of block.split("\n")) {
          if (line.startsWith("event:")) event = line.slice(6).trim();
          else if (line.startsWith("data:")) data.push(line.slice(5).replace(/^ /, ""));
        }
        if (!data.length || (event !== "progress" && event !== "end")) continue;
        const status = JSON.parse(data.join("\n"));
        this.onStatus(status, this.mode);
        if (event === "end" || TERMINAL.has(status.status)) {
          this.stopped = true;
          return true;
        }
      }
    }
  }

  async poll() {
    let delay = 1000;
    while (!this.stopped) {
      try {
        const status = await apiJson(studyUrl(this.id), { signal: this.abort.signal });
        this.onStatus(status, this.mode);
        if (TERMINAL.has(status.status)) return;
        delay = 1000;
      } catch (err) {
        if (this.stopped || err.status === 401 || err.status === 404) return;
        delay = Math.min(delay * 2, 15000);
      }
      await new Promise((res) => setTimeout(res, delay));
    }
  }
}

const followers = new Set();
function follow(id, onStatus) {
  const f = new Follower(id, onStatus);
  followers.add(f);
  return f;
}
function stopFollowing() {
  for (const f of followers) f.stop();
  followers.clear();
}

// ---------------------------------------------------------------- small helpers
function studyUrl(id, tail = "") {
  return `/v1/studies/${encodeURIComponent(id)}${tail}`;
}

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) e.append(c);
  return e;
}

function fmt(x, digits = 4) {
  if (x === null || x === undefined) return "";
  if (typeof x !== "number") return String(x);
  if (x === 0) return "0";
  const a = Math.abs(x);
  return a >= 1e-3 && a < 1e6 ? String(Number(x.toPrecision(digits))) : x.toExponential(digits - 1);
}

function pct(done, total) {
  return total ? Math.floor((100 * done) / total) : 0;
}

function notice(text) {
  const n = $("#notice");
  n.textContent = text || "";
  n.hidden = !text;
}

function setBusy(button, busy) {
  button.disabled = busy;
  button.setAttribute("aria-busy", busy ? "true" : "false");
}

// A typed-in token as the API should see it: a number when it reads as one, else the text itself, so that
// the service's validation names the problem in its own words.
function token(text) {
  const t = text.trim();
  if (t === "") return undefined;
  return /^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/.test(t) ? Number(t) : t;
}
function integerToken(text) {
  const t = text.trim();
  if (/^\d+$/.test(t) && !Number.isSafeInteger(Number(t))) return rawNumber(t);
  return token(t);
}
function listToken(text) {
  return text.split(/[\s,;]+/).filter((s) => s !== "").map(token);
}

class FormError extends Error {
  constructor(loc, message) {
    super(message);
    this.loc = loc;
  }
}

// "name = value" lines or a JSON object
function parseParams(text) {
  const t = text.trim();
  if (t === "") return {};
  if (t.startsWith("{")) {
    try {
      return JSON.parse(t);
    } catch (err) {
      throw new FormError(["params"], `not a JSON object: ${err.message}`);
    }
  }
  const out = {};
  t.split("\n").forEach((line, i) => {
    const s = line.trim();
    if (s === "" || s.startsWith("#")) return;
    const m = /^([A-Za-z_][A-Za-z0-9_]*)\s*[=:]\s*(.+)$/.exec(s);
    if (!m) throw new FormError(["params"], `line ${i + 1}: write name = value (got ${JSON.stringify(s)})`);
    out[m[1]] = token(m[2]);
  });
  return out;
}

function omitUndefined(obj) {
  return Object.fromEntries(Object.entries(obj).filter(([, v]) => v !== undefined));
}

// Show errors of the API (422 detail list) or of the page next to the fields of a form.
function clearErrors(form) {
  $$(".error", form).forEach((p) => { p.textContent = ""; });
  $$("[aria-invalid]", form).forEach((i) => i.removeAttribute("aria-invalid"));
}

function showErrors(form, err) {
  const items = err instanceof FormError ? [{ loc: ["body", ...err.loc], msg: err.message }]
    : Array.isArray(err.detail) ? err.detail : [{ loc: [], msg: err.message }];
  const formError = $(".form-error", form);
  const loose = [];
  let first = null;
  for (const item of items) {
    const loc = (item.loc || []).slice(item.loc && item.loc[0] === "body" ? 1 : 0).map(String);
    let field = null;
    for (let n = loc.length; n > 0 && !field; n--) {
      field = form.querySelector(`.field[data-loc="${loc.slice(0, n).join(".")}"], fieldset[data-loc="${loc.slice(0, n).join(".")}"]`);
    }
    const depth = field ? field.dataset.loc.split(".").length : 0;
    const rest = loc.slice(depth).map((part) => (/^\d+$/.test(part) ? `item ${Number(part) + 1}` : part));
    const detail = rest.length ? `${rest.join(" ")}: ` : "";
    if (!field || (item.loc && item.loc[0] === "header")) {
      loose.push(formatDetail([item]));
      continue;
    }
    const p = field.tagName === "FIELDSET" ? $(":scope > .error", field) : $(".error", field);
    p.textContent = (p.textContent ? `${p.textContent} ` : "") + detail + item.msg;
    const input = field.tagName === "FIELDSET" ? null : $("input, select, textarea", field);
    if (input) {
      input.setAttribute("aria-invalid", "true");
      first = first || input;
    }
  }
  if (loose.length) formError.textContent = `${err.status ? `${err.status}: ` : ""}${loose.join("; ")}`;
  else if (!first) formError.textContent = err.message;
  if (first) first.focus();
}

function idempotencyKey() {
  const b = crypto.getRandomValues(new Uint8Array(16));
  return `web-${Array.from(b, (x) => x.toString(16).padStart(2, "0")).join("")}`;
}

function downloadBlob(blob, name) {
  const url = URL.createObjectURL(blob);
  const a = el("a", { href: url, download: name });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}

// The grid's coordinates: the lists of the study's grid that the page knows how to name, in grid order.
const AXES = {
  mu: { title: "friction coefficient μ", label: (v) => `μ = ${v}`, short: "μ", unit: "" },
  sigma_mpa: { title: "standard deviation σ (MPa)", label: (v) => `σ = ${v} MPa`, short: "σ", unit: " MPa" },
  patch_mm: { title: "patch size (mm)", label: (v) => `patch ${v} mm`, short: "patch", unit: " mm" },
  correlation_mm: {
    title: "correlation length (mm)", label: (v) => `correlation ${v} mm`, short: "correlation", unit: " mm",
  },
};

function gridAxes(grid) {
  return Object.keys(AXES).filter((k) => Array.isArray(grid[k]));
}

function gridText(grid) {
  const text = gridAxes(grid).map((k) => `${AXES[k].short} ${grid[k].join(", ")}${AXES[k].unit}`).join(" × ");
  return grid.kernel ? `${text} (${grid.kernel} kernel, ${grid.marginal} marginal)` : text; // correlated (spec 11)
}

// The plotting library (4.8 MB) loads in the background, so that the page is usable before it has arrived.
let plotlyLoading = null;
function plotly() {
  if (!plotlyLoading) {
    plotlyLoading = new Promise((resolve, reject) => {
      document.head.append(el("script", {
        src: "/ui/static/plotly.min.js",
        onload: () => resolve(window.Plotly),
        onerror: () => {
          plotlyLoading = null;
          reject(new Error("the plotting library did not load"));
        },
      }));
    });
  }
  return plotlyLoading;
}

async function plot(id, traces, layout) {
  try {
    await (await plotly()).react(id, traces, layout, PLOT_CONFIG);
  } catch (err) {
    notice(`Could not draw the plot: ${err.message}`);
  }
}

const PLOT_CONFIG = { displaylogo: false, responsive: true };

// ---------------------------------------------------------------- sign in / out
function signOut(message) {
  sessionStorage.removeItem(KEY_STORAGE);
  stopFollowing();
  location.hash = "#/signin";
  route();
  if (message) $("#signin-error").textContent = message;
}

async function signIn(event) {
  event.preventDefault();
  const input = $("#signin-key");
  const error = $("#signin-error");
  const button = $("#signin-submit");
  error.textContent = "";
  input.removeAttribute("aria-invalid");
  const key = input.value.trim();
  if (!key) {
    error.textContent = "Enter an API key.";
    input.setAttribute("aria-invalid", "true");
    input.focus();
    return;
  }
  setBusy(button, true);
  try {
    await api("/v1/studies?limit=1", { key });
    sessionStorage.setItem(KEY_STORAGE, key);
    input.value = "";
    location.hash = "#/studies";
  } catch (err) {
    error.textContent = err.status ? `${err.status}: ${err.message}` : err.message;
    input.setAttribute("aria-invalid", "true");
    input.focus();
  } finally {
    setBusy(button, false);
  }
}

// ---------------------------------------------------------------- studies list
const listState = { cursors: [null], page: 0 };

function resetList() {
  listState.cursors = [null];
  listState.page = 0;
}

function progressCell(study) {
  const bar = el("progress", {
    max: study.progress.total || 1,
    value: study.progress.done,
    "aria-label": `progress of study ${study.id}`,
  });
  const text = el("span", { class: "progress-text", text: `${pct(study.progress.done, study.progress.total)} %` });
  return el("div", { class: "progress-cell" }, bar, text);
}

function updateRow(row, study) {
  const badge = $(".badge", row);
  badge.textContent = study.status;
  badge.className = `badge ${study.status}`;
  const bar = $("progress", row);
  bar.max = study.progress.total || 1;
  bar.value = study.progress.done;
  $(".progress-text", row).textContent = `${pct(study.progress.done, study.progress.total)} %`;
  row.dataset.status = study.status;
  const cancel = $("button.danger", row);
  if (cancel) cancel.hidden = TERMINAL.has(study.status);
}

async function cancelStudy(id) {
  try {
    const study = await apiJson(studyUrl(id), { method: "DELETE" });
    notice(`Study ${id} cancelled (${study.points.done} of ${study.points.total} grid points finished).`);
    return study;
  } catch (err) {
    notice(`Could not cancel study ${id}: ${err.message}`);
    return null;
  }
}

async function showStudies() {
  stopFollowing();
  const tbody = $("#studies-table tbody");
  const limit = $("#studies-limit").value;
  const status = $("#studies-status").value;
  const cursor = listState.cursors[listState.page];
  const q = new URLSearchParams({ limit });
  if (cursor) q.set("cursor", cursor);
  if (status) q.set("status", status);
  let page;
  try {
    page = await apiJson(`/v1/studies?${q}`);
  } catch (err) {
    if (err.status !== 401) notice(`Could not list studies: ${err.message}`);
    return;
  }
  tbody.replaceChildren();
  for (const s of page.data) {
    const row = el("tr", { "data-id": s.id },
      el("td", {}, el("a", { href: `#/studies/${s.id}`, text: s.id })),
      el("td", { class: "wide-only", text: s.created_at.replace("T", " ").slice(0, 19) }),
      el("td", { class: "wide-only", text: `${s.points.total} point${s.points.total === 1 ? "" : "s"} × ${s.samples} samples` }),
      el("td", {}, el("span", { class: `badge ${s.status}`, text: s.status })),
      el("td", {}, progressCell(s)),
      el("td", {}, el("button", {
        type: "button",
        class: "danger",
        text: "Cancel",
        "aria-label": `Cancel study ${s.id}`,
        hidden: TERMINAL.has(s.status),
        onclick: async (e) => {
          setBusy(e.currentTarget, true);
          const done = await cancelStudy(s.id);
          if (done) updateRow(row, done);
        },
      })));
    tbody.append(row);
    updateRow(row, s);
    if (!TERMINAL.has(s.status)) follow(s.id, (st) => updateRow(row, st));
  }
  $("#studies-empty").hidden = page.data.length > 0 || listState.page > 0;
  listState.cursors[listState.page + 1] = page.next_cursor;
  $("#studies-older").disabled = !page.next_cursor;
  $("#studies-newer").disabled = listState.page === 0;
  $("#studies-page").textContent = `Page ${listState.page + 1}`;
}

// ---------------------------------------------------------------- new study
let studyIdempotencyKey = idempotencyKey();
let submitting = null;

function studyBody() {
  const f = $("#study-form");
  return omitUndefined({
    preset: f.preset.value,
    params: parseParams(f.params.value),
    grid: f.kind.value === "correlated"
      ? {
        mu: listToken(f.mu.value),
        sigma_mpa: listToken(f.sigma_mpa.value),
        correlation_mm: listToken(f.correlation_mm.value),
        kernel: f.kernel.value,
        marginal: f.marginal.value,
      }
      : { mu: listToken(f.mu.value), sigma_mpa: listToken(f.sigma_mpa.value), patch_mm: listToken(f.patch_mm.value) },
    samples: integerToken(f.samples.value),
    seed: integerToken(f.seed.value),
    tolerance: token(f.tolerance.value),
    // a transient study (spec section 15) when a maximum duration is given
    transient_max_ms: token(f.transient_max_ms.value),
    audible_velocity_m_per_s: token(f.audible_velocity_m_per_s.value),
  });
}

// Patch fields take patch sizes; correlated fields correlation lengths, a kernel and a marginal law.
function syncKind(form) {
  const kind = form.kind.value;
  const on = !form.random || form.random.checked;
  for (const e of $$("[data-kind]", form)) e.hidden = e.dataset.kind !== kind;
  form.kernel.disabled = !on || kind !== "correlated";
  form.marginal.disabled = !on || kind !== "correlated";
}

async function submitStudy(event) {
  event.preventDefault();
  const form = $("#study-form");
  if (submitting) return submitting; // a second click while the first is on its way: the same submission
  const button = $("#study-submit");
  clearErrors(form);
  submitting = (async () => {
    setBusy(button, true);
    try {
      const body = studyBody();
      const study = await apiJson("/v1/studies", {
        method: "POST",
        body,
        headers: { "Idempotency-Key": studyIdempotencyKey },
      });
      studyIdempotencyKey = idempotencyKey();
      notice(`Study ${study.id} submitted.`);
      location.hash = `#/studies/${study.id}`;
    } catch (err) {
      if (err.status !== 401) showErrors(form, err);
    } finally {
      setBusy(button, false);
      submitting = null;
    }
  })();
  return submitting;
}

// ---------------------------------------------------------------- one study
let currentStudy = null;

function renderFacts(dl, facts) {
  dl.replaceChildren(...facts.flatMap(([k, v]) => [el("dt", { text: k }), el("dd", { text: v })]));
}

// How far the points that were running got when a study was cancelled or failed (the API's partial_points).
function partialText(study) {
  const partial = study.partial_points || [];
  if (!partial.length || !TERMINAL.has(study.status)) return "";
  const items = partial.map((p) => {
    const size = p.patch_mm !== null ? `patch ${p.patch_mm} mm` : `l ${p.correlation_mm} mm`;
    return `μ ${p.mu}, σ ${p.sigma_mpa} MPa, ${size}: ${p.samples.done} of ${p.samples.total} samples`;
  });
  return `; unfinished: ${items.join("; ")}`;
}

function renderStudyStatus(study, mode) {
  currentStudy = study;
  renderFacts($("#study-facts"), [
    ["grid", gridText(study.grid)],
    ["samples per point", String(study.samples)],
    ["seed", String(study.seed)],
    ...(study.transient_max_ms == null ? [] : [
      ["transient", `each sample to its first peak or ${fmt(study.transient_max_ms)} ms; audible above ` +
        `${fmt(study.audible_velocity_m_per_s)} m/s`]]),
    ["preset", `${study.preset}${Object.keys(study.params).length ? ` + ${JSON.stringify(study.params)}` : ""}`],
    ["created", study.created_at],
    ["finished", study.finished_at || "—"],
  ]);
  const bar = $("#study-progress");
  bar.max = study.progress.total || 1;
  bar.value = study.progress.done;
  $("#study-progress-text").textContent =
    `${study.progress.done} of ${study.progress.total} samples (${pct(study.progress.done, study.progress.total)} %), ` +
    `${study.points.done} of ${study.points.total} points${mode === "polling" ? " (polling)" : ""}` +
    partialText(study);
  const badge = $("#study-status");
  badge.textContent = study.status;
  badge.className = `badge ${study.status}`;
  $("#study-error").textContent = study.error || "";
  $("#study-cancel").hidden = TERMINAL.has(study.status);
  if (TERMINAL.has(study.status)) loadResult(study);
}

async function showStudy(id) {
  stopFollowing();
  $("#study-title").textContent = `Study ${id}`;
  $("#study-result").hidden = true;
  $("#study-progress-text").textContent = "";
  try {
    const study = await apiJson(studyUrl(id));
    renderStudyStatus(study);
    if (!TERMINAL.has(study.status)) follow(id, renderStudyStatus);
  } catch (err) {
    if (err.status !== 401) notice(`Could not open study ${id}: ${err.message}`);
  }
}

let resultPoints = [];
let resultLoadedFor = null;

async function loadResult(study) {
  if (resultLoadedFor === study.id) return;
  resultLoadedFor = study.id;
  if (study.points.done === 0) return;
  try {
    const result = await apiJson(studyUrl(study.id, "/result"));
    resultPoints = result.points;
  } catch (err) {
    resultLoadedFor = null;
    notice(`Could not load the result: ${err.message}`);
    return;
  }
  $("#study-result").hidden = false;
  const g = study.grid;
  plotAxes = gridAxes(g);
  for (const option of $$("#plot-x option")) option.hidden = !plotAxes.includes(option.value);
  const best = plotAxes.reduce((a, b) => (g[b].length > g[a].length ? b : a), plotAxes.includes("sigma_mpa") ? "sigma_mpa" : plotAxes[0]);
  $("#plot-x").value = best;
  $("#plot-logx").checked = best !== "mu" && Math.max(...g[best]) / Math.min(...g[best]) >= 20;
  $("[data-download='unstable-vs-patch']").textContent =
    `PNG: vs ${g.correlation_mm ? "correlation length" : "patch"}`;
  drawStudyPlot();
  renderFreqTable(resultPoints);
  loadFigures(study.id, ["unstable-vs-sigma", "unstable-vs-patch"]);
}

let plotAxes = [];

function drawStudyPlot() {
  const x = $("#plot-x").value;
  const others = plotAxes.filter((k) => k !== x);
  const groups = new Map();
  for (const p of resultPoints) {
    const key = others.map((k) => p[k]).join("|");
    if (!groups.has(key)) groups.set(key, { name: others.map((k) => AXES[k].label(p[k])).join(", "), pts: [] });
    groups.get(key).pts.push(p);
  }
  // a transient study (spec section 15): the audible fraction beside the unstable one, same colour, dashed
  const audible = resultPoints.length > 0 && resultPoints.every((p) => p.transient);
  const traces = Array.from(groups.values(), (g, i) => {
    const pts = g.pts.sort((a, b) => a[x] - b[x]);
    const color = PALETTE[i % PALETTE.length];
    const trace = (what, frac, ci, dash, symbol) => ({
      type: "scatter",
      mode: "lines+markers",
      name: audible ? `${g.name}${g.name ? ", " : ""}${what}` : g.name,
      legendgroup: g.name,
      line: { color, dash },
      marker: { color, symbol, size: symbol === "circle" ? 6 : 10 },
      x: pts.map((p) => p[x]),
      y: pts.map(frac),
      error_y: {
        type: "data",
        symmetric: false,
        array: pts.map((p) => ci(p)[1] - frac(p)),
        arrayminus: pts.map((p) => frac(p) - ci(p)[0]),
        color,
      },
      hovertemplate: `${AXES[x].title}: %{x}<br>${what} fraction: %{y:.4f}<extra>%{fullData.name}</extra>`,
    });
    const unstable = trace("unstable", (p) => p.unstable_fraction, (p) => p.ci95, "solid", "circle");
    if (!audible) return [unstable];
    // open diamonds: visible where the audible fraction equals the unstable one
    const heard = trace("audible", (p) => p.transient.audible_fraction, (p) => p.transient.audible_ci95, "dash",
      "diamond-open");
    return [unstable, heard];
  }).flat();
  $("#study-plot-title").textContent = audible
    ? "Unstable and audible fractions (95 % intervals)" : "Unstable fraction (95 % interval)";
  const layout = {
    margin: { t: 20, r: 10, b: 50, l: 60 },
    xaxis: { title: { text: AXES[x].title }, type: $("#plot-logx").checked ? "log" : "linear" },
    yaxis: { title: { text: audible ? "fraction of samples" : "unstable fraction" }, range: [0, 1.02] },
    legend: { orientation: "h", y: -0.25 },
    showlegend: true,
  };
  return plot("study-plot", traces, layout);
}

const STATS = ["min", "p05", "p50", "mean", "p95", "max"];
// Plotly's default colours (one per curve group; the audible curve takes its group's)
const PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
  "#17becf"];

function renderFreqTable(points) {
  const head = [...plotAxes.map((k) => `${AXES[k].short}${AXES[k].unit ? ` (${AXES[k].unit.trim()})` : ""}`),
    "unstable", "95 % interval", "mode", ...STATS];
  $("#freq-table thead").replaceChildren(el("tr", {}, ...head.map((h) => el("th", { scope: "col", text: h }))));
  const tbody = $("#freq-table tbody");
  tbody.replaceChildren();
  for (const p of points) {
    p.modes.forEach((m, i) => {
      const f = m.frequency_hz;
      const first = i === 0;
      tbody.append(el("tr", { class: first ? "group-start" : undefined },
        ...plotAxes.map((k) => el("td", { class: "num", text: first ? fmt(p[k]) : "" })),
        el("td", { class: "num", text: first ? `${p.unstable} / ${p.samples}` : "" }),
        el("td", { class: "num", text: first ? `${fmt(p.ci95[0], 3)} – ${fmt(p.ci95[1], 3)}` : "" }),
        el("td", { class: "num", text: String(i + 1) }),
        ...STATS.map((s) => el("td", { class: "num", text: fmt(f[s], 6) }))));
    });
  }
}

// A figure is rendered by a worker under the synchronous requests' cap (see whenNotBusy), so the page
// asks for one figure at a time, and only while the study is the one shown.
async function loadFigure(id, name) {
  const img = $(`#fig-${name}`);
  img.removeAttribute("src");
  try {
    const r = await whenNotBusy(() => api(studyUrl(id, `/figures/${name}.png`)), {
      wanted: () => currentStudy && currentStudy.id === id,
    });
    img.src = URL.createObjectURL(await r.blob());
  } catch (err) {
    img.alt = `${name}: ${err.message}`;
  }
}

async function loadFigures(id, names) {
  for (const name of names) {
    if (!currentStudy || currentStudy.id !== id) return;
    await loadFigure(id, name);
  }
}

async function download(kind) {
  const id = currentStudy && currentStudy.id;
  if (!id) return;
  const spec = {
    csv: [studyUrl(id, "/result.csv"), `study-${id}.csv`],
    json: [studyUrl(id, "/result"), `study-${id}.json`],
    "unstable-vs-sigma": [studyUrl(id, "/figures/unstable-vs-sigma.png"), `study-${id}-unstable-vs-sigma.png`],
    "unstable-vs-patch": [studyUrl(id, "/figures/unstable-vs-patch.png"), `study-${id}-unstable-vs-patch.png`],
  }[kind];
  try {
    const blob = await (await api(spec[0])).blob();
    downloadBlob(blob, spec[1]);
    notice(`Downloaded ${spec[1]}.`);
  } catch (err) {
    notice(`Download failed: ${err.message}`);
  }
}

// ---------------------------------------------------------------- analysis and sweep
function fieldPart(form) {
  if (!form.random.checked) return undefined;
  const common = { sigma_mpa: token(form.sigma_mpa.value), seed: integerToken(form.seed.value) };
  if (form.kind.value !== "correlated") return omitUndefined({ ...common, patch_mm: token(form.patch_mm.value) });
  return omitUndefined({
    ...common,
    kernel: form.kernel.value,
    correlation_mm: token(form.correlation_mm.value),
    marginal: form.marginal.value,
  });
}

function syncRandom(form) {
  const on = form.random.checked;
  $$("fieldset .field input, fieldset .field select", form).forEach((i) => { i.disabled = !on; });
  syncKind(form);
}

async function runForm(form, button, path, body, onResult) {
  clearErrors(form);
  setBusy(button, true);
  const note = $(".form-error", form);
  try {
    const payload = body();
    const result = await whenNotBusy(() => apiJson(path, { method: "POST", body: payload }), {
      onWait: (s) => { note.textContent = `The service is busy computing other requests: trying again in ${s} s.`; },
    });
    note.textContent = "";
    onResult(result);
  } catch (err) {
    note.textContent = "";
    if (err.status !== 401) showErrors(form, err);
  } finally {
    setBusy(button, false);
  }
}

function submitAnalysis(event) {
  event.preventDefault();
  const f = $("#analysis-form");
  const body = () => omitUndefined({
    mu: token(f.mu.value),
    preset: f.preset.value,
    params: parseParams(f.params.value),
    field: fieldPart(f),
  });
  return runForm(f, $("#analysis-submit"), "/ui/api/analysis", body, renderAnalysis);
}

function analysisModel() {
  const f = $("#analysis-form");
  return omitUndefined({
    mu: token(f.mu.value),
    preset: f.preset.value,
    params: parseParams(f.params.value),
    field: fieldPart(f),
  });
}

function submitTransient(event) {
  event.preventDefault();
  const f = $("#transient-form");
  const body = () => omitUndefined({
    ...analysisModel(),
    duration_ms: token(f.duration_ms.value),
    perturbation_m: token(f.perturbation_m.value),
    series_points: 2000,
  });
  return runForm(f, $("#transient-submit"), "/v1/transients", body, renderTransient);
}

// The transient (spec section 15): disc displacement about its equilibrium with the envelope, contact length.
function renderTransient(data) {
  const s = data.summary;
  const y0 = s.equilibrium_disc_displacement_m;
  $("#transient-result").hidden = false;
  renderFacts($("#transient-facts"), [
    ["modes' growth rate", `${fmt(s.cea_growth_rate_per_s)} 1/s`],
    ["fitted envelope growth", s.growth_rate_fit_per_s == null ? "—" : `${fmt(s.growth_rate_fit_per_s)} 1/s`],
    ["first peak", `${fmt(s.first_peak_disc_displacement_m)} m at ${fmt(s.first_peak_time_s * 1e3)} ms`],
    ["peak disc velocity", `${fmt(s.peak_disc_velocity_m_per_s)} m/s`],
    ["RMS disc velocity (last half)", `${fmt(s.rms_disc_velocity_m_per_s)} m/s`],
    ["columns in contact", `${s.equilibrium_contact_columns} at rest, at least ${s.min_contact_columns}` +
      `${s.separated ? " (the pad separated)" : ""}`],
    ["dominant frequency", s.dominant_frequency_hz == null ? "—"
      : `${fmt(s.dominant_frequency_hz, 6)} Hz${s.dominant_branch ? ` (${s.dominant_branch.replace(/_/g, " ")})` : ""}`],
  ]);
  const ms = (t) => t.map((v) => v * 1e3);
  const ser = data.series;
  const env = data.envelope;
  const layout = (title) => ({
    margin: { t: 20, r: 10, b: 50, l: 80 },
    xaxis: { title: { text: "time (ms)" } },
    yaxis: { title: { text: title }, exponentformat: "e" },
    legend: { orientation: "h", y: -0.25 },
  });
  plot("transient-plot", [
    { type: "scatter", mode: "lines", name: "disc displacement − equilibrium", x: ms(ser.t_s),
      y: ser.disc_displacement_m.map((v) => v - y0), line: { width: 1 } },
    { type: "scatter", mode: "lines", name: "envelope", x: ms(env.t_s), y: env.envelope_m, line: { color: "#a4161a" } },
    { type: "scatter", mode: "lines", name: "−envelope", x: ms(env.t_s), y: env.envelope_m.map((v) => -v),
      line: { color: "#a4161a" }, showlegend: false },
  ], layout("disc displacement (m)"));
  plot("transient-contact-plot", [
    { type: "scatter", mode: "lines", name: "contact length", x: ms(ser.t_s),
      y: ser.contact_length_m.map((v) => v * 1e3), line: { shape: "hv" } },
  ], layout("contact length (mm)"));
}

function renderAnalysis(data) {
  const a = data.analysis;
  $("#analysis-result").hidden = false;
  $("#transient-result").hidden = true; // a transient belongs to the analysis it was run from
  renderFacts($("#analysis-facts"), [
    ["friction coefficient μ", fmt(a.mu)],
    ["unstable", a.unstable ? "yes" : "no"],
    ["normal force", `${fmt(a.normal_force_n)} N`],
    ["contact length", `${fmt(a.contact_length_m * 1e3)} mm`],
    ["max pressure", `${fmt(a.max_pressure_pa / 1e6)} MPa`],
  ]);
  $("#modes-table tbody").replaceChildren(...a.modes.map((m, i) => el("tr", {},
    el("td", { class: "num", text: String(i + 1) }),
    el("td", { class: "num", text: fmt(m.frequency_hz, 6) }),
    el("td", { class: "num", text: fmt(m.growth_rate_per_s) }),
    el("td", { class: "num", text: fmt(m.damping_ratio) }),
    el("td", { text: m.unstable ? "yes" : "no" }),
    el("td", { class: "num", text: fmt(m.participation.disc, 3) }),
    el("td", { class: "num", text: fmt(m.participation.pad_translation, 3) }),
    el("td", { class: "num", text: fmt(m.participation.pad_tilt, 3) }))));
  const p = data.pressure;
  plot("pressure-plot", [{
    type: "heatmap",
    x: p.x_mm,
    y: p.z_mm,
    z: p.pressure_mpa,
    colorscale: "Viridis",
    colorbar: { title: { text: "MPa" } },
    hovertemplate: "x %{x} mm, z %{y} mm<br>%{z:.4g} MPa<extra></extra>",
  }], {
    margin: { t: 20, r: 10, b: 50, l: 60 },
    xaxis: { title: { text: "x from the pad centre (mm; leading edge left)" }, constrain: "domain" },
    yaxis: { title: { text: "z (mm)" }, scaleanchor: "x", constrain: "domain" },
  });
}

function submitSweep(event) {
  event.preventDefault();
  const f = $("#sweep-form");
  const body = () => omitUndefined({
    mu_start: token(f.mu_start.value),
    mu_stop: token(f.mu_stop.value),
    mu_step: token(f.mu_step.value),
    preset: f.preset.value,
    params: parseParams(f.params.value),
    field: fieldPart(f),
  });
  return runForm(f, $("#sweep-submit"), "/v1/sweeps", body, renderSweep);
}

function renderSweep(s) {
  $("#sweep-result").hidden = false;
  const mus = s.points.map((p) => p.mu);
  // the tracked branches (spec section 14): each branch's mode at every point, by name
  const branches = s.branches || [];
  const branch = (key) => branches.map((b) => ({
    type: "scatter",
    mode: "lines",
    name: b.name.replace(/_/g, " "),
    x: mus,
    y: s.points.map((p, i) => p.modes[b.mode_index[i]][key]),
  }));
  const shapes = s.lock_in.map((w) => ({
    type: "rect", xref: "x", yref: "paper", x0: w.mu_start, x1: w.mu_end, y0: 0, y1: 1,
    fillcolor: "rgba(164, 22, 26, 0.12)", line: { width: 0 },
  }));
  const layout = (title) => ({
    margin: { t: 20, r: 10, b: 50, l: 70 },
    xaxis: { title: { text: "friction coefficient μ" } },
    yaxis: { title: { text: title } },
    shapes,
    legend: { orientation: "h", y: -0.25 },
  });
  $("#lockin-none").hidden = s.lock_in.length > 0;
  $("#lockin-table").hidden = s.lock_in.length === 0;
  $("#lockin-table tbody").replaceChildren(...s.lock_in.map((w) => el("tr", {},
    el("td", { class: "num", text: `${w.open_start ? "≤ " : ""}${fmt(w.mu_start, 5)}` }),
    el("td", { class: "num", text: `${w.open_end ? "≥ " : ""}${fmt(w.mu_end, 5)}` }),
    el("td", { text: w.modes.map((m) => m.replace(/_/g, " ")).join(" + ") }))));
  plot("sweep-freq-plot", branch("frequency_hz"), layout("frequency (Hz)"));
  plot("sweep-growth-plot", branch("growth_rate_per_s"), layout("growth rate (1/s)"));
}

// ---------------------------------------------------------------- views
function showView(name) {
  for (const v of $$(".view")) v.hidden = v.id !== `view-${name}`;
  for (const a of $$("#nav a")) {
    if (a.dataset.view === name || (name === "study" && a.dataset.view === "studies")) a.setAttribute("aria-current", "page");
    else a.removeAttribute("aria-current");
  }
}

let lastRoute = null;
function route() {
  const hash = location.hash || "#/studies";
  const signedIn = Boolean(apiKey());
  $("#nav").hidden = !signedIn;
  if (!signedIn) {
    stopFollowing();
    showView("signin");
    $("#signin-key").focus();
    lastRoute = "#/signin";
    return;
  }
  const [, view, id] = hash.split("/");
  if (hash !== lastRoute) notice("");
  lastRoute = hash;
  if (view === "studies" && id) {
    showView("study");
    resultLoadedFor = null;
    showStudy(decodeURIComponent(id));
  } else if (view === "new") {
    stopFollowing();
    showView("new");
    studyIdempotencyKey = idempotencyKey();
  } else if (view === "analysis" || view === "sweep" || view === "uq") {
    stopFollowing();
    showView(view);
  } else {
    showView("studies");
    showStudies();
  }
  const h2 = $(".view:not([hidden]) h2");
  if (h2) h2.setAttribute("tabindex", "-1");
}

// Fill each form's placeholder with a copy of the model-fields template, its ids prefixed with the form's name.
function addModelFields() {
  const template = $("#model-fields");
  for (const slot of $$("[data-model-fields]")) {
    const prefix = slot.dataset.modelFields;
    const copy = template.content.cloneNode(true);
    for (const e of copy.querySelectorAll("[id], [for], [aria-describedby]")) {
      for (const attr of ["id", "for", "aria-describedby"]) {
        const v = e.getAttribute(attr);
        if (v) e.setAttribute(attr, v.replace(/\bP-/g, `${prefix}-`));
      }
    }
    slot.replaceWith(copy);
  }
}

function init() {
  addModelFields();
  $("#signin-form").addEventListener("submit", signIn);
  $("#sign-out").addEventListener("click", () => signOut("Signed out."));
  $("#study-form").addEventListener("submit", submitStudy);
  for (const f of $$("form")) {
    if (!f.kind) continue;
    f.kind.addEventListener("change", () => syncKind(f));
    syncKind(f);
  }
  // a new Idempotency-Key for every new submission: when the form's content changes
  $("#study-form").addEventListener("input", () => { studyIdempotencyKey = idempotencyKey(); });
  $("#analysis-form").addEventListener("submit", submitAnalysis);
  $("#transient-form").addEventListener("submit", submitTransient);
  $("#sweep-form").addEventListener("submit", submitSweep);
  for (const f of [$("#analysis-form"), $("#sweep-form")]) {
    f.random.addEventListener("change", () => syncRandom(f));
    syncRandom(f);
  }
  $("#studies-refresh").addEventListener("click", showStudies);
  $("#studies-limit").addEventListener("change", () => { resetList(); showStudies(); });
  $("#studies-status").addEventListener("change", () => { resetList(); showStudies(); });
  $("#studies-older").addEventListener("click", () => { listState.page += 1; showStudies(); });
  $("#studies-newer").addEventListener("click", () => { listState.page = Math.max(0, listState.page - 1); showStudies(); });
  $("#study-cancel").addEventListener("click", async (e) => {
    if (!currentStudy) return;
    setBusy(e.currentTarget, true);
    const st = await cancelStudy(currentStudy.id);
    setBusy(e.currentTarget, false);
    if (st) renderStudyStatus(st);
  });
  $("#plot-x").addEventListener("change", drawStudyPlot);
  $("#plot-logx").addEventListener("change", drawStudyPlot);
  for (const b of $$("#downloads button")) b.addEventListener("click", () => download(b.dataset.download));
  window.addEventListener("hashchange", route);
  route();
  plotly().catch(() => {}); // start loading now; a plot that needs it reports a failure
}

document.addEventListener("DOMContentLoaded", init);
