// graspd view: one page fed by server-sent events from /events; commands are same-origin POSTs.
"use strict";
const $ = (id) => document.getElementById(id);
const t0 = performance.now();
// Figures the browser test reads (and an operator can read in the console).
window.graspd = { firstFrameMs: null, frames: 0, events: 0, lastState: null, latenciesMs: [] };

let token = sessionStorage.getItem("graspd-token") || "";
const m = location.hash.match(/token=([^&]+)/);
if (m) { token = decodeURIComponent(m[1]); sessionStorage.setItem("graspd-token", token);
         history.replaceState(null, "", location.pathname); }
$("token").value = token;
$("token").addEventListener("change", () => {
  token = $("token").value.trim(); sessionStorage.setItem("graspd-token", token); tokenState(); });
function tokenState() {
  // Motion (execute, open, reset) needs the operator token; stop and E-stop never do.
  $("token-state").textContent = token ? "set" : "motion needs it";
  for (const b of document.querySelectorAll("button.motion")) b.disabled = !token;
}
tokenState();

function say(text, bad) { $("message").textContent = text; $("message").style.color = bad ? "#ff8a80" : "#ffd180"; }

async function post(name, body) {
  const headers = { "Content-Type": "application/json" };
  if (token) headers["X-Graspd-Token"] = token;
  say(name + " ...");
  try {
    const r = await fetch("/api/" + name, { method: "POST", headers, body: JSON.stringify(body || {}),
                                            credentials: "same-origin" });
    const j = await r.json();
    if (!r.ok) { say(name + " refused: " + j.error, true); return null; }
    say(name + ": " + (j.action ? `action #${j.action} started` + (j.rank ? ` (rank ${j.rank})` : "")
                                : (j.state || "done")));
    if (name === "plan") showPlan(j);
    return j;
  } catch (e) { say(name + " failed: " + e, true); return null; }
}

$("plan").onclick = () => post("plan");
$("execute").onclick = () => post("execute", { rank: parseInt($("rank").value, 10) || undefined });
$("open").onclick = () => post("open");
$("stop").onclick = () => post("stop");
$("reset").onclick = () => post("reset");
$("estop").onclick = () => post("estop");

// -- frame ------------------------------------------------------------------------------------
let loading = false, again = false, shownId = null;
async function loadFrame() {
  if (loading) { again = true; return; }
  loading = true;
  try {
    const r = await fetch("/api/frame?annotate=" + ($("annotate").checked ? 1 : 0), { cache: "no-store" });
    if (r.ok) {
      const blob = await r.blob();
      const url = URL.createObjectURL(blob);
      const img = $("frame");
      await new Promise((ok) => { img.onload = ok; img.onerror = ok; img.src = url; });
      if (img.dataset.url) URL.revokeObjectURL(img.dataset.url);
      img.dataset.url = url;
      shownId = r.headers.get("X-Frame-Id");
      img.dataset.frameId = shownId;
      const when = new Date(parseFloat(r.headers.get("X-Frame-Time")) * 1000);
      $("frame-caption").textContent = "frame " + shownId + " at " + when.toLocaleTimeString();
      window.graspd.frames++;
      if (window.graspd.firstFrameMs === null) window.graspd.firstFrameMs = performance.now() - t0;
    } else {
      const j = await r.json().catch(() => ({}));
      $("frame-caption").textContent = "no frame: " + (j.error || r.status);
    }
  } finally {
    loading = false;
    if (again) { again = false; loadFrame(); }
  }
}
$("annotate").onchange = loadFrame;

// -- plan -------------------------------------------------------------------------------------
function showPlan(r) {
  const plan = r.plan || {}, body = $("configs").tBodies[0];
  body.replaceChildren();
  const configs = plan.configurations || [];
  const best = configs.filter((c) => c.feasible !== false && c.reachable).map((c) => c.rank);
  for (const c of configs.slice(0, 20)) {
    const tr = document.createElement("tr");
    if (c.rank === Math.min(...best)) tr.className = "best";
    const q = c.quality || {};
    const p = c.success_probability ?? q.success_probability;
    for (const v of [c.rank, c.object, q.Q === undefined ? "" : q.Q.toFixed(4),
                     p === undefined || p === null ? "" : (100 * p).toFixed(0) + " %",
                     c.reachable ? "yes" : "no"]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    const td = document.createElement("td"), b = document.createElement("button");
    b.textContent = "execute"; b.className = "motion"; b.onclick = () => post("execute", { rank: c.rank });
    td.appendChild(b); tr.appendChild(td); body.appendChild(tr);
  }
  tokenState();
  // Predicted success only when the plan has it: otherwise the column stays hidden.
  const hasP = configs.some((c) => (c.success_probability ?? (c.quality || {}).success_probability) != null);
  for (const row of $("configs").rows) if (row.cells[3]) row.cells[3].hidden = !hasP;
  const rej = plan.rejections || {};
  $("rejections").textContent = configs.length ? "" : "Nothing graspable: " + (Object.entries(rej)
    .map(([stage, why]) => stage + ": " + Object.entries(why).map(([k, n]) => k + " " + n).join(", "))
    .join("; ") || "no object found");
  loadFrame();
}
async function fetchPlan() {
  const r = await fetch("/api/plan");
  if (r.ok) showPlan(await r.json());
}

// -- hand -------------------------------------------------------------------------------------
const FULL = { F1: 140, F2: 140, F3: 140, SPREAD: 180 };
function bar(cls, fraction) {
  // Widths through the CSSOM: the page's CSP forbids inline style attributes.
  const outer = document.createElement("div"), inner = document.createElement("div");
  outer.className = cls; inner.style.width = (100 * Math.max(0, Math.min(1, fraction))) + "%";
  outer.appendChild(inner); return outer;
}
function cell(text) { const s = document.createElement("span"); s.textContent = text; return s; }
function showHand(h) {
  const rows = [];
  for (const k of ["F1", "F2", "F3", "SPREAD"]) {
    const deg = (h.positions_deg || {})[k], s = (h.strain || {})[k];
    const row = document.createElement("div"); row.className = "row"; row.dataset.motor = k;
    row.append(cell(k), bar("bar", deg === undefined ? 0 : deg / FULL[k]),
               cell(deg === undefined ? "" : deg.toFixed(1) + "°"),
               bar("bar strain", s === undefined || s === null ? 0 : Math.abs(s) / (h.strain_full_scale || 4095)),
               cell(s === undefined || s === null ? "" : String(s)));
    rows.push(row);
  }
  $("hand").replaceChildren(...rows);
  const temps = Object.entries(h.temperature_c || {}).map(([k, v]) => k + " " + v.toFixed(1) + " °C");
  $("hand-caption").textContent = (h.stale ? "(" + h.why + "; last reading) " : "") + temps.join(", ");
  window.graspd.handReadings = (window.graspd.handReadings || 0) + 1;
}

// -- state and actions ------------------------------------------------------------------------
function showState(s, reason) {
  $("state").textContent = s; $("state").dataset.state = s;
  $("reason").textContent = reason || "";
  window.graspd.lastState = s;
}
function addStep(p) {
  const li = document.createElement("li");
  li.textContent = p.event === "done"
    ? `#${p.action} done: ${p.verdict}${p.reason ? " (" + p.reason + ")" : ""} at ${Math.round(p.t_ms)} ms`
    : `#${p.action} ${p.state} at ${Math.round(p.t_ms)} ms`;
  const tl = $("timeline");
  tl.appendChild(li);
  while (tl.children.length > 30) tl.removeChild(tl.firstChild);
}

const es = new EventSource("/events");
es.onerror = () => { $("link").textContent = "view unreachable: retrying"; };
es.addEventListener("link", (e) => {
  const p = JSON.parse(e.data);
  $("link").textContent = p.connected ? "live" : "daemon unreachable: " + p.error;
  if (p.connected) { fetchPlan(); loadFrame(); }
});
es.addEventListener("status", (e) => {
  const s = JSON.parse(e.data); showState(s.state, s.reason);
});
es.addEventListener("state", (e) => {
  const p = JSON.parse(e.data); window.graspd.events++;
  if (p.time) window.graspd.latenciesMs.push(Date.now() - p.time * 1000);
  showState(p.state, p.reason || (p.camera ? "camera: " + p.camera : ""));
  loadFrame();
});
es.addEventListener("plan", () => { fetchPlan(); });
let lastHand = {};
es.addEventListener("action", (e) => {
  const p = JSON.parse(e.data); addStep(p);
  // While an action holds the hand, its own readings (HOLDING, LIFTING) feed the bars.
  let d = (p.detail || {}).position_deg ? p.detail : null;
  for (const st of p.steps || []) if (st.detail && st.detail.position_deg) d = st.detail;
  if (d) showHand({ ...lastHand, stale: false,
    positions_deg: { ...(lastHand.positions_deg || {}), ...d.position_deg },
    strain: { ...(lastHand.strain || {}), ...(d.strain || {}) } });
});
es.addEventListener("hand", (e) => { lastHand = JSON.parse(e.data); showHand(lastHand); });
es.addEventListener("frame", () => { loadFrame(); });
setInterval(() => {
  $("stats").textContent = `first frame ${window.graspd.firstFrameMs === null ? "-" :
    Math.round(window.graspd.firstFrameMs) + " ms"}, ${window.graspd.frames} frames`;
}, 1000);
loadFrame();
