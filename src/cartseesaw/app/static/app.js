// cartseesaw lab front end, part 2 of 2: the connection, the controls, recordings and wiring.
// drawing.js (loaded first) defines the constants, the shared state `lab` and the drawing.
"use strict";

// ---------------------------------------------------------------- messages to the operator
const recentMessages = new Map();  // text -> time shown, so one error is never shown twice
function notify(text, kind, ms) {
  const now = performance.now();
  if (recentMessages.has(text) && now - recentMessages.get(text) < 4000) return;
  recentMessages.set(text, now);
  const box = $("messages");
  const div = document.createElement("div");
  div.className = "msg" + (kind ? " " + kind : "");
  div.textContent = text;
  box.appendChild(div);
  while (box.children.length > 4) box.removeChild(box.firstChild);
  setTimeout(() => div.remove(), ms || (kind === "error" ? 7000 : 3000));
}

// ---------------------------------------------------------------- connection
function send(obj) {
  if (lab.ws && lab.ws.readyState === WebSocket.OPEN) lab.ws.send(JSON.stringify(obj));
}

// Classroom: the page exchanges the class code of its URL (?class=...) for a personal join token,
// kept for this tab only; every websocket and API call then carries it.
const access = { classroom: false, token: null };
function withToken(url) {
  return access.token ? url + (url.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(access.token) : url;
}
async function joinClass() {
  try { access.classroom = (await (await fetch("/api/mode")).json()).classroom; } catch (e) { access.classroom = false; }
  if (!access.classroom) return true;
  access.token = sessionStorage.getItem("cartseesaw-token");
  if (access.token) return true;
  const code = new URLSearchParams(location.search).get("class");
  const refuse = (title, text) => {
    lab.refused = true; $("refused-title").textContent = title; $("refused-text").textContent = text; $("refused").hidden = false;
  };
  if (!code) { refuse("Join the class", "Open the link (or scan the QR code) your teacher shows: it carries the class code."); return false; }
  const resp = await fetch("/api/join", { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ code }) });
  if (!resp.ok) { refuse("Cannot join", "The class code was refused (" + resp.status + "). Ask your teacher for the current link."); return false; }
  const body = await resp.json();
  access.token = body.token;
  sessionStorage.setItem("cartseesaw-token", access.token);
  history.replaceState(null, "", location.pathname);  // the code leaves the address bar
  return true;
}

function connect() {
  const ws = new WebSocket(withToken((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws"));
  lab.ws = ws;
  ws.onopen = () => { $("conn").textContent = "connected"; $("conn-lamp").className = "lamp on"; };
  ws.onclose = (ev) => {
    $("conn").textContent = "disconnected"; $("conn-lamp").className = "lamp off";
    if (ev.code === 1008 && access.classroom) {
      sessionStorage.removeItem("cartseesaw-token");
      lab.refused = true; $("refused-title").textContent = "Not admitted";
      $("refused-text").textContent = (ev.reason || "the join token was refused") + ". Open your teacher's link again.";
      $("refused").hidden = false;
    }
    if (!lab.refused) setTimeout(connect, 2000);
  };
  ws.onmessage = (ev) => {
    lab.stats.messages++;
    let msg;
    try { msg = JSON.parse(ev.data); } catch (e) { return; }
    const h = handlers[msg.type];
    if (h) h(msg);
  };
}

const handlers = {
  config(msg) {
    const firstConfig = !lab.config || lab.config.session !== msg.session;
    const rigChanged = lab.config && lab.config.rig !== msg.rig;
    lab.config = msg;
    if (firstConfig || rigChanged) Object.values(charts).forEach((c) => c.clear());
    $("rig-name").textContent = msg.rig + (msg.noise ? " + noise" : "");
    $("ctl-name").textContent = msg.controller;
    $("chart-p-wrap").hidden = !msg.actuator_states.includes("p_a");
    fillRigSelect(msg);
    if (msg.fig11) $("seq-desc").textContent = "the fig11 experiment: " + msg.fig11;
    $("noise-on").checked = msg.noise;
    if (firstConfig) loadInfo(msg);
    else { $("ctl-select").value = msg.controller; renderSettings(msg.controller, msg.settings); }
    renderRecordings(msg.recordings);
    [0, 1, 2, 3].forEach((i) => { $("kc" + i).textContent = msg.gains ? msg.gains[i].toPrecision(4) : "\u2014"; });
    syncDesigner(msg);
    applyState(msg.state);
  },
  telemetry(msg) {
    const st = lab.stats;
    st.telemetry++;
    const now = performance.now();
    if (st.first === null) st.first = now;
    st.last = now;
    const n = msg.t.length;
    st.samples += n;
    if (n) {
      if (lab.last && msg.t[0] < lab.last.t - 1e-9) Object.values(charts).forEach((c) => c.clear());
      charts.r.push(msg.t, [msg.r, msg.r_ref]);
      charts.theta.push(msg.t, [msg.theta, msg.theta_ref]);
      charts.force.push(msg.t, [msg.force, msg.cart_push, msg.tau_d]);
      if (msg.p_a) charts.p.push(msg.t, [msg.p_a, msg.p_b]);
      const i = n - 1;
      lab.last = {
        t: msg.t[i], r: msg.r[i], theta: msg.theta[i], force: msg.force[i], r_ref: msg.r_ref[i],
        theta_ref: msg.theta_ref[i], tau_d: msg.tau_d[i], cart_push: msg.cart_push[i],
        mode: modeOf(msg, i),
      };
      const tr = lab.trace;
      for (const k of Object.keys(tr)) for (let j = 0; j < n; j++) tr[k].push(msg[k][j]);
      if (tr.t.length > TRACE_CAP) for (const k of Object.keys(tr)) tr[k].splice(0, tr.t.length - TRACE_CAP);
    }
    if (msg.alarms) lab.alarms = msg.alarms;
    applyState(msg.state);
    st.updates = st.telemetry;
  },
  metrics(msg) { lab.metrics = msg; renderMetrics(msg); },
  design(msg) { lab.design = msg; renderDesign(msg); },
  lqr(msg) { lab.lqr = msg; renderLqr(msg); },
  recordings(msg) { renderRecordings(msg.items); },
  experiments(msg) {
    lab.experiments = msg;
    const box = $("exp-status");
    box.textContent = msg.message;
    if (msg.report && lab.config) {
      const a = document.createElement("a");
      a.href = withToken("/api/sessions/" + encodeURIComponent(lab.config.session) + "/report/" + msg.report);
      a.target = "_blank"; a.rel = "noopener"; a.textContent = " open the report \u2197"; a.id = "exp-link";
      box.appendChild(a);
    }
    $("exp-run").disabled = msg.state === "running";
  },
  event(msg) {
    if (msg.state) applyState(msg.state);
    if (msg.kind === "recording_limit") {
      lab.recordingLimit = msg.message;
      $("rec-status").textContent = msg.message;
      notify(msg.message, "warn", 10000);
    }
  },
  pong() {},
  error(msg) {
    lab.stats.errors++;
    lab.errors.push(msg.message);
    highlightField(msg.field);
    notify(msg.message, "error");
  },
  refused(msg) {
    lab.refused = true;
    $("refused-text").textContent = msg.message;
    $("refused").hidden = false;
  },
};

function modeOf(msg, i) {
  const cfg = lab.config;
  if (!cfg) return null;
  const key = cfg.logs.find((k) => k === "mode");
  return key && msg[key] ? msg[key][i] : null;
}

function modeText(mode) {
  if (mode === null || mode === undefined) return "off";
  const paper = lab.config && lab.config.controller.startsWith("paper");
  if (paper) return mode > 0.5 ? "I* 1 acting" : "I* 0 idle";
  return "\u03c3 " + Number(mode).toFixed(2) + (mode > 0.01 ? " acting" : " idle");
}

function applyState(st) {
  if (!st) return;
  lab.state = st;
  const badge = $("runstate");
  const kind = st.estop ? "estop" : st.paused ? "paused" : "running";
  const al = lab.alarms || { active: [], rtf: null };
  const names = { end_stop: "END STOP", saturation: "FORCE SAT.", realtime: "RTF LOW" };
  const lit = (al.active || []).filter((a) => names[a]);
  badge.className = "badge " + kind + (lit.length && kind === "running" ? " alarm-badge" : "");
  badge.textContent = (st.estop ? "E-STOP" : st.paused ? "PAUSED" : "RUNNING") + lit.map((a) => " \u00b7 " + names[a]).join("");
  for (const a of Object.keys(names)) $("alarm-" + a).classList.toggle("lit", lit.includes(a));
  $("rtf").textContent = al.rtf === null || al.rtf === undefined ? "\u2014" : al.rtf.toFixed(3);
  $("rec-start").disabled = !!st.recording;
  $("rec-stop").disabled = !st.recording;
  $("btn-estop").classList.toggle("latched", st.estop);
  $("simtime").textContent = st.t.toFixed(2) + " s";
  $("ro-rec").textContent = st.recording ? "\u25cf " + st.recording_s.toFixed(1) + " s" : "\u2014";
  if (st.recording) { lab.recordingLimit = null; $("rec-status").textContent = "recording run " + st.recording + ": " + st.recording_s.toFixed(1) + " s"; }
  else if (!lab.recordingLimit) $("rec-status").textContent = "";
  if (document.activeElement !== $("sp-slider") || st.sequence) {
    const v = Math.round(st.setpoint / MM);
    if (Number($("sp-slider").value) !== v) { $("sp-slider").value = v; $("sp-value").textContent = v + " mm"; }
  }
}

// ---------------------------------------------------------------- controls
let catalogue = [];
async function loadInfo(cfg) {
  try {
    const info = await (await fetch(withToken("/api/info"))).json();
    catalogue = info.controllers;
    labels = info.labels || {};
    $("rec-limit").textContent = String(info.max_record_s);
    if (!info.experiments) {
      $("exp-run").disabled = true;
      $("exp-status").textContent = "this lab runs no experiments (started with experiments off)";
    }
  } catch (e) { catalogue = []; }
  const sel = $("ctl-select");
  sel.innerHTML = "";
  for (const c of catalogue) {
    const o = document.createElement("option"); o.value = c.name; o.textContent = c.name; sel.appendChild(o);
  }
  sel.value = cfg.controller;
  renderSettings(cfg.controller, cfg.settings);
  requestLqr();
  requestDesign();
}

function syncDesigner(cfg) {
  const s = cfg.settings || {};
  if (Array.isArray(s.q) && s.q.length === 4 && !Array.isArray(s.q[0]) && typeof s.r === "number") {
    s.q.forEach((v, i) => { $("q" + i).value = v; });
    $("q-r").value = s.r;
    requestLqr();
  }
  const supervised = /supervis/.test(cfg.controller);
  $("sup-on").checked = supervised;
  if (supervised) $("sup-variant").value = cfg.controller.startsWith("paper") ? "paper" : "smooth";
}

function fillRigSelect(cfg) {
  const sel = $("rig-select");
  const names = cfg.rigs;
  if (sel.options.length !== names.length) {
    sel.innerHTML = "";
    for (const n of ["ideal", "pneumatic"]) {
      const o = document.createElement("option"); o.value = n;
      o.textContent = n === "ideal" ? "ideal force actuator (paper)" : "pneumatic cylinder + valves";
      o.disabled = !names.includes(n);
      sel.appendChild(o);
    }
  }
  sel.value = cfg.rig;
}

// Settings editors. /api/info's `labels` say how each setting is shown: label, display unit and
// the factor from SI (display = SI x scale), so `band` reads 2 mm, `dt` 1 ms. Whether an empty
// field means "unlimited" comes from the controller's registered default (null = infinity), not
// from the value now shown, so a limit once set can always be emptied again.
let labels = {};
function labelOf(key) { return labels[key] || { label: key, unit: "", scale: 1, parts: [], element: "", help: "", slider: null }; }
function fmtNum(v) { return Number.isFinite(v) ? String(Number(v.toPrecision(12))) : ""; }

function renderSettings(name, settings) {
  const spec = catalogue.find((c) => c.name === name);
  $("ctl-summary").textContent = spec ? spec.summary : "";
  const box = $("ctl-settings");
  box.innerHTML = "";
  const defaults = spec ? spec.settings : {};
  const values = settings || defaults;
  for (const [key, value] of Object.entries(values)) {
    const meta = labelOf(key);
    const row = document.createElement("div"); row.className = "setting";
    const name_ = document.createElement("span");
    name_.textContent = meta.label + (meta.unit && !meta.parts.length && !meta.element ? " [" + meta.unit + "]" : "");
    name_.title = key + (meta.help ? ": " + meta.help : "");
    row.appendChild(name_);
    row.appendChild(editorFor(key, value, meta, defaults[key] === null));
    box.appendChild(row);
  }
  if ("gains" in values) {
    const note = document.createElement("div"); note.className = "setting-note";
    note.textContent = "u = \u2212K (x \u2212 x*): the designer's law and signs.";
    box.appendChild(note);
  }
}

function numberInput(value, scale, attrs) {
  const i = document.createElement("input"); i.type = "number"; i.step = "any";
  i.value = value === null || value === undefined ? "" : fmtNum(value * scale);
  Object.assign(i.dataset, attrs);
  return i;
}

function withSlider(input, range) {
  const wrap = document.createElement("div"); wrap.className = "field";
  wrap.appendChild(input);
  if (range) {
    const sl = document.createElement("input"); sl.type = "range"; sl.className = "knob";
    sl.min = range[0]; sl.max = range[1]; sl.step = (range[1] - range[0]) / 200;
    sl.value = input.value === "" ? range[1] : input.value;
    sl.title = "drag to set; the number is what is applied";
    sl.addEventListener("input", () => { input.value = sl.value; input.dispatchEvent(new Event("input", { bubbles: true })); });
    input.addEventListener("input", () => { if (input.value !== "") sl.value = input.value; });
    wrap.appendChild(sl);
  }
  return wrap;
}

function editorFor(key, value, meta, optional) {
  if (typeof value === "boolean") {
    const i = document.createElement("input"); i.type = "checkbox"; i.checked = value; i.dataset.key = key; i.dataset.kind = "bool";
    return i;
  }
  if (Array.isArray(value) && meta.element) {  // poles: a list of [re, im] pairs
    const wrap = document.createElement("div"); wrap.className = "poles"; wrap.dataset.key = key; wrap.dataset.kind = "pairs";
    value.forEach((p, k) => {
      const lab_ = document.createElement("label");
      lab_.append(meta.element + " " + (k + 1) + " =");
      const re = numberInput(p[0], 1, { index: k, part: 0 }); re.title = "real part [1/s]";
      const im = numberInput(p[1], 1, { index: k, part: 1 }); im.title = "imaginary part [rad/s]";
      lab_.append(re, "+ j", im, meta.unit);
      wrap.appendChild(lab_);
    });
    return wrap;
  }
  if (Array.isArray(value)) {
    const wrap = document.createElement("div"); wrap.className = "vec"; wrap.dataset.key = key;
    wrap.dataset.kind = Array.isArray(value[0]) ? "matrix" : "vector";
    const flat = wrap.dataset.kind === "matrix" ? value.flat() : value;
    wrap.dataset.cols = wrap.dataset.kind === "matrix" ? String(value[0].length) : "0";
    flat.forEach((v, i) => {
      const inp = numberInput(v, 1, { index: i });
      const part = wrap.dataset.kind === "vector" && meta.parts[i];
      if (part) {
        const lab_ = document.createElement("label"); lab_.title = part[0] + " [" + part[1] + "]";
        lab_.append(part[0] + " [" + part[1] + "]", inp); wrap.appendChild(lab_);
      } else wrap.appendChild(inp);
    });
    return wrap;
  }
  if (typeof value === "number" || value === null) {
    const i = numberInput(value, meta.scale, { key, kind: "number", scale: String(meta.scale) });
    if (optional) { i.placeholder = "\u221e"; i.dataset.optional = "1"; i.title = "empty: unlimited (the default)"; }
    return withSlider(i, meta.slider);
  }
  const i = document.createElement("input"); i.type = "text"; i.value = String(value);
  i.dataset.key = key; i.dataset.kind = "text";
  return i;
}

function readSettings() {
  const out = {};
  let ok = true;
  const bad = (el, b) => { el.classList.toggle("invalid", b); if (b) ok = false; };
  for (const el of $("ctl-settings").querySelectorAll("[data-key]")) {
    const key = el.dataset.key, kind = el.dataset.kind;
    if (kind === "bool") out[key] = el.checked;
    else if (kind === "text") out[key] = el.value.trim();
    else if (kind === "number") {
      if (el.value === "" && el.dataset.optional) { el.classList.remove("invalid"); continue; }
      const v = Number(el.value);
      bad(el, el.value === "" || !Number.isFinite(v));
      if (el.value !== "" && Number.isFinite(v)) out[key] = v / Number(el.dataset.scale || 1);
    } else {
      const inputs = [...el.querySelectorAll("input")];
      const vals = inputs.map((i) => { const v = Number(i.value); bad(i, i.value === "" || !Number.isFinite(v)); return v; });
      if (kind === "pairs") {
        const m = [];
        for (let k = 0; k < vals.length; k += 2) m.push([vals[k], vals[k + 1]]);
        out[key] = m;
      } else if (kind === "matrix") {
        const cols = Number(el.dataset.cols); const m = [];
        for (let r = 0; r < vals.length / cols; r++) m.push(vals.slice(r * cols, (r + 1) * cols));
        out[key] = m;
      } else out[key] = vals;
    }
  }
  return ok ? out : null;
}

// A server error names its field ("controller.q: got ..."): mark that field's editor.
function highlightField(field) {
  if (!field) return;
  const key = field.split(".").pop();
  const scopes = [$("ctl-settings"), $("tab-control")];
  for (const root of scopes) {
    const els = root.querySelectorAll('[data-key="' + CSS.escape(key) + '"]');
    if (!els.length) continue;
    for (const el of els) {
      const targets = el.tagName === "INPUT" ? [el] : [...el.querySelectorAll("input")];
      targets.forEach((t) => t.classList.add("invalid-server"));  // until the user edits it
    }
    return;
  }
}

function debounce(fn, ms) { let h = null; return (...a) => { clearTimeout(h); h = setTimeout(() => fn(...a), ms); }; }

// The designer's fields: an empty one is an error (not 0); the ranges are the factory's.
function readQ() {
  const val = (el) => (el.value.trim() === "" ? NaN : Number(el.value));
  const qOk = (v) => Number.isFinite(v) && v >= 0 && v <= Number($("q0").max);
  const q = [0, 1, 2, 3].map((i) => val($("q" + i)));
  const r = val($("q-r"));
  const rOk = Number.isFinite(r) && r >= Number($("q-r").min) && r <= Number($("q-r").max);
  [0, 1, 2, 3].forEach((i) => $("q" + i).classList.toggle("invalid", !qOk(q[i])));
  $("q-r").classList.toggle("invalid", !rOk);
  return q.every(qOk) && rOk ? { q, r } : null;
}
const requestLqr = debounce(() => {
  const v = readQ(); if (!v) return;
  send({ type: "lqr", q: v.q, r: v.r, r_mm: Number($("des-r").value) || 0 });
}, 120);

function renderLqr(msg) {
  msg.gains.forEach((k, i) => { const td = $("k" + i); td.textContent = k.toPrecision(5); td.dataset.value = String(k); });
  $("lqr-poles").textContent = fmtPoles(msg.closed_loop);
}
// Poles as text, a conjugate pair as "re \u00b1 im j".
function fmtPoles(poles) {
  const out = [];
  const used = new Set();
  poles.forEach((p, i) => {
    if (used.has(i)) return;
    const re = fmtSigned(p[0], 3);
    if (Math.abs(p[1]) < 1e-9) { out.push(re); return; }
    const j = poles.findIndex((q, k) => k !== i && !used.has(k) && Math.abs(q[0] - p[0]) < 1e-9 && Math.abs(q[1] + p[1]) < 1e-9);
    if (j >= 0) { used.add(j); out.push(re + " \u00b1 " + Math.abs(p[1]).toFixed(3) + "j"); }
    else out.push(re + (p[1] >= 0 ? " + " : " \u2212 ") + Math.abs(p[1]).toFixed(3) + "j");
  });
  return out.join(",  ") + "  [1/s]";
}

const requestDesign = debounce(() => {
  const settings = readSettings();
  if (!settings) return;
  send({
    type: "design", name: $("ctl-select").value, settings,
    r_mm: Number($("des-r").value) || 0, step_mm: Number($("des-step").value) || 0,
  });
}, 200);

function renderDesign(msg) {
  const op = msg.operating_point;
  $("des-op").textContent =
    "r* = " + fmtSigned(op.r / MM, 1) + " mm   \u03b8* = " + fmtSigned(op.theta / DEG, 3) + " deg   \u03c4* = " + fmtSigned(op.tau, 4) + " N";
  const A = msg.A.map((row) => row.map((v) => v.toFixed(3).padStart(9)).join(" "));
  $("des-ab").textContent = "A =\n" + A.join("\n") + "\nB = [" + msg.B.map((v) => v.toFixed(4)).join(", ") + "]\u1d40";
  drawPoles(msg);
  drawPreview(msg.preview);
  const p = msg.preview;
  let txt = msg.gains ? "K = [" + msg.gains.map((k) => k.toPrecision(4)).join(", ") + "]  " : "no linear gain to analyse  ";
  if (msg.dynamic && msg.gains) txt += "(poles of the state feedback only; the controller's integral adds more) ";
  else txt += msg.stable === null ? "" : msg.stable ? "closed loop stable. " : "closed loop UNSTABLE. ";
  txt += p.status === "ok" ? "Final error " + (p.final_error_mm === null ? "\u2014" : fmtSigned(p.final_error_mm, 2)) + " mm after 5 s." : p.status;
  $("des-summary").textContent = txt;
}

// ---------------------------------------------------------------- recordings
const overlaySel = new Set();
function renderRecordings(items) {
  lab.recordings = items;
  const body = $("rec-list");
  body.innerHTML = "";
  for (const it of items.slice().reverse()) {
    const tr = document.createElement("tr");
    const sid = lab.config ? lab.config.session : "";
    const href = withToken("/api/sessions/" + encodeURIComponent(sid) + "/recordings/" + it.id + ".csv");
    tr.innerHTML =
      '<td><input type="checkbox" data-rec="' + it.id + '"' + (overlaySel.has(it.id) ? " checked" : "") + "></td>" +
      "<td>run " + it.id + "</td><td>" + escapeHtml(it.controller) + " \u00b7 " + escapeHtml(it.rig) + "</td>" +
      '<td class="mono">' + it.duration.toFixed(2) + " s</td>" +
      "<td>" + (it.finished ? '<a download href="' + href + '" data-download="' + it.id + '">CSV \u2193</a>' : '<span class="muted">recording\u2026</span>') + "</td>";
    body.appendChild(tr);
  }
  for (const cb of body.querySelectorAll("input[data-rec]")) {
    cb.addEventListener("change", () => {
      const id = Number(cb.dataset.rec);
      if (cb.checked) { overlaySel.add(id); while (overlaySel.size > 2) overlaySel.delete(overlaySel.values().next().value); }
      else overlaySel.delete(id);
      renderRecordings(lab.recordings);
      drawOverlay();
    });
  }
}
function escapeHtml(s) { return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]); }

async function drawOverlay() {
  const sid = lab.config ? lab.config.session : "";
  const colors = [COLORS.r, "#f472b6"];
  const curves = [];
  let i = 0;
  for (const id of overlaySel) {
    try {
      const d = await (await fetch(withToken("/api/sessions/" + encodeURIComponent(sid) + "/recordings/" + id + ".json"))).json();
      curves.push({ t: d.t, y: d.r, scale: 1 / MM, color: colors[i % 2], label: "run " + id + " (" + d.controller + ")" });
      curves.push({ t: d.t, y: d.r_ref, scale: 1 / MM, color: colors[i % 2], label: "", dash: [4, 4], width: 1 });
    } catch (e) { /* a recording dropped meanwhile */ }
    i++;
  }
  drawXY($("overlay"), curves, { unit: "mm" });
}

// ---------------------------------------------------------------- wiring
function wire() {
  $("btn-pause").onclick = () => send({ type: "run", action: "pause" });
  $("btn-resume").onclick = () => send({ type: "run", action: "resume" });
  $("btn-reset").onclick = () => send({ type: "run", action: "reset" });
  $("btn-estop").onclick = () => send({ type: "run", action: "estop" });
  const slider = $("sp-slider");
  slider.oninput = () => { $("sp-value").textContent = slider.value + " mm"; send({ type: "setpoint", r_mm: Number(slider.value) }); };
  seesaw.canvas.addEventListener("click", (ev) => {
    const r = Math.max(-110, Math.min(110, Math.round(seesaw.rFromEvent(ev) / MM)));
    slider.value = r; $("sp-value").textContent = r + " mm";
    send({ type: "setpoint", r_mm: r });
  });
  for (const b of document.querySelectorAll(".tab")) {
    b.onclick = () => {
      document.querySelectorAll(".tab").forEach((x) => x.classList.toggle("active", x === b));
      document.querySelectorAll(".tab-body").forEach((x) => { x.hidden = x.id !== "tab-" + b.dataset.tab; });
      if (b.dataset.tab === "design") requestDesign();
    };
  }
  $("ctl-select").onchange = () => {
    const spec = catalogue.find((c) => c.name === $("ctl-select").value);
    renderSettings($("ctl-select").value, spec ? spec.settings : {});
    requestDesign();
  };
  $("ctl-settings").addEventListener("input", (ev) => { ev.target.classList.remove("invalid-server"); requestDesign(); });
  $("tab-control").addEventListener("input", (ev) => ev.target.classList.remove("invalid-server"));
  $("ctl-apply").onclick = () => {
    const settings = readSettings();
    if (!settings) { notify("fix the highlighted settings first", "error"); return; }
    send({ type: "controller", name: $("ctl-select").value, settings });
  };
  for (const id of ["q0", "q1", "q2", "q3", "q-r"]) $(id).addEventListener("input", requestLqr);
  $("lqr-use").onclick = () => {
    const v = readQ(); if (!v) { notify("fix the highlighted weights first: q in [0, 1e8], R in [1e-6, 1e6]", "error"); return; }
    send({ type: "controller", name: "lqr-ff", settings: { q: v.q, r: v.r, at: (Number($("des-r").value) || 0) * MM } });
  };
  const sup = () => send({
    type: "supervisor", enabled: $("sup-on").checked, variant: $("sup-variant").value,
    band_mm: Number($("sup-band").value) || 0, k_i: Number($("sup-ki").value) || 0,
  });
  $("sup-on").onchange = sup;
  $("sup-band-slider").oninput = () => { $("sup-band").value = $("sup-band-slider").value; };
  $("sup-band-slider").onchange = () => { if ($("sup-on").checked) sup(); };
  $("sup-band").addEventListener("input", () => { $("sup-band-slider").value = $("sup-band").value; });
  $("sup-band").onchange = () => { if ($("sup-on").checked) sup(); };
  $("sup-ki").onchange = () => { if ($("sup-on").checked) sup(); };
  $("sup-variant").onchange = () => {
    const paper = $("sup-variant").value === "paper";
    $("sup-ki").value = paper ? 1 : 10;
    $("sup-band").value = paper ? 2 : 20;
    $("sup-band-slider").value = $("sup-band").value;
    if ($("sup-on").checked) sup();
  };
  $("rig-select").onchange = () => send({ type: "rig", name: $("rig-select").value });
  $("noise-on").onchange = () => send({ type: "rig", noise: $("noise-on").checked });
  const num = (id) => Number($(id).value);
  $("dist-step").onclick = () => send({ type: "disturb", kind: "torque_step", value: num("dist-torque") });
  $("dist-pulse").onclick = () => send({ type: "disturb", kind: "torque_pulse", value: num("dist-torque"), duration_ms: num("dist-pulse-ms") });
  $("dist-clear").onclick = () => send({ type: "disturb", kind: "clear" });
  $("push").onclick = () => send({ type: "disturb", kind: "push", value: num("push-force"), duration_ms: num("push-ms") });
  $("seq-run").onclick = () => send({ type: "sequence", name: "fig11" });
  $("seq-stop").onclick = () => send({ type: "sequence", name: "stop" });
  $("des-run").onclick = requestDesign;
  $("des-r").addEventListener("input", () => { requestDesign(); requestLqr(); });
  $("des-step").addEventListener("input", requestDesign);
  $("des-apply").onclick = () => $("ctl-apply").click();
  $("rec-start").onclick = () => send({ type: "record", action: "start" });
  $("rec-stop").onclick = () => send({ type: "record", action: "stop" });
  $("exp-run").onclick = () => send({ type: "experiments", action: "run" });
  $("tilt-scale").onchange = () => seesaw.draw();
  // Space is the keyboard e-stop, unless a field is being edited. Esc keeps its everyday
  // meaning: it cancels the edit of a field (the value it had when it got the focus comes back).
  const editing = (el) => el && (el.tagName === "TEXTAREA" || el.tagName === "SELECT" || el.isContentEditable ||
    (el.tagName === "INPUT" && !["checkbox", "radio", "range", "button"].includes(el.type)));
  document.addEventListener("focusin", (ev) => { if (editing(ev.target)) ev.target.dataset.before = ev.target.value; });
  window.addEventListener("keydown", (ev) => {
    const el = document.activeElement;
    if (ev.key === "Escape" && editing(el)) {
      if (el.dataset.before !== undefined) { el.value = el.dataset.before; el.dispatchEvent(new Event("input", { bubbles: true })); }
      el.blur(); ev.preventDefault();
    } else if (ev.code === "Space" && !editing(el) && !ev.repeat) {
      send({ type: "run", action: "estop" }); ev.preventDefault();
    }
  });
  // scope tools
  $("scope-freeze").onclick = () => {
    const newest = charts.r.t.length ? charts.r.t[charts.r.t.length - 1] : 0;
    scope.frozen = scope.frozen === null ? newest : null;
    $("scope-freeze").classList.toggle("on", scope.frozen !== null);
    $("scope-freeze").textContent = scope.frozen === null ? "Freeze" : "Run";
    redrawCharts();
  };
  $("scope-window").onchange = () => { scope.window = Number($("scope-window").value); redrawCharts(); };
  $("scope-y").onchange = () => { scope.fixedY = $("scope-y").value === "fixed"; redrawCharts(); };
  $("scope-cursors").onchange = () => {
    scope.cursors = $("scope-cursors").checked; scope.a = scope.b = null;
    $("cursor-readout").hidden = !scope.cursors;
    $("cursor-readout").textContent = "click a scope: cursor A, then B";
    Object.values(charts).forEach((c) => c.canvas.parentElement.classList.toggle("cursoring", scope.cursors));
    redrawCharts();
  };
  for (const [name, chart] of Object.entries(charts)) {
    chart.canvas.addEventListener("click", (ev) => {
      if (!scope.cursors) return;
      const t = chart.timeAt(ev.clientX);
      if (t === null) return;
      if (scope.a === null || scope.b !== null) { scope.a = t; scope.b = null; } else scope.b = t;
      scope.active = name;
      cursorReadout();
      redrawCharts();
    });
  }
  window.addEventListener("resize", () => Object.values(charts).forEach((c) => { c.dirty = true; }));
}

function redrawCharts() { Object.values(charts).forEach((c) => { c.dirty = true; }); }
// Cursor readout: the values of the clicked scope's series at A and B, and their differences.
function cursorReadout() {
  const c = charts[scope.active];
  if (!c || scope.a === null) return;
  const o = c.opts;
  const line = (t) => o.series.map((ser, s) => ser.label + " " + fmtSigned(c.valueAt(s, t), o.digits)).join("  ");
  let text = "A  t = " + scope.a.toFixed(3) + " s   " + line(scope.a);
  if (scope.b !== null) {
    text += "\nB  t = " + scope.b.toFixed(3) + " s   " + line(scope.b);
    const dy = o.series.map((ser, s) => "\u0394" + ser.label + " " + fmtSigned(c.valueAt(s, scope.b) - c.valueAt(s, scope.a), o.digits)).join("  ");
    text += "\n\u0394t = " + (scope.b - scope.a).toFixed(3) + " s   " + dy + "   [" + o.unit + (o.rightUnit ? "; " + o.rightUnit : "") + "]";
  } else text += "\n(click again for cursor B)";
  $("cursor-readout").textContent = text;
  lab.cursor = { a: scope.a, b: scope.b, chart: scope.active, text };
}

// ---------------------------------------------------------------- animation loop
let rateWindow = [];
function frame() {
  let drew = false;
  for (const c of Object.values(charts)) if (c.canvas.offsetParent !== null && c.draw()) drew = true;
  if (drew) lab.stats.redraws++;
  seesaw.draw();
  const l = lab.last;
  if (l) {
    $("ro-r").textContent = fmtSigned(l.r / MM, 2);
    $("ro-theta").textContent = fmtSigned(l.theta / DEG, 3);
    $("ro-force").textContent = fmtSigned(l.force, 3);
    $("ro-ref").textContent = fmtSigned(l.r_ref / MM, 2);
    $("ro-err").textContent = fmtSigned((l.r - l.r_ref) / MM, 2);
    $("ro-tau").textContent = fmtSigned(l.tau_d, 3);
    $("ro-mode").textContent = modeText(l.mode);
  }
  const now = performance.now();
  rateWindow.push([now, lab.stats.telemetry]);
  while (rateWindow.length && rateWindow[0][0] < now - 2000) rateWindow.shift();
  if (rateWindow.length > 1) {
    const a = rateWindow[0], b = rateWindow[rateWindow.length - 1];
    if (b[0] > a[0]) $("rate").textContent = ((b[1] - a[1]) / ((b[0] - a[0]) / 1000)).toFixed(0) + "/s";
  }
  requestAnimationFrame(frame);
}

lab.scope = scope; lab.charts = charts; lab.seesaw = seesaw;  // for the browser tests
wire();
joinClass().then((ok) => { if (ok) connect(); });
requestAnimationFrame(frame);
