// cartseesaw lab front end, part 1 of 2: constants, the shared state, and the drawing (scopes,
// the seesaw, the design view's plots). Plain JavaScript, own canvas drawing, no third-party
// code. Values from the server are SI; the drawing converts to mm and degrees. app.js (loaded
// after this file) holds the connection, the controls and the wiring. Protocol: docs/lab.md.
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
    // One margin for every scope, with or without a right axis, so their time axes (and the
    // cursors) line up.
    const L = 54, R = 60, T = 20, B = 18;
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
    this.floorY = floorY;
    this.lowest = this.py + s * (half0 * Math.abs(Math.sin(th)) + this.thick / 2 * Math.cos(th));  // lowest beam corner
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
      if (Math.abs(deg) === 4) ctx.fillText((deg > 0 ? "+" : "") + deg + "\u00b0", Math.min(x + 14, W - 12), y - 8);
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


// ---------------------------------------------------------------- design view plots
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
    // Not reached yet: at least as long as the step has been scored ("> 4.2 s").
    const time = (v) => (v === "inf" ? "> " + ago.toFixed(1) + " s" : fmtMetric(v, "", 3) + (typeof v === "number" ? " s" : ""));
    $("m-" + kind + "-rise_time").textContent = time(x.rise_time);
    $("m-" + kind + "-settling_time").textContent = time(x.settling_time);
    // Before the step has settled, the mean error so far is shown in brackets.
    const settled = typeof x.settling_time === "number";
    const sse = x.steady_state_error === null ? "\u2014" : fmtSigned(x.steady_state_error * scale, d) + unit;
    $("m-" + kind + "-steady_state_error").textContent = settled || sse === "\u2014" ? sse : "(" + sse + ")";
  }
}
