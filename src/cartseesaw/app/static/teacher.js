// The teacher's page: the join link and QR code, the sessions live, e-stop/reset/broadcast.
// The key comes from the URL fragment (#key=...), which browsers never send to a server.
"use strict";
const $ = (id) => document.getElementById(id);
const teacher = { rows: [], cls: null, ws: null, events: [] };
window.teacher = teacher;

function notify(text, kind) {
  const div = document.createElement("div");
  div.className = "msg" + (kind ? " " + kind : ""); div.textContent = text;
  $("messages").appendChild(div); setTimeout(() => div.remove(), 5000);
}
function send(obj) { if (teacher.ws && teacher.ws.readyState === WebSocket.OPEN) teacher.ws.send(JSON.stringify(obj)); }

function render(items) {
  teacher.rows = items;
  $("n-sessions").textContent = String(items.length);
  const body = $("rows"); body.innerHTML = "";
  for (const it of items) {
    const tr = document.createElement("tr");
    const cells = [it.session, it.student, it.controller, it.rig, it.setpoint_mm.toFixed(0), it.r_mm.toFixed(1), it.t.toFixed(1),
      it.state + (it.sequence ? " \u00b7 " + it.sequence : ""), it.alarms.join(", ") || "\u2014", it.rtf === null ? "\u2014" : it.rtf.toFixed(3)];
    cells.forEach((c, i) => {
      const td = document.createElement("td"); td.textContent = c;
      if (i === 7 && it.state === "estop") td.className = "estop";
      if (i === 8 && it.alarms.length) td.className = "alarm-on";
      tr.appendChild(td);
    });
    const td = document.createElement("td");
    for (const [action, label] of [["estop", "E-stop"], ["reset", "Reset"]]) {
      const b = document.createElement("button"); b.className = "btn small-btn"; b.textContent = label;
      b.dataset.action = action; b.dataset.session = it.session;
      b.onclick = () => send({ type: action, session: it.session });
      td.appendChild(b);
    }
    tr.appendChild(td); body.appendChild(tr);
  }
}

function connect() {
  const key = new URLSearchParams(location.hash.slice(1)).get("key") || "";
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws/teacher?key=" + encodeURIComponent(key));
  teacher.ws = ws;
  ws.onopen = () => { $("conn").textContent = "connected"; $("conn-lamp").className = "lamp on"; };
  ws.onclose = (ev) => {
    $("conn").textContent = ev.code === 1008 ? "refused: " + (ev.reason || "wrong key") : "disconnected";
    $("conn-lamp").className = "lamp off";
    if (ev.code !== 1008) setTimeout(connect, 2000);
  };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "class") {
      teacher.cls = msg;
      $("join-url").textContent = msg.join_url; $("join-url").href = msg.join_url;
      $("code").textContent = msg.code; $("per-student").textContent = String(msg.sessions_per_student);
      if (msg.qr) $("qr").src = msg.qr; else $("qr").alt = "install segno for the QR code (pip install segno)";
    } else if (msg.type === "sessions") { render(msg.items); $("n-students").textContent = String(msg.students); }
    else if (msg.type === "event") { teacher.events.push(msg.message); notify(msg.message); }
    else if (msg.type === "error") { teacher.events.push(msg.message); notify(msg.message, "error"); }
  };
}

$("estop-all").onclick = () => send({ type: "estop", session: "all" });
$("reset-all").onclick = () => send({ type: "reset", session: "all" });
$("bc-send").onclick = () => {
  const points = $("bc-points").value.split(/[ ,;]+/).filter((x) => x !== "").map(Number);
  if (!points.length || points.some((v) => !Number.isFinite(v) || Math.abs(v) > 110)) { notify("set points: numbers in [-110, 110] mm", "error"); return; }
  send({ type: "broadcast", points_mm: points, hold_s: Number($("bc-hold").value) || 5 });
};
connect();
