// cartseesaw lab front end: plain JavaScript, own canvas drawing, no third-party code.
// Protocol: docs/lab.md. Values from the server are SI; this file converts to mm and degrees.
"use strict";

const MM = 1e-3;
const DEG = Math.PI / 180;
const WINDOW_S = 10;
const SHOWN_TILT = 4 * Math.PI / 180;  // the drawing always has room for a true tilt of 4 deg
const COLORS = {
  r: "#38bdf8", ref: "#f59e0b", theta: "#a78bfa", force: "#34d399", cmd: "#64748b",
  pa: "#f472b6", pb: "#60a5fa", grid: "#1c2836", axis: "#8090a6", text: "#d8e1ec",
};

const $ = (id) => document.getElementById(id);
const fmtSigned = (v, digits) => (v >= 0 ? "+" : "\u2212") + Math.abs(v).toFixed(digits);

// State shared with the browser tests (read through page.evaluate).
const lab = {
  stats: { messages: 0, telemetry: 0, samples: 0, redraws: 0, errors: 0, first: null, last: null },
  config: null,
  state: null,
  last: null,
  trace: { t: [], r: [], theta: [], force: [], force_cmd: [], tau_d: [], cart_push: [] },
  errors: [],
  design: null,
  lqr: null,
  recordings: [],
  ws: null,
};
window.lab = lab;
const TRACE_CAP = 60000;

// ---------------------------------------------------------------- strip charts (scopes)
// Scope settings shared by every chart: the time window, freeze, fixed y-range, two cursors.
const scope = { window: WINDOW_S, frozen: null, fixedY: false, cursors: false, a: null, b: null, active: null };
const KEEP_S = 120;  // seconds of samples kept per chart (so a frozen scope can still be read)

class StripChart {
  constructor(canvas, opts) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.opts = opts;
    this.t = [];
    this.data = opts.series.map(() => []);
    this.dirty = true;
    this.range = { left: null, right: null };
    this.geom = null;
  }
  clear() { this.t = []; this.data = this.opts.series.map(() => []); this.dirty = true; }
  push(ts, columns) {
    for (let i = 0; i < ts.length; i++) {
      this.t.push(ts[i]);
      for (let s = 0; s < this.data.length; s++) {
        const col = columns[s];
        this.data[s].push(col ? col[i] : NaN);
      }
    }
    const tmax = this.t.length ? this.t[this.t.length - 1] : 0;
    let cut = 0;
    const keep = scope.frozen === null ? Math.max(scope.window, 30) : KEEP_S;
    while (cut < this.t.length && this.t[cut] < tmax - keep) cut++;
    if (cut > 500) {
      this.t.splice(0, cut);
      this.data.forEach((d) => d.splice(0, cut));
    }
    if (scope.frozen === null) this.dirty = true;
  }
  resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(50, Math.round(this.canvas.clientWidth * dpr));
    const h = Math.max(50, Math.round(this.canvas.clientHeight * dpr));
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w; this.canvas.height = h; this.dirty = true;
    }
    return dpr;
  }
  // y-range of one axis over the visible window (or the fixed one)
  yRange(axis, start, tEnd) {
    const o = this.opts;
    if (scope.fixedY && this.range[axis]) return this.range[axis];
    let lo = Infinity, hi = -Infinity;
    this.data.forEach((d, s) => {
      const ser = o.series[s];
      if ((ser.axis || "left") !== axis) return;
      for (let i = start; i < d.length && this.t[i] <= tEnd; i++) {
        const v = d[i] * ser.scale;
        if (Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
      }
    });
    const span = axis === "right" ? o.rightMinSpan : o.minSpan;
    if (!Number.isFinite(lo)) { lo = -span / 2; hi = span / 2; }
    if (hi - lo < span) { const c = (hi + lo) / 2; lo = c - span / 2; hi = c + span / 2; }
    const pad = (hi - lo) * 0.08;
    this.range[axis] = [lo - pad, hi + pad];
    return this.range[axis];
  }
  // value of series s at time t (nearest sample), for the cursors
  valueAt(s, t) {
    const ts = this.t;
    if (!ts.length) return NaN;
    let lo = 0, hi = ts.length - 1;
    while (hi - lo > 1) { const m = (lo + hi) >> 1; if (ts[m] < t) lo = m; else hi = m; }
    const i = Math.abs(ts[lo] - t) < Math.abs(ts[hi] - t) ? lo : hi;
    return this.data[s][i] * this.opts.series[s].scale;
  }
  draw() {
    if (!this.dirty) return false;
    this.dirty = false;
    const dpr = this.resize();
    const ctx = this.ctx, W = this.canvas.width, H = this.canvas.height;
    const o = this.opts;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const w = W / dpr, h = H / dpr;
    const hasRight = o.series.some((x) => x.axis === "right");
    const L = 54, R = hasRight ? 60 : 14, T = 20, B = 18;
    ctx.clearRect(0, 0, w, h);
    const win = scope.window;
    const newest = this.t.length ? this.t[this.t.length - 1] : win;
    const tEnd = Math.max(win, scope.frozen === null ? newest : scope.frozen);
    const tlo = tEnd - win;
    let start = 0;
    while (start < this.t.length && this.t[start] < tlo) start++;
    const [lo, hi] = this.yRange("left", start, tEnd);
    const [rlo, rhi] = hasRight ? this.yRange("right", start, tEnd) : [0, 1];
    const X = (t) => L + ((t - tlo) / win) * (w - L - R);
    const Y = (v) => T + (1 - (v - lo) / (hi - lo)) * (h - T - B);
    const YR = (v) => T + (1 - (v - rlo) / (rhi - rlo)) * (h - T - B);
    this.geom = { L, R, T, B, w, h, tlo, win };
    // grid and ticks
    ctx.font = "10px ui-monospace, DejaVu Sans Mono, monospace";
    ctx.strokeStyle = COLORS.grid; ctx.fillStyle = COLORS.axis; ctx.lineWidth = 1;
    const step = niceStep((hi - lo) / 4);
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (let v = Math.ceil(lo / step) * step; v <= hi; v += step) {
      const y = Math.round(Y(v)) + 0.5;
      ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(w - R, y); ctx.stroke();
      ctx.fillText(fmtTick(v, step), L - 6, y);
    }
    if (hasRight) {
      const rs = niceStep((rhi - rlo) / 4);
      ctx.textAlign = "left"; ctx.fillStyle = o.rightColor;
      for (let v = Math.ceil(rlo / rs) * rs; v <= rhi; v += rs) ctx.fillText(fmtTick(v, rs), w - R + 6, YR(v));
      ctx.fillStyle = COLORS.axis;
    }
    // time ticks: every 0.5 s, 2 s or 5 s; labels kept inside the plot (none clipped at its edges)
    const tstep = win <= 2 ? 0.5 : win <= 10 ? 2 : 5;
    ctx.textBaseline = "top";
    for (let s = Math.ceil(tlo / tstep) * tstep; s <= tEnd + 1e-9; s += tstep) {
      const x = Math.round(X(s)) + 0.5;
      ctx.beginPath(); ctx.moveTo(x, T); ctx.lineTo(x, h - B); ctx.stroke();
      const label = fmtTick(s, tstep) + " s";
      const half = ctx.measureText(label).width / 2;
      ctx.textAlign = "center";
      ctx.fillText(label, Math.min(Math.max(x, L + half), w - R - half), h - B + 3);
    }
    if (lo < 0 && hi > 0) {
      ctx.strokeStyle = "#2c3d52"; const y = Math.round(Y(0)) + 0.5;
      ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(w - R, y); ctx.stroke();
    }
    // series
    ctx.save();
    ctx.beginPath(); ctx.rect(L, T, w - L - R, h - T - B); ctx.clip();
    this.data.forEach((d, s) => {
      const ser = o.series[s];
      const Yf = ser.axis === "right" ? YR : Y;
      ctx.strokeStyle = ser.color; ctx.lineWidth = ser.width || 1.6;
      ctx.setLineDash(ser.dash || []);
      ctx.beginPath();
      let pen = false;
      for (let i = Math.max(0, start - 1); i < d.length; i++) {
        if (this.t[i] > tEnd) break;
        const v = d[i] * ser.scale;
        if (!Number.isFinite(v)) { pen = false; continue; }
        const x = X(this.t[i]), y = Yf(v);
        if (pen) ctx.lineTo(x, y); else { ctx.moveTo(x, y); pen = true; }
      }
      ctx.stroke();
    });
    ctx.setLineDash([]);
    // cursors
    for (const [name, t] of [["A", scope.a], ["B", scope.b]]) {
      if (t === null || t < tlo || t > tEnd) continue;
      const x = Math.round(X(t)) + 0.5;
      ctx.strokeStyle = name === "A" ? "#e2e8f0" : "#fb923c"; ctx.setLineDash([4, 3]);
      ctx.beginPath(); ctx.moveTo(x, T); ctx.lineTo(x, h - B); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = ctx.strokeStyle; ctx.textAlign = "left"; ctx.textBaseline = "top";
      ctx.fillText(name, x + 3, T + 2);
    }
    ctx.restore();
    // title and legend
    ctx.textAlign = "left"; ctx.textBaseline = "top"; ctx.font = "600 11px system-ui, DejaVu Sans, sans-serif";
    ctx.fillStyle = COLORS.text; ctx.fillText(o.title + " [" + o.unit + "]", L, 4);
    let x = L + ctx.measureText(o.title + " [" + o.unit + "]").width + 14;
    ctx.font = "11px system-ui, DejaVu Sans, sans-serif";
    o.series.forEach((ser, s) => {
      ctx.strokeStyle = ser.color; ctx.lineWidth = 2; ctx.setLineDash(ser.dash || []);
      ctx.beginPath(); ctx.moveTo(x, 10); ctx.lineTo(x + 14, 10); ctx.stroke(); ctx.setLineDash([]);
      ctx.fillStyle = COLORS.axis; ctx.fillText(ser.label, x + 18, 4);
      x += 18 + ctx.measureText(ser.label).width + 12;
    });
    const d0 = this.data[0];
    const lastV = d0.length ? d0[d0.length - 1] * o.series[0].scale : NaN;
    if (Number.isFinite(lastV) && scope.frozen === null) {
      ctx.fillStyle = o.series[0].color; ctx.textAlign = "right";
      ctx.font = "600 11px ui-monospace, DejaVu Sans Mono, monospace";
      ctx.fillText(fmtSigned(lastV, o.digits) + " " + o.unit, w - R, 4);
    } else if (scope.frozen !== null) {
      ctx.fillStyle = "#fde68a"; ctx.textAlign = "right"; ctx.fillText("FROZEN", w - R, 4);
    }
    if (hasRight) {  // the right axis's name, written up its edge
      ctx.save(); ctx.translate(w - 6, T + (h - T - B) / 2); ctx.rotate(-Math.PI / 2);
      ctx.fillStyle = o.rightColor; ctx.textAlign = "center"; ctx.textBaseline = "bottom";
      ctx.font = "10px system-ui, DejaVu Sans, sans-serif"; ctx.fillText(o.rightUnit, 0, 0); ctx.restore();
    }
    return true;
  }
  timeAt(clientX) {
    const g = this.geom; if (!g) return null;
    const rect = this.canvas.getBoundingClientRect();
    const x = clientX - rect.left;
    if (x < g.L || x > g.w - g.R) return null;
    return g.tlo + ((x - g.L) / (g.w - g.L - g.R)) * g.win;
  }
}

function niceStep(raw) {
  if (!(raw > 0)) return 1;
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  const m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}
function fmtTick(v, step) {
  const d = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  const s = v.toFixed(Math.min(d, 4));
  return s === "-0" || /^-0\.0*$/.test(s) ? s.slice(1) : s;
}

const charts = {
  r: new StripChart($("chart-r"), {
    title: "cart position r", unit: "mm", minSpan: 4, digits: 2,
    series: [{ label: "r", color: COLORS.r, scale: 1 / MM }, { label: "r*", color: COLORS.ref, scale: 1 / MM, dash: [5, 4], width: 1.3 }],
  }),
  theta: new StripChart($("chart-theta"), {
    title: "seesaw angle \u03b8", unit: "deg", minSpan: 0.2, digits: 3,
    series: [{ label: "\u03b8", color: COLORS.theta, scale: 1 / DEG }, { label: "\u03b8*", color: COLORS.ref, scale: 1 / DEG, dash: [5, 4], width: 1.3 }],
  }),
  force: new StripChart($("chart-force"), {
    title: "force on the cart F", unit: "N", minSpan: 0.2, digits: 3,
    rightMinSpan: 0.1, rightUnit: "\u03c4_d [N\u00b7m]", rightColor: "#f87171",
    series: [
      { label: "F", color: COLORS.force, scale: 1 },
      { label: "push [N]", color: "#fbbf24", scale: 1, width: 1.2 },
      { label: "\u03c4_d \u2192", color: "#f87171", scale: 1, width: 1.2, axis: "right" },
    ],
  }),
  p: new StripChart($("chart-p"), {
    title: "chamber pressures", unit: "bar", minSpan: 0.2, digits: 3,
    series: [{ label: "p_A", color: COLORS.pa, scale: 1e-5 }, { label: "p_B", color: COLORS.pb, scale: 1e-5 }],
  }),
};

// ---------------------------------------------------------------- the seesaw drawing
const seesaw = {
  canvas: $("seesaw"),
  // geometry in metres (566 x 18 mm plate, Table I); the cart block is drawn 50 x 28 mm
  beam: 0.566, thick: 0.018, cartW: 0.05, cartH: 0.028, stroke: 0.12,
  scale: 0, px: 0, py: 0,
  tilt() { return Number($("tilt-scale").value) || 1; },
  draw() {
    const c = this.canvas, dpr = window.devicePixelRatio || 1;
    const w = Math.max(100, Math.round(c.clientWidth * dpr)), h = Math.round(w * 270 / 560);
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
    const ctx = c.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const W = w / dpr, H = h / dpr;
    ctx.clearRect(0, 0, W, H);
    // px per metre: the whole beam across 86 % of the width, unless an exaggerated tilt would
    // put its end into the floor: then small enough that a true tilt of SHOWN_TILT fits.
    this.py = H * 0.55; this.px = W / 2;
    const floorY = H * 0.88, half0 = this.beam / 2;
    const shown = Math.min(SHOWN_TILT * this.tilt(), 1.3);
    const fit = (floorY - this.py - 6) / (half0 * Math.sin(shown) + this.thick);
    const s = Math.min((W * 0.86) / this.beam, fit);
    this.scale = s;
    const st = lab.last || { r: 0, theta: 0, r_ref: 0, force: 0, tau_d: 0, cart_push: 0 };
    const th = Math.max(-shown, Math.min(shown, st.theta * this.tilt()));
    const M = (x, y) => [this.px + s * (x * Math.cos(th) - y * Math.sin(th)), this.py - s * (x * Math.sin(th) + y * Math.cos(th))];
    // floor and stand
    ctx.fillStyle = "#0a0f15"; ctx.fillRect(0, H * 0.88, W, H * 0.12);
    ctx.strokeStyle = "#2a3a4f"; ctx.beginPath(); ctx.moveTo(0, H * 0.88 + 0.5); ctx.lineTo(W, H * 0.88 + 0.5); ctx.stroke();
    ctx.fillStyle = "#324357";
    ctx.beginPath(); ctx.moveTo(this.px, this.py + 4); ctx.lineTo(this.px - 34, H * 0.88); ctx.lineTo(this.px + 34, H * 0.88); ctx.closePath(); ctx.fill();
    // angle scale
    ctx.strokeStyle = "#1e2b3b"; ctx.fillStyle = "#5b6b80"; ctx.font = "10px ui-monospace, DejaVu Sans Mono, monospace";
    ctx.textAlign = "center";
    for (const deg of [-4, -2, 0, 2, 4]) {
      const a = deg * DEG * this.tilt();
      const rr = this.beam / 2 * s + 8;
      const x = this.px + rr * Math.cos(a), y = this.py - rr * Math.sin(a);
      ctx.beginPath(); ctx.moveTo(x - 4 * Math.cos(a), y + 4 * Math.sin(a)); ctx.lineTo(x + 4 * Math.cos(a), y - 4 * Math.sin(a)); ctx.stroke();
      if (Math.abs(deg) === 4) ctx.fillText((deg > 0 ? "+" : "") + deg + "\u00b0", x + 14, y - 2);
    }
    // beam
    const half = this.beam / 2, t2 = this.thick / 2;
    ctx.fillStyle = "#8fa3ba"; ctx.strokeStyle = "#c7d4e2"; ctx.lineWidth = 1;
    poly(ctx, [M(-half, -t2), M(half, -t2), M(half, t2), M(-half, t2)]); ctx.fill(); ctx.stroke();
    // cylinder rail and stroke ends
    ctx.strokeStyle = "#46576c"; ctx.lineWidth = 4;
    line(ctx, M(-this.stroke - this.cartW / 2, t2 + 0.004), M(this.stroke + this.cartW / 2, t2 + 0.004));
    ctx.fillStyle = "#5d6f86";
    for (const e of [-1, 1]) { poly(ctx, [M(e * (this.stroke + this.cartW / 2), t2), M(e * (this.stroke + this.cartW / 2 + 0.01), t2), M(e * (this.stroke + this.cartW / 2 + 0.01), t2 + 0.02), M(e * (this.stroke + this.cartW / 2), t2 + 0.02)]); ctx.fill(); }
    // stroke ticks every 20 mm
    ctx.strokeStyle = "#3b4d63"; ctx.lineWidth = 1;
    for (let mm = -120; mm <= 120; mm += 20) {
      const a = M(mm * MM, -t2), b = M(mm * MM, -t2 - (mm % 60 === 0 ? 0.008 : 0.004));
      line(ctx, a, b);
    }
    // set point marker
    const rr = st.r_ref;
    ctx.fillStyle = COLORS.ref;
    const m0 = M(rr, t2 + this.cartH + 0.016), m1 = M(rr - 0.006, t2 + this.cartH + 0.028), m2 = M(rr + 0.006, t2 + this.cartH + 0.028);
    poly(ctx, [m0, m1, m2]); ctx.fill();
    ctx.strokeStyle = COLORS.ref; ctx.setLineDash([3, 3]); line(ctx, M(rr, t2), M(rr, t2 + this.cartH + 0.016)); ctx.setLineDash([]);
    // cart
    const r = st.r, cw = this.cartW / 2;
    const grad = ctx.createLinearGradient(0, 0, 0, H);
    grad.addColorStop(0, "#fbbf24"); grad.addColorStop(1, "#b45309");
    ctx.fillStyle = grad; ctx.strokeStyle = "#fde68a";
    poly(ctx, [M(r - cw, t2 + 0.002), M(r + cw, t2 + 0.002), M(r + cw, t2 + this.cartH), M(r - cw, t2 + this.cartH)]); ctx.fill(); ctx.stroke();
    // force arrow on the cart (scaled: 1 N = 40 mm, capped)
    const f = st.force + (st.cart_push || 0);
    if (Math.abs(f) > 0.005) {
      const len = Math.sign(f) * Math.min(0.09, 0.012 + Math.abs(f) * 0.04);
      ctx.strokeStyle = COLORS.force; ctx.fillStyle = COLORS.force; ctx.lineWidth = 2.5;
      arrow(ctx, M(r, t2 + this.cartH / 2), M(r + len, t2 + this.cartH / 2));
    }
    // load torque arc at the pivot
    if (Math.abs(st.tau_d) > 1e-6) {
      ctx.strokeStyle = "#f87171"; ctx.lineWidth = 2;
      const ccw = st.tau_d > 0;
      ctx.beginPath(); ctx.arc(this.px, this.py, 26, ccw ? -0.4 : Math.PI + 0.4, ccw ? -Math.PI + 0.4 : 0.4, ccw); ctx.stroke();
      ctx.fillStyle = "#f87171"; ctx.font = "11px system-ui, DejaVu Sans, sans-serif";
      ctx.fillText("\u03c4_d " + fmtSigned(st.tau_d, 2) + " N\u00b7m", this.px, this.py - 36);
    }
    // pivot
    ctx.fillStyle = "#0b1017"; ctx.strokeStyle = "#c7d4e2"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.arc(this.px, this.py, 5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    // labels
    ctx.fillStyle = COLORS.axis; ctx.font = "11px system-ui, DejaVu Sans, sans-serif"; ctx.textAlign = "left";
    ctx.fillText("to scale: 566 mm beam" + (this.tilt() > 1 ? ", tilt \u00d7" + this.tilt() : ""), 10, 16);
    if (lab.state && lab.state.estop) {
      ctx.fillStyle = "#ef4444"; ctx.font = "700 16px system-ui, DejaVu Sans, sans-serif"; ctx.textAlign = "center";
      ctx.fillText("E-STOP \u2014 actuator safe, zero force", W / 2, 24);
    } else if (lab.state && lab.state.paused) {
      ctx.fillStyle = "#eab308"; ctx.font = "700 15px system-ui, DejaVu Sans, sans-serif"; ctx.textAlign = "center";
      ctx.fillText("PAUSED", W / 2, 24);
    }
  },
  rFromEvent(ev) {
    const rect = this.canvas.getBoundingClientRect();
    const x = (ev.clientX - rect.left) * (this.canvas.width / (window.devicePixelRatio || 1)) / rect.width;
    const th = (lab.last ? lab.last.theta : 0) * this.tilt();
    return (x - this.px) / this.scale / Math.cos(th);
  },
};
function poly(ctx, pts) { ctx.beginPath(); ctx.moveTo(pts[0][0], pts[0][1]); for (const p of pts.slice(1)) ctx.lineTo(p[0], p[1]); ctx.closePath(); }
function line(ctx, a, b) { ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke(); }
function arrow(ctx, a, b) {
  line(ctx, a, b);
  const ang = Math.atan2(b[1] - a[1], b[0] - a[0]);
  ctx.beginPath(); ctx.moveTo(b[0], b[1]);
  ctx.lineTo(b[0] - 8 * Math.cos(ang - 0.4), b[1] - 8 * Math.sin(ang - 0.4));
  ctx.lineTo(b[0] - 8 * Math.cos(ang + 0.4), b[1] - 8 * Math.sin(ang + 0.4));
  ctx.closePath(); ctx.fill();
}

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
      $("exp-status").textContent = "needs 'cartseesaw reproduce' (not in this build)";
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

// Size a canvas to its displayed width in device pixels; return its context in CSS pixels.
function fit(canvas) {
  if (!canvas.dataset.aspect) canvas.dataset.aspect = String(canvas.height / canvas.width);
  const dpr = window.devicePixelRatio || 1;
  // Canvases of class "byheight" take their height from the layout (the Design view fits the
  // window's height); the others keep their aspect ratio.
  const W = Math.max(100, canvas.clientWidth || canvas.width);
  const H = canvas.classList.contains("byheight") && canvas.clientHeight ? canvas.clientHeight : Math.round(W * Number(canvas.dataset.aspect));
  if (canvas.width !== Math.round(W * dpr) || canvas.height !== Math.round(H * dpr)) { canvas.width = Math.round(W * dpr); canvas.height = Math.round(H * dpr); }
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, W, H);
  return { ctx, W, H };
}

function drawPoles(msg) {
  const { ctx, W, H } = fit($("polemap"));
  const pts = msg.open_loop.concat(msg.closed_loop || []);
  let re = 1, im = 1;
  for (const p of pts) { re = Math.max(re, Math.abs(p[0])); im = Math.max(im, Math.abs(p[1])); }
  re *= 1.15; im *= 1.2;
  const X = (x) => W / 2 + (x / re) * (W / 2 - 20), Y = (y) => H / 2 - (y / im) * (H / 2 - 16);
  ctx.fillStyle = "#10231a"; ctx.fillRect(20, 16, W / 2 - 20, H - 32);
  ctx.strokeStyle = COLORS.grid; ctx.beginPath(); ctx.moveTo(20, H / 2); ctx.lineTo(W - 20, H / 2); ctx.moveTo(W / 2, 16); ctx.lineTo(W / 2, H - 16); ctx.stroke();
  ctx.fillStyle = COLORS.axis; ctx.font = "10px ui-monospace, DejaVu Sans Mono, monospace"; ctx.textAlign = "center";
  ctx.textAlign = "right"; ctx.fillText("Re [1/s], \u00b1" + re.toFixed(1), W - 22, H - 22);
  ctx.textAlign = "left"; ctx.fillText("Im [rad/s], \u00b1" + im.toFixed(1), W / 2 + 6, 26);
  ctx.fillText("stable half-plane", 26, H - 22);
  ctx.lineWidth = 2;
  for (const p of msg.open_loop) {
    const x = X(p[0]), y = Y(p[1]); ctx.strokeStyle = "#f87171";
    ctx.beginPath(); ctx.moveTo(x - 5, y - 5); ctx.lineTo(x + 5, y + 5); ctx.moveTo(x + 5, y - 5); ctx.lineTo(x - 5, y + 5); ctx.stroke();
  }
  for (const p of msg.closed_loop || []) {
    ctx.strokeStyle = COLORS.r; ctx.beginPath(); ctx.arc(X(p[0]), Y(p[1]), 5, 0, 2 * Math.PI); ctx.stroke();
  }
}

function drawXY(canvas, curves, opts) {
  const { ctx, W, H } = fit(canvas);
  const L = 48, R = 10, T = 14, B = 20;
  let tmax = 0, lo = Infinity, hi = -Infinity;
  for (const c of curves) c.t.forEach((t, i) => {
    const v = c.y[i]; if (v === null || !Number.isFinite(v)) return;
    tmax = Math.max(tmax, t); lo = Math.min(lo, v * c.scale); hi = Math.max(hi, v * c.scale);
  });
  if (!Number.isFinite(lo)) { lo = -1; hi = 1; }
  if (hi - lo < 1) { const m = (hi + lo) / 2; lo = m - 0.5; hi = m + 0.5; }
  const pad = (hi - lo) * 0.1; lo -= pad; hi += pad; tmax = tmax || 1;
  const X = (t) => L + (t / tmax) * (W - L - R), Y = (v) => T + (1 - (v - lo) / (hi - lo)) * (H - T - B);
  ctx.strokeStyle = COLORS.grid; ctx.fillStyle = COLORS.axis; ctx.font = "10px ui-monospace, DejaVu Sans Mono, monospace";
  const step = niceStep((hi - lo) / 4);
  ctx.textAlign = "right"; ctx.textBaseline = "middle";
  for (let v = Math.ceil(lo / step) * step; v <= hi; v += step) {
    const y = Math.round(Y(v)) + 0.5; ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(W - R, y); ctx.stroke(); ctx.fillText(fmtTick(v, step), L - 5, y);
  }
  ctx.textAlign = "center"; ctx.textBaseline = "top";
  const ts = niceStep(tmax / 5);
  for (let t = 0; t <= tmax + 1e-9; t += ts) { const x = X(t); ctx.fillText(fmtTick(t, ts) + " s", x, H - B + 4); }
  for (const c of curves) {
    ctx.strokeStyle = c.color; ctx.lineWidth = c.width || 1.6; ctx.setLineDash(c.dash || []); ctx.beginPath();
    let pen = false;
    c.t.forEach((t, i) => {
      const v = c.y[i]; if (v === null || !Number.isFinite(v)) { pen = false; return; }
      const x = X(t), y = Y(v * c.scale); if (pen) ctx.lineTo(x, y); else { ctx.moveTo(x, y); pen = true; }
    });
    ctx.stroke(); ctx.setLineDash([]);
  }
  ctx.textAlign = "left"; ctx.textBaseline = "top"; ctx.font = "11px system-ui, DejaVu Sans, sans-serif";
  let x = L + 4;
  for (const c of curves) {
    ctx.fillStyle = c.color; ctx.fillText(c.label, x, 2); x += ctx.measureText(c.label).width + 14;
  }
  if (opts && opts.unit) { ctx.fillStyle = COLORS.axis; ctx.textAlign = "right"; ctx.fillText(opts.unit, W - R, 2); }
}

function drawPreview(p) {
  drawXY($("preview"), [
    { t: p.t, y: p.r_ref, scale: 1 / MM, color: COLORS.ref, label: "r*", dash: [5, 4], width: 1.2 },
    { t: p.t, y: p.r, scale: 1 / MM, color: COLORS.r, label: "r [mm]" },
    { t: p.t, y: p.theta, scale: 1 / DEG * 10, color: COLORS.theta, label: "\u03b8 [deg \u00d710]" },
  ], { unit: "mm" });
}

// ---------------------------------------------------------------- live step metrics
// The server scores each set-point step with analysis.metrics; this only formats the numbers.
function fmtMetric(v, kind, digits) {
  if (v === null || v === undefined) return "\u2014";
  if (v === "inf") return kind === "settling" ? "not yet" : kind === "rise" ? "not yet" : "\u221e";
  return v.toFixed(digits);
}
function renderMetrics(m) {
  const ago = m.elapsed;
  $("step-desc").textContent = (m.from === null ? "?" : fmtSigned(m.from / MM, 0)) + " \u2192 " + fmtSigned(m.to / MM, 0) +
    " mm at t = " + m.t0.toFixed(2) + " s, " + ago.toFixed(1) + " s scored" + (m.final ? " (final)" : "");
  for (const [kind, scale, unit, d] of [["r", 1 / MM, " mm", 2], ["theta", 1 / DEG, "\u00b0", 4]]) {
    const x = m[kind];
    $("m-" + kind + "-overshoot").textContent = x.overshoot === null ? "\u2014" : x.overshoot.toFixed(1) + " %";
    $("m-" + kind + "-rise_time").textContent = fmtMetric(x.rise_time, "rise", 3) + (typeof x.rise_time === "number" ? " s" : "");
    $("m-" + kind + "-settling_time").textContent = fmtMetric(x.settling_time, "settling", 3) + (typeof x.settling_time === "number" ? " s" : "");
    $("m-" + kind + "-steady_state_error").textContent = x.steady_state_error === null ? "\u2014" : fmtSigned(x.steady_state_error * scale, d) + unit;
  }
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
    if (b[0] > a[0]) $("rate").textContent = ((b[1] - a[1]) / ((b[0] - a[0]) / 1000)).toFixed(0) + " msg/s";
  }
  requestAnimationFrame(frame);
}

wire();
joinClass().then((ok) => { if (ok) connect(); });
requestAnimationFrame(frame);
