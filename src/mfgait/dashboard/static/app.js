// mfgait dashboard: polls the JSON endpoints and draws the page (plain JS, inline SVG, no libraries).
"use strict";

const POLL_MS = 1500;
const TOKEN = new URLSearchParams(location.search).get("token");
// the page token the server embedded in this page: every state-changing request carries it (mfgait.dashboard.guard)
const PAGE_TOKEN = (document.querySelector('meta[name="mfgait-token"]') || {}).content || "";
const SVGNS = "http://www.w3.org/2000/svg";
let S = null;            // last /api/study
let T = [];              // last /api/trials
let M = null;            // last /api/model
let modelKey = null;
let trialsKey = null;
let opKey = null;        // what the operator panel was built for (rebuilt only when it changes)
let videoJob = null;     // {number, params} of the video being shown

// ------------------------------------------------------------------ helpers
// the study's fall budget (mfgait.bo.fall_budget.BudgetState.to_dict) in words
function budgetText(b) {
  let t = `fall budget: ${fmt(b.spent, 2)} of ${fmt(b.budget, 2)} expected falls spent, ${fmt(b.remaining, 2)} left for ${b.left} real trials`;
  if (b.surprise) t += ` (of it ${fmt(b.surprise, 2)} for falls the model did not predict)`;
  if (b.exhausted) t += `; spent: real trials only where P(fall) <= ${fmt(b.p_certain, 4)}`;
  return t;
}

function el(tag, attrs, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "on") { for (const [ev, fn] of Object.entries(v)) e.addEventListener(ev, fn); }
    else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of kids) if (c !== null && c !== undefined) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}
function svg(tag, attrs, ...kids) {
  const e = document.createElementNS(SVGNS, tag);
  for (const [k, v] of Object.entries(attrs || {})) if (v !== null && v !== undefined) e.setAttribute(k, v);
  for (const c of kids) if (c !== null && c !== undefined) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}
function fmt(v, d = 4) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  if (typeof v !== "number") return String(v);
  if (v !== 0 && (Math.abs(v) < 1e-3 || Math.abs(v) >= 1e5)) return v.toExponential(2);
  return Number(v.toPrecision(d)).toString();
}
function pm(pair) { return pair ? `${fmt(pair[0])} ± ${fmt(pair[1], 3)}` : "n/a"; }
// a predicted cost as its median and central 90 % band (under the log transform the mean and std of the
// log-normal lie far in its tail); the mean ± std only where no band is given
function pmb(band, pair) { return band ? `${fmt(band[0])} (90 % band ${fmt(band[1], 3)} to ${fmt(band[2], 3)})` : pm(pair); }
function secs(v) { return v === null || v === undefined ? "–" : (v < 60 ? `${v.toFixed(1)} s` : `${(v / 60).toFixed(1)} min`); }
async function api(path, opts = {}) {
  const headers = Object.assign({}, opts.headers || {});
  if (TOKEN) headers["Authorization"] = "Bearer " + TOKEN;
  headers["X-Mfgait-Token"] = PAGE_TOKEN;
  if (opts.json !== undefined) { headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(opts.json); }
  const r = await fetch(path, Object.assign({}, opts, { headers, cache: "no-store" }));
  let data = null;
  try { data = await r.json(); } catch (e) { data = null; }
  if (!r.ok) throw new Error((data && data.error) || `${r.status} ${r.statusText}`);
  return data;
}
function withToken(url) { return TOKEN ? url + (url.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(TOKEN) : url; }
function say(text, kind = "error") {
  const m = document.getElementById("message");
  m.textContent = text; m.className = "message " + kind; m.hidden = !text;
  if (kind !== "error" && text) setTimeout(() => { if (m.textContent === text) m.hidden = true; }, 6000);
}

// ------------------------------------------------------------------ polling
async function poll() {
  try {
    const [s, t] = await Promise.all([api("api/study"), api("api/trials")]);
    S = s; T = t;
    renderHeader(); renderProgress(); renderOperator(); renderTrials();
    const pend = pendingReal();  // the ring follows an edit of the pending trial's gains
    const key = `${s.n_complete}:${s.n_trials}:` + JSON.stringify(pend ? pendingParams(pend) : null);
    if (key !== modelKey) {
      modelKey = key;
      M = await api("api/model");
      if (M.updating) modelKey = null;  // the server is still computing this history's model: ask again
      renderModel();
    }
    document.getElementById("updated").textContent = "updated " + new Date().toLocaleTimeString();
  } catch (e) {
    document.getElementById("updated").textContent = "not updated: " + e.message;
  }
  if (videoJob) pollVideo(false);
}

// ------------------------------------------------------------------ header and progress
function renderHeader() {
  document.getElementById("study-name").textContent = S.name;
  document.getElementById("study-method").textContent = S.method;
  document.getElementById("study-path").textContent = S.path;
  const st = document.getElementById("study-status");
  const waiting = S.pending.some(p => p.source === "real" && p.operator && p.operator.phase !== "done");
  if (S.stop_reason) { st.textContent = "stopped: " + S.stop_reason; st.className = "tag stopped"; }
  else if (waiting) { st.textContent = "waiting for the operator"; st.className = "tag waiting"; }
  else if (S.pending.length) { st.textContent = "evaluating"; st.className = "tag running"; }
  else { st.textContent = "idle"; st.className = "tag"; }
  document.title = `mfgait ${S.name}`;
}

function card(label, value, sub, frac) {
  return el("div", { class: "card" }, el("div", { class: "label" }, label), el("div", { class: "value" }, value),
    sub ? el("div", { class: "sub" }, sub) : null,
    frac !== null && frac !== undefined ? el("div", { class: "bar" }, el("div", { style: `width:${Math.min(100, 100 * frac)}%` })) : null);
}

function renderProgress() {
  const c = document.getElementById("cards");
  const b = S.budget;
  const kids = [];
  for (const src of Object.keys(S.sources)) {
    const n = S.counts[src] || {};
    const extra = [n.fail ? `${n.fail} failed` : null, n.running ? `${n.running} running` : null,
      n.abandoned ? `${n.abandoned} abandoned` : null].filter(Boolean).join(", ");
    const lim = src === "real" && b.max_real ? b.max_real : null;
    kids.push(card(`${src} evaluations`, lim ? `${n.complete} / ${lim}` : `${n.complete}`, `u = ${S.sources[src]}` + (extra ? ` · ${extra}` : ""),
      lim ? n.complete / lim : null));
  }
  kids.push(card("iterations", b.max_iter ? `${S.n_complete} / ${b.max_iter}` : `${S.n_complete}`, `${S.n_trials} trials in all`,
    b.max_iter ? S.n_complete / b.max_iter : null));
  kids.push(card("cost used", b.max_cost ? `${fmt(S.cost_used)} / ${fmt(b.max_cost)}` : fmt(S.cost_used),
    "sum of u over complete trials", b.max_cost ? S.cost_used / b.max_cost : null));
  const k = S.kld;
  kids.push(card("KLD filtered", fmt(k.last_filtered, 3), `raw ${fmt(k.last_raw, 3)} · eps ${k.eps === null ? "none" : fmt(k.eps)}` +
    ` · min ${S.stop.min_iter} it`));
  for (const src of Object.keys(S.sources)) {
    const t = S.timing[src];
    kids.push(card(`time per ${src} evaluation`, secs(t.mean), `last ${secs(t.last)} · ask ${secs(t.propose_mean)}`));
  }
  c.replaceChildren(...kids);
  drawKld();
}

function axes(g, x0, x1, y0, y1, xs, ys, W, H, pad, logy) {
  const ax = svg("g", { class: "axis" });
  ax.append(svg("line", { x1: pad.l, y1: H - pad.b, x2: W - pad.r, y2: H - pad.b }));
  ax.append(svg("line", { x1: pad.l, y1: pad.t, x2: pad.l, y2: H - pad.b }));
  for (const v of xs) ax.append(svg("text", { x: v.px, y: H - pad.b + 12, "text-anchor": "middle" }, v.label));
  for (const v of ys) ax.append(svg("text", { x: pad.l - 4, y: v.px + 3, "text-anchor": "end" }, v.label));
  g.append(ax);
}

function drawKld() {
  const root = document.getElementById("kld-chart");
  const W = 420, H = 180, pad = { l: 46, r: 10, t: 10, b: 22 };
  const pts = S.kld.series.filter(p => p.raw > 0 || p.filtered > 0);
  root.replaceChildren();
  if (!pts.length) { root.append(svg("text", { x: W / 2, y: H / 2, "text-anchor": "middle", fill: "#888" }, "no KLD yet")); return; }
  const vals = pts.flatMap(p => [p.raw, p.filtered]).filter(v => v > 0);
  if (S.kld.eps) vals.push(S.kld.eps);
  let lo = Math.log10(Math.min(...vals)), hi = Math.log10(Math.max(...vals));
  lo = Math.floor(lo); hi = Math.ceil(hi); if (hi === lo) hi = lo + 1;
  const n0 = pts[0].number, n1 = Math.max(pts[pts.length - 1].number, n0 + 1);
  const X = n => pad.l + (W - pad.l - pad.r) * (n - n0) / (n1 - n0);
  const Y = v => pad.t + (H - pad.t - pad.b) * (hi - Math.log10(v)) / (hi - lo);
  const ys = []; for (let e = lo; e <= hi; e++) ys.push({ px: Y(10 ** e), label: `1e${e}` });
  axes(root, n0, n1, lo, hi, [{ px: X(n0), label: n0 }, { px: X(n1), label: n1 }], ys, W, H, pad);
  if (S.kld.eps) root.append(svg("line", { x1: pad.l, x2: W - pad.r, y1: Y(S.kld.eps), y2: Y(S.kld.eps), stroke: "#c92a2a", "stroke-dasharray": "4 3" }));
  for (const p of pts) if (p.raw > 0) root.append(svg("circle", { cx: X(p.number), cy: Y(p.raw), r: 2.5, fill: "#9aa5b1" }));
  const line = pts.filter(p => p.filtered > 0).map(p => `${X(p.number).toFixed(1)},${Y(p.filtered).toFixed(1)}`).join(" ");
  if (line) root.append(svg("polyline", { points: line, fill: "none", stroke: "#2f7fc1", "stroke-width": 2 }));
}

// ------------------------------------------------------------------ the operator's controls
function pendingParams(p) { return (p.operator && p.operator.request && p.operator.request.params) || p.params; }
function pendingReal() { return S.pending.find(p => p.source === "real" && p.state === "running") || null; }

function renderOperator() {
  const panel = document.getElementById("operator");
  const p = pendingReal();
  if (!p) { panel.hidden = true; opKey = null; return; }
  panel.hidden = false;
  const ch = p.operator;
  const key = ch ? `${p.number}:${ch.phase}:${ch.since}:${ch.updated}` : `${p.number}:none`;
  if (key === opKey) return;
  opKey = key;
  const body = document.getElementById("op-body");
  const title = document.getElementById("op-title");
  if (!ch) {
    title.textContent = `Real trial #${p.number} is pending`;
    body.replaceChildren(el("p", { class: "muted" }, "No operator backend is waiting for it (is `mfgait learn` running with [real] backend = \"operator\"?)."));
    return;
  }
  const req = ch.request || {};
  const budget = req.max_real ? ` of at most ${req.max_real}` : "";
  title.textContent = `${req.title || "Real experiment #" + p.number} (real experiments so far: ${req.n_real_done}${budget})`;
  if (ch.phase === "proposed") body.replaceChildren(...proposedView(p, req, ch).filter(Boolean));
  else if (ch.phase === "triggered") body.replaceChildren(...triggeredView(p, req, ch).filter(Boolean));
  else body.replaceChildren(el("p", {}, `Result taken (${ch.note || ""}); the learner is storing it.`));
}

function predictionTable(req) {
  const rows = [["predicted real cost", pmb(req.predicted_real_band, req.predicted_real)], ["simulated cost there", pmb(req.predicted_sim_band, req.predicted_sim)],
    ["penalty ν", fmt(req.penalty)]];
  if (!req.predicted_real && req.params) {  // edited gains: the backend's prediction was for the proposed ones
    rows[0][1] = rows[1][1] = "…";
    api("api/predict", { method: "POST", json: { params: req.params } }).then(r => {
      const cells = document.querySelectorAll("#op-pred td");
      if (cells.length > 1) { cells[0].textContent = pmb(r.real_band, r.real); cells[1].textContent = r.sim ? pmb(r.sim_band, r.sim) : "n/a"; }
    }).catch(() => {
      const cells = document.querySelectorAll("#op-pred td");
      if (cells.length > 1) { cells[0].textContent = "n/a"; cells[1].textContent = "n/a"; }
    });
  }
  if (req.j_max !== null && req.j_max !== undefined) rows.push(["J_max (fall)", fmt(req.j_max)]);
  if (req.p_fall !== null && req.p_fall !== undefined) rows.push(["fall risk p_fall", fmt(req.p_fall, 3)]);
  if (req.disturbance) rows.push(["DISTURBANCE to apply", `${req.disturbance.name}: ${req.disturbance.instruction}`]);
  if (req.fall_budget) rows.push(["fall budget", budgetText(req.fall_budget)]);
  if (req.fall_check) rows.push(["real falls so far", `${req.fall_check.observed} of ${req.fall_check.n} (the fall model expected ${fmt(req.fall_check.expected, 2)})` + (req.fall_check.under_predicts ? ` · WARNING: P = ${fmt(req.fall_check.p_value, 3)}, the model under-predicts this robot's falls` : "")]);
  return el("table", { class: "pred", id: "op-pred" }, ...rows.map(([k, v]) => el("tr", {}, el("th", {}, k), el("td", { class: "num" }, v))));
}

function proposedView(p, req, ch) {
  const inputs = {};
  const rows = S.params.map(par => {
    const v = req.params[par.name];
    const inp = el("input", { type: "number", min: par.low, max: par.high, step: "any", value: v, "data-name": par.name,
      on: { input: () => onEdit(p, inputs, editedNote) } });
    inputs[par.name] = inp;
    return el("tr", {}, el("th", {}, par.name), el("td", {}, inp), el("td", { class: "muted" }, `[${par.low}, ${par.high}] · proposed ${fmt(v, 6)}`));
  });
  const fixed = Object.entries(req.gains || {}).filter(([k]) => !(k in req.params));
  const editedNote = el("div", { class: "muted", id: "op-edit-pred" });
  const approve = el("button", { class: "primary", id: "op-approve", on: { click: () => {
    const edited = readEdit(inputs, req);
    if (edited === false) return;
    post({ number: p.number, action: "approve", params: edited || undefined },
      edited ? "approved with edited gains" : "approved: run the trial now");
  } } }, "Approve (start the trial)");
  return [
    el("div", { class: "op-grid" },
      el("div", {}, el("table", {}, ...rows),
        fixed.length ? el("div", { class: "muted" }, "fixed gains: " + fixed.map(([k, v]) => `${k}=${fmt(v)}`).join(", ")) : null,
        editedNote),
      predictionTable(req)),
    ch.note ? el("div", { class: "note" }, ch.note) : null,
    el("div", { class: "actions" }, approve,
      el("button", { id: "op-skip", on: { click: () => { if (confirm("Decline these gains? The trial is marked failed and counted as a real fall here, so the next real proposals keep away from them.")) post({ number: p.number, action: "skip" }, "declined"); } } }, "Skip (decline these gains)"),
      el("button", { class: "danger", id: "op-abort", on: { click: () => { if (confirm("Abort learning? The trial is abandoned; rerun `mfgait learn` to go on.")) post({ number: p.number, action: "abort" }, "aborted"); } } }, "Abort"),
      el("button", { id: "op-video", on: { click: () => startVideo(p.number, readEdit(inputs, req) || null) } }, "Video of the simulated trial")),
  ];
}

function readEdit(inputs, req) {
  const out = {}; let changed = false;
  for (const par of S.params) {
    const v = Number(inputs[par.name].value);
    if (inputs[par.name].value === "" || !Number.isFinite(v)) { say(`${par.name}: not a number`); return false; }
    if (v < par.low || v > par.high) { say(`${par.name} = ${v} is outside its bounds [${par.low}, ${par.high}]`); return false; }
    out[par.name] = v;
    if (v !== req.params[par.name]) changed = true;
  }
  return changed ? out : null;
}

let editTimer = null;
function onEdit(p, inputs, note) {
  clearTimeout(editTimer);
  editTimer = setTimeout(async () => {
    const params = {};
    for (const par of S.params) params[par.name] = Number(inputs[par.name].value);
    try {
      const r = await api("api/predict", { method: "POST", json: { params } });
      note.textContent = `at the edited gains: predicted real cost ${pmb(r.real_band, r.real)}` + (r.sim ? `, simulated ${pmb(r.sim_band, r.sim)}` : "") +
        (r.p_fall !== null && r.p_fall !== undefined ? `, P_real(fall) ${fmt(r.p_fall, 3)}` : "");
    } catch (e) { note.textContent = "edited gains: " + e.message; }
  }, 300);
}

function storedPreview(req, cost) {
  const total = cost + (req.penalty || 0);
  let txt = `cost ${fmt(cost)} + penalty ${fmt(req.penalty)} = ${fmt(total)}`;
  // req.clips: the learner stores a cost above J_max as J_max ([cost] falls = "clip"); otherwise as it is
  if (req.j_max !== null && req.j_max !== undefined && total > req.j_max) {
    txt = req.clips ? `${txt}, clipped to J_max = ${fmt(req.j_max)}` : `${txt} (above J_max = ${fmt(req.j_max)}; not clipped)`;
  }
  return txt;
}

function triggeredView(p, req, ch) {
  const cost = el("input", { type: "number", min: 0, step: "any", id: "op-cost", placeholder: "integral of |e_P|" });
  const file = el("input", { type: "file", id: "op-file", accept: ".csv,text/csv" });
  const params = Object.entries(req.params).map(([k, v]) => `${k} = ${fmt(v, 6)}`).join(", ");
  return [
    el("p", {}, el("strong", {}, `Trial #${p.number} triggered: run it now, then give its result. `), el("span", { class: "muted" }, params)),
    predictionTable(req),
    ch.note ? el("div", { class: "note" }, ch.note) : null,
    el("div", { class: "actions" },
      el("label", {}, "measured cost ", cost),
      el("button", { class: "primary", id: "op-store", on: { click: () => {
        const v = Number(cost.value);
        if (cost.value === "" || !Number.isFinite(v)) { say("give the measured cost (a number)"); return; }
        if (v < 0) { say("the cost is an integral of |e_P| and cannot be negative"); return; }
        if (confirm(`Store ${storedPreview(req, v)}?`)) post({ number: p.number, action: "cost", cost: v }, "cost sent");
      } } }, "Store cost"),
      el("button", { class: "danger", id: "op-fall", on: { click: () => {
        const jm = req.j_max !== null && req.j_max !== undefined ? ` = ${fmt(req.j_max)}` : "";
        const what = req.clips === false ? `a fall (its cost is unknown: the fall model learns from it; J_max${jm} is stored for display only)` : `the clipped cost J_max${jm}`;
        if (confirm(`The robot fell: store ${what}?`)) post({ number: p.number, action: "fall" }, "fall reported");
      } } }, "Robot fell")),
    el("div", { class: "actions" }, el("label", {}, "trial log (CSV) ", file),
      el("button", { id: "op-upload", on: { click: () => uploadLog(p.number, file, req) } }, "Upload log")),
    el("div", { class: "actions" },
      el("button", { id: "op-skip2", on: { click: () => { if (confirm("No result: mark the trial failed and go on?")) post({ number: p.number, action: "skip" }, "skipped"); } } }, "Skip (no result)"),
      el("button", { class: "danger", id: "op-abort2", on: { click: () => { if (confirm("Abort learning? The trial is abandoned.")) post({ number: p.number, action: "abort" }, "aborted"); } } }, "Abort")),
  ];
}

async function post(body, done) {
  try {
    await api("api/operator", { method: "POST", json: body });
    say(done, "info");
    opKey = null;
    setTimeout(poll, 200);
  } catch (e) { say(e.message); }
}

async function uploadLog(number, input, req) {
  if (!input.files.length) { say("choose the trial's log file first"); return; }
  const fd = new FormData();
  fd.append("number", String(number));
  fd.append("file", input.files[0]);
  try {
    const headers = TOKEN ? { Authorization: "Bearer " + TOKEN } : {};
    headers["X-Mfgait-Token"] = PAGE_TOKEN;
    const r = await fetch("api/operator/log", { method: "POST", body: fd, headers });
    const data = await r.json();
    if (!r.ok) throw new Error(data.error || r.statusText);
    say(`log sent: integral ${fmt(data.log.integral)}` + (data.log.fell ? " (the log says the robot fell: recorded as a fall)" : ""), "info");
    opKey = null; setTimeout(poll, 200);
  } catch (e) { say(e.message); }
}

// ------------------------------------------------------------------ the model
function viridis(t) {
  const c = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
  t = Math.max(0, Math.min(1, t)) * (c.length - 1);
  const i = Math.min(c.length - 2, Math.floor(t)), f = t - i;
  const rgb = c[i].map((v, k) => Math.round(v + f * (c[i + 1][k] - v)));
  return `rgb(${rgb.join(",")})`;
}

// scale (optional): {lo, hi, log, observed: [a, b]}: colours from lo to hi, values outside clipped to the end
// colours, a log mapping when log; the observed cost range is marked on the colour bar
function heatmap(title, grid, xs, ys, names, points, rec, pend, safe, scale) {
  const W = 330, H = 300, pad = { l: 42, r: 54, t: 8, b: 34 };
  const pw = W - pad.l - pad.r, ph = H - pad.t - pad.b;
  const flat = grid.flat().filter(Number.isFinite);
  const lo = scale ? scale.lo : Math.min(...flat), hi = scale ? scale.hi : Math.max(...flat);
  const useLog = !!(scale && scale.log && lo > 0);
  const unit = v => { const f = useLog ? (Math.log(v) - Math.log(lo)) / (Math.log(hi) - Math.log(lo)) : (v - lo) / (hi - lo); return hi > lo ? Math.max(0, Math.min(1, f)) : 0.5; };
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, class: "heat" });
  const nx = xs.length, ny = ys.length, cw = pw / nx, chh = ph / ny;
  const X = v => pad.l + pw * (v - xs[0]) / (xs[nx - 1] - xs[0]);
  const Y = v => pad.t + ph * (1 - (v - ys[0]) / (ys[ny - 1] - ys[0]));
  const g = svg("g", {});
  for (let i = 0; i < ny; i++) for (let j = 0; j < nx; j++) {
    g.append(svg("rect", { x: (pad.l + j * cw).toFixed(2), y: (pad.t + (ny - 1 - i) * chh).toFixed(2), width: (cw + 0.6).toFixed(2),
      height: (chh + 0.6).toFixed(2), fill: viridis(unit(grid[i][j])) }));
  }
  root.append(g);
  const tick = (a) => [a[0], a[(a.length - 1) / 2 | 0], a[a.length - 1]];
  axes(root, 0, 0, 0, 0, tick(xs).map(v => ({ px: X(v), label: fmt(v, 3) })), tick(ys).map(v => ({ px: Y(v), label: fmt(v, 3) })), W, H, pad);
  root.append(svg("text", { x: pad.l + pw / 2, y: H - 4, "text-anchor": "middle", "font-size": 11 }, names[0]));
  root.append(svg("text", { x: 10, y: pad.t + ph / 2, "text-anchor": "middle", "font-size": 11, transform: `rotate(-90 10 ${pad.t + ph / 2})` }, names[1]));
  for (const p of points) {
    const cx = X(p.x[0]), cy = Y(p.x[1]);
    if (p.source === "sim") root.append(svg("circle", { cx, cy, r: 3, fill: "#fff", stroke: "#000", "stroke-width": 0.8 }, svg("title", {}, `#${p.number} sim ${fmt(p.value)}`)));
    else root.append(svg("rect", { x: cx - 4, y: cy - 4, width: 8, height: 8, fill: p.fell ? "#c92a2a" : "#e0701b", stroke: "#000", "stroke-width": 0.8 }, svg("title", {}, `#${p.number} real ${p.cost_known === false ? "fell (cost unknown)" : fmt(p.value) + (p.fell ? " (fell)" : "")}`)));
  }
  for (const line of (safe || [])) root.append(svg("polyline", { points: line.map(p => `${X(p[0]).toFixed(1)},${Y(p[1]).toFixed(1)}`).join(" "), fill: "none", stroke: "#ff8c00", "stroke-width": 2, "stroke-dasharray": "5 3", class: "safe-boundary" }));
  if (pend) root.append(svg("circle", { cx: X(pend[0]), cy: Y(pend[1]), r: 7, fill: "none", stroke: "#fff", "stroke-width": 2, "stroke-dasharray": "3 2" }));
  if (rec) {
    const cx = X(rec[0]), cy = Y(rec[1]);
    const star = []; for (let k = 0; k < 10; k++) { const r = k % 2 ? 3.5 : 8, a = Math.PI / 2 + k * Math.PI / 5; star.push(`${(cx + r * Math.cos(a)).toFixed(1)},${(cy - r * Math.sin(a)).toFixed(1)}`); }
    root.append(svg("polygon", { points: star.join(" "), fill: "none", stroke: "#ff3b3b", "stroke-width": 2 }, svg("title", {}, "recommendation")));
  }
  // colour bar
  const bx = W - pad.r + 10, steps = 30;
  for (let k = 0; k < steps; k++) root.append(svg("rect", { x: bx, y: pad.t + ph * (1 - (k + 1) / steps), width: 10, height: ph / steps + 0.5, fill: viridis((k + 0.5) / steps) }));
  const clipped = flat.some(v => v > hi);
  root.append(svg("text", { x: bx + 13, y: pad.t + 8, "font-size": 9, class: "scale-hi" }, (clipped ? "≥" : "") + fmt(hi, 3)));
  root.append(svg("text", { x: bx + 13, y: pad.t + ph, "font-size": 9, class: "scale-lo" }, fmt(lo, 3)));
  if (scale && scale.observed) {  // the observed cost range on the colour bar
    const yOf = v => pad.t + ph * (1 - unit(v));
    const [a, b] = scale.observed;
    root.append(svg("line", { x1: bx - 3, x2: bx - 3, y1: yOf(b), y2: yOf(a), stroke: "#000", "stroke-width": 2, class: "observed-range" },
      svg("title", {}, `observed real costs ${fmt(a, 3)} to ${fmt(b, 3)}`)));
  }
  return el("figure", {}, root, el("figcaption", {}, title));
}

function slicePlot(sl, center, idx) {
  const W = 330, H = 200, pad = { l: 46, r: 10, t: 8, b: 34 };
  const mid = sl.median || sl.mean;
  const dnv = sl.lower || sl.mean.map((m, i) => m - 2 * sl.std[i]), upv = sl.upper || sl.mean.map((m, i) => m + 2 * sl.std[i]);
  const obs = M && M.observed_range;
  const lo = Math.min(...dnv, ...(sl.sim_mean || []));
  // the band's upper end can lie far above every observation (log-normal tail): the axis stops at twice the
  // highest observed cost or the highest median, and the band is clipped there
  const hi = Math.min(Math.max(...upv, ...(sl.sim_mean || [])), Math.max(...mid, ...(obs ? [2 * obs[1]] : [])));
  const x0 = sl.x[0], x1 = sl.x[sl.x.length - 1];
  const X = v => pad.l + (W - pad.l - pad.r) * (v - x0) / (x1 - x0);
  const Y = v => pad.t + (H - pad.t - pad.b) * (hi - Math.min(v, hi)) / (hi - lo || 1);
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}` });
  axes(root, 0, 0, 0, 0, [x0, (x0 + x1) / 2, x1].map(v => ({ px: X(v), label: fmt(v, 3) })), [lo, (lo + hi) / 2, hi].map(v => ({ px: Y(v), label: fmt(v, 3) })), W, H, pad);
  const up = sl.x.map((x, i) => `${X(x).toFixed(1)},${Y(upv[i]).toFixed(1)}`);
  const dn = sl.x.map((x, i) => `${X(x).toFixed(1)},${Y(dnv[i]).toFixed(1)}`).reverse();
  root.append(svg("polygon", { points: up.concat(dn).join(" "), fill: "rgba(224,112,27,0.2)" }));
  root.append(svg("polyline", { points: sl.x.map((x, i) => `${X(x).toFixed(1)},${Y(mid[i]).toFixed(1)}`).join(" "), fill: "none", stroke: "#e0701b", "stroke-width": 2 }));
  if (sl.sim_mean) root.append(svg("polyline", { points: sl.x.map((x, i) => `${X(x).toFixed(1)},${Y(sl.sim_mean[i]).toFixed(1)}`).join(" "), fill: "none", stroke: "#2f7fc1", "stroke-dasharray": "4 3" }));
  root.append(svg("line", { x1: X(center[idx]), x2: X(center[idx]), y1: pad.t, y2: H - pad.b, stroke: "#c92a2a", "stroke-dasharray": "2 2" }));
  root.append(svg("text", { x: pad.l + (W - pad.l - pad.r) / 2, y: H - 4, "text-anchor": "middle", "font-size": 11 }, sl.name));
  return el("figure", {}, root, el("figcaption", {}, `slice along ${sl.name} through the recommendation`));
}

function renderModel() {
  const box = document.getElementById("model-plots");
  const legend = document.getElementById("model-legend");
  if (!M) return;
  const rec = M.recommendation;
  const pend = pendingReal();
  const pendX = pend ? M.names.map(n => pendingParams(pend)[n]) : null;
  if (M.kind === "grid") {
    // one colour scale for both cost panels: up to the highest observed cost (above it clipped), log under the
    // log transform; the median and the band's upper end, not the log-normal's mean and std (far in its tail)
    const med = M.median || M.mean, up = M.upper || M.std;
    const obs = M.observed_range;
    const flat = med.flat().filter(Number.isFinite);
    const scale = { lo: Math.min(...flat, ...(obs ? [obs[0]] : [])), hi: obs ? obs[1] : Math.max(...flat), log: M.transform === "log", observed: obs };
    const how = (scale.log ? "log colour scale" : "colour scale") + (obs ? ", clipped at the highest observed cost (bar: observed range)" : "");
    const plots = [heatmap(`posterior median of the real cost (${how})`, med, M.x, M.y, M.names, M.points, rec && rec.x, pendX, M.safe_boundary, scale),
      heatmap(`upper end of its 90 % band (same scale)`, up, M.x, M.y, M.names, M.points, rec && rec.x, pendX, M.safe_boundary, scale)];
    if (M.p_fall) plots.push(heatmap("P_real(fall) of the fall model", M.p_fall, M.x, M.y, M.names, M.points, rec && rec.x, pendX, M.safe_boundary));
    box.replaceChildren(...plots);
    legend.textContent = `${M.n_history} observations · ○ simulation · ■ real (red: fell) · ☆ recommendation · dashed ring: pending real trial` +
      (M.p_fall ? ` · dashed orange: safe-set boundary P_real(fall) = ${fmt(M.p_fall_real, 3)} (real experiments only inside)` : "") +
      (M.p_fall && M.fall_budget ? ` · ${budgetText(M.fall_budget)}` : "");
  } else if (M.kind === "slices") {
    box.replaceChildren(...M.slices.map((sl, i) => slicePlot(sl, M.center, i)));
    legend.textContent = `${M.n_history} observations · real-cost median and its 90 % band (orange), simulated-cost mean (blue, dashed), through the recommendation (red)`;
  } else {
    box.replaceChildren(el("p", { class: "muted" }, M.reason || "no model"));
    legend.textContent = "";
  }
  const r = document.getElementById("recommendation");
  if (!rec || !rec.x) { r.replaceChildren(el("p", { class: "muted" }, "no recommendation yet")); return; }
  const rows = M.names.map((n, i) => el("tr", {}, el("th", {}, n), el("td", { class: "num", id: `rec-${i}` }, fmt(rec.x[i], 5))));
  rows.push(el("tr", {}, el("th", {}, "predicted real cost"), el("td", { class: "num", id: "rec-mean" }, rec.mean !== null ? pmb(M.recommendation_band, [rec.mean, rec.std]) : "n/a")));
  if (rec.p_fall !== undefined && rec.p_fall !== null) rows.push(el("tr", {}, el("th", {}, "fall risk p_fall"), el("td", { class: "num" }, fmt(rec.p_fall, 3))));
  if (rec.best_observed_y !== null && rec.best_observed_y !== undefined) rows.push(el("tr", {}, el("th", {}, "best observed real cost"), el("td", { class: "num" }, fmt(rec.best_observed_y))));
  r.replaceChildren(el("table", { class: "pred" }, ...rows));
}

// ------------------------------------------------------------------ the trial table
function renderTrials() {
  const key = JSON.stringify(T);
  if (key === trialsKey) return;
  trialsKey = key;
  const names = S.params.map(p => p.name);
  const head = document.querySelector("#trials thead");
  head.replaceChildren(el("tr", {}, ...["#", "source", ...names, "cost", "fell", "state", "reason", "log file", "time", "notes", ""].map(h => el("th", {}, h))));
  const rows = T.slice().reverse().map(t => el("tr", { class: `${t.source} ${t.state}`, "data-number": t.number },
    el("td", { class: "num" }, t.number), el("td", { class: "src" }, t.source),
    ...names.map(n => el("td", { class: "num" }, fmt(t.params[n], 4))),
    el("td", { class: "num" }, fmt(t.value)),
    el("td", { class: t.fell ? "fell" : "" }, t.fell === null ? "" : (t.fell ? (t.falls ? `${t.falls} fell` : "fell") : "no")),
    el("td", {}, t.state), el("td", {}, t.reason || ""), el("td", { title: t.log_path || "" }, t.log_path ? t.log_path.split("/").pop() : ""),
    el("td", { class: "num" }, t.seconds !== null ? secs(t.seconds) : ""),
    el("td", { class: "notes" }, (t.notes || []).map(n => n.text).join(" · ")),
    el("td", {}, el("button", { class: "small", title: "annotate this trial", on: { click: () => annotate(t.number) } }, "note"), " ",
      el("button", { class: "small", title: "video of the simulated trial at these gains", on: { click: () => startVideo(t.number, null) } }, "video"))));
  document.querySelector("#trials tbody").replaceChildren(...rows);
}

async function annotate(number) {
  const text = prompt(`Note for trial #${number}:`);
  if (!text) return;
  try { await api(`api/trials/${number}/note`, { method: "POST", json: { text } }); trialsKey = null; poll(); say(`note added to trial #${number}`, "info"); }
  catch (e) { say(e.message); }
}

// ------------------------------------------------------------------ video
function startVideo(number, params) { videoJob = { number, params }; pollVideo(true); }
async function pollVideo(start) {
  const panel = document.getElementById("video");
  const status = document.getElementById("video-status");
  const img = document.getElementById("video-img");
  panel.hidden = false;
  document.getElementById("video-title").textContent = `Simulated trial at the gains of #${videoJob.number}` + (videoJob.params ? " (edited)" : "");
  try {
    const r = await api("api/video", { method: "POST", json: { number: videoJob.number, params: videoJob.params, start } });
    if (r.state === "ready") {
      const src = withToken(r.url);
      if (img.getAttribute("src") !== src) img.src = src;
      img.hidden = false;
      status.textContent = `seed ${r.seed}` + (r.summary ? (r.summary.fell ? ` · fell at ${fmt(r.summary.fall_time)} s` : " · no fall") : "") + (r.note ? ` · ${r.note}` : "");
      videoJob = null;
    } else if (r.state === "rendering") { img.hidden = true; status.textContent = "rendering the simulated trial…"; }
    else if (r.state === "error") { img.hidden = true; status.textContent = "cannot render: " + r.error; videoJob = null; }
  } catch (e) { status.textContent = e.message; videoJob = null; }
}

poll();
setInterval(poll, POLL_MS);
