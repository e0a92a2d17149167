// The dashboard page: live plots over a WebSocket, panels made from the nodes' own
// parameter descriptors, recording, experiments and past runs. No network beyond
// this server: uPlot comes from /vendor, served from the pinned package.
"use strict";

const $ = (id) => document.getElementById(id);
const PLOTS = {
  state: {el: "plot-state", channels: ["theta", "phi", "theta_dot", "phi_dot"],
          labels: ["θ (rad)", "φ (rad)", "θ̇ (rad/s)", "φ̇ (rad/s)"]},
  control: {el: "plot-control", channels: ["u", "u_lqr", "u_comp", "u_int", "u_swing"],
            labels: ["u", "u LQR", "u comp", "u int", "u swing"]},
  estimate: {el: "plot-estimate", channels: ["coulomb", "viscous", "offset"],
             labels: ["Coulomb (u)", "viscous (u/(rad/s))", "offset (u)"]},
};
const COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd"];
const state = {windowS: 20, data: {}, plots: {}, dirty: false, status: null, socket: null,
               lastFrame: 0, busy: false, nodes: [], panels: {}};
window.dashboard = state;      // for the tests and for a curious user's console

// ------------------------------------------------------------------ plots
function makePlots() {
  for (const [name, p] of Object.entries(PLOTS)) {
    state.data[name] = {t: [], cols: p.channels.map(() => [])};
    const el = $(p.el);
    const opts = {
      width: Math.max(300, el.clientWidth || 600), height: 170,
      scales: {x: {time: false}},
      legend: {live: false},
      cursor: {show: false},
      axes: [{label: "t (s)"}, {}],
      series: [{}].concat(p.labels.map((label, i) => ({label, stroke: COLOURS[i], width: 1,
                                                       points: {show: false}}))),
    };
    state.plots[name] = new uPlot(opts, [[], ...p.channels.map(() => [])], el);
  }
  window.addEventListener("resize", () => {
    for (const [name, p] of Object.entries(PLOTS)) {
      state.plots[name].setSize({width: Math.max(300, $(p.el).clientWidth), height: 170});
    }
  });
}

function append(name, cols, replace) {
  const d = state.data[name];
  const p = PLOTS[name];
  if (replace) { d.t = []; d.cols = p.channels.map(() => []); }
  const t = cols.t || [];
  for (let k = 0; k < t.length; k++) {
    if (d.t.length && t[k] < d.t[d.t.length - 1] - state.windowS) {   // a reset: start over
      d.t = []; d.cols = p.channels.map(() => []);
    }
    d.t.push(t[k]);
    p.channels.forEach((c, i) => d.cols[i].push(cols[c][k]));
  }
  const newest = d.t.length ? d.t[d.t.length - 1] : 0;
  let cut = 0;
  while (cut < d.t.length && d.t[cut] < newest - state.windowS) cut++;
  if (cut) { d.t.splice(0, cut); d.cols.forEach((c) => c.splice(0, cut)); }
  if (t.length) state.dirty = true;
}

// The page shares the machine with the control loop: it redraws at most DRAW_HZ times a
// second, none while hidden, and with no more points per line than the plot has pixels.
const DRAW_HZ = 10;

function thin(d, width) {
  const n = d.t.length;
  const step = Math.max(1, Math.ceil(n / Math.max(100, width)));
  if (step === 1) return [d.t, d.cols];
  const idx = [];
  for (let k = n - 1; k >= 0; k -= step) idx.push(k);
  idx.reverse();
  return [idx.map((k) => d.t[k]), d.cols.map((c) => idx.map((k) => c[k]))];
}

function draw() {
  if (state.dirty && !document.hidden) {
    state.dirty = false;
    for (const name of Object.keys(PLOTS)) {
      const d = state.data[name];
      const newest = d.t.length ? d.t[d.t.length - 1] : 0;
      const [t, cols] = thin(d, state.plots[name].width);
      state.plots[name].setData([t.map((x) => x - newest), ...cols]);
    }
  }
}

// A timer, not an animation-frame loop: a loop asks the browser for a frame 60 times a
// second even with nothing new; this wakes it DRAW_HZ times and draws only what changed.
function drawLoop() {
  setTimeout(() => requestAnimationFrame(() => { draw(); drawLoop(); }), 1000 / DRAW_HZ);
}

// ----------------------------------------------------------------- socket
function connect() {
  const socket = new WebSocket(`ws://${location.host}/ws`);
  state.socket = socket;
  socket.onopen = () => setConnection("ok", "connected");
  socket.onmessage = (event) => {
    const msg = JSON.parse(event.data);
    state.lastFrame = performance.now();
    if ($("connection").textContent !== "connected") setConnection("ok", "connected");
    if (msg.status && msg.status.window_s) state.windowS = msg.status.window_s;
    for (const [name, cols] of Object.entries(msg.streams || {})) {
      if (state.data[name]) append(name, cols, msg.type === "snapshot");
    }
    if (msg.status) showStatus(msg.status);
  };
  socket.onclose = () => {
    setConnection("bad", "server lost: reconnecting…");
    showBanner("The dashboard server is not answering (stopped, or the network to it is " +
               "down). Reconnecting every 2 s; nothing on this page is live meanwhile.");
    setTimeout(connect, 2000);
  };
}

function setConnection(kind, text) {
  const el = $("connection");
  el.className = `badge ${kind}`;
  el.textContent = text;
}

function showBanner(text) {
  const el = $("banner");
  el.textContent = text || "";
  el.classList.toggle("hidden", !text);
}

// Text set only when it changes: every change is a layout and a paint.
function setText(id, text, className) {
  const el = $(id);
  if (el.textContent !== text) el.textContent = text;
  if (className !== undefined && el.className !== className) el.className = className;
}

let lastAgeShown = 0;

function showStatus(s) {
  state.status = s;
  setText("mode", `mode: ${s.mode_name}`, "badge " + (s.mode_name === "fault" ? "bad" : ""));
  setText("catch", s.caught ? `caught ${s.caught_for_s != null ?
    s.caught_for_s.toFixed(0) + " s" : ""}` : "not caught", "badge " + (s.caught ? "ok" : ""));
  if (performance.now() - lastAgeShown > 500 || s.lost) {
    lastAgeShown = performance.now();
    setText("age", s.state_age_s == null ? "no state yet" :
      `last state ${(s.state_age_s * 1000).toFixed(0)} ms ago`);
  }
  if (s.lost) {
    showBanner(s.state_age_s == null ? "No state from the plant or driver yet: is the graph " +
      "running on this ROS domain?" : `No state for ${s.state_age_s.toFixed(1)} s: the graph ` +
      "is lost (a node stopped or crashed). The plots are frozen at the last state.");
  } else if (state.socket && state.socket.readyState === 1) {
    showBanner("");
  }
  showRecording(s.recording);
  showScenario(s.scenario);
}

// ------------------------------------------------------------------ calls
async function api(path, body) {
  const response = await fetch(path, body === undefined ? {} : {
    method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(body)});
  let value;
  try { value = await response.json(); } catch (e) {
    value = {ok: false, reason: `${response.status} ${response.statusText}`};
  }
  return value;
}

// -------------------------------------------------------------- recording
function showRecording(rec) {
  const scenarioOn = state.status && state.status.scenario &&
    state.status.scenario.state === "running";
  $("record-start").disabled = !!rec || scenarioOn || state.busy;
  $("record-stop").disabled = !rec || state.busy;
  $("bag-name").disabled = !!rec || scenarioOn;
  if (rec) {
    const s = (Date.now() / 1000 - rec.started).toFixed(0);
    setText("record-status", `recording into ${rec.bag} (${s} s)`);
  } else if (!state.busy && !$("record-status").dataset.keep) {
    setText("record-status", "not recording");
  }
}

async function record(action) {
  state.busy = true;
  $("record-start").disabled = $("record-stop").disabled = true;
  $("record-status").textContent = action === "start" ? "starting the recorder…" :
    "stopping: closing the bag…";
  const r = await api("/api/record", {action, name: $("bag-name").value});
  state.busy = false;
  $("record-status").dataset.keep = r.ok ? "" : "1";
  if (!r.ok) $("record-status").textContent = `refused: ${r.reason}`;
  else if (action === "stop") { $("record-status").textContent = `saved ${r.result.bag}`;
    $("record-status").dataset.keep = "1"; loadRuns(); }
}

// ---------------------------------------------------------------- scenarios
function showScenario(sc) {
  const running = sc && sc.state === "running";
  document.querySelectorAll("[data-scenario]").forEach((b) => {
    b.disabled = running || !!(state.status && state.status.recording);
  });
  $("scenario-cancel").disabled = !running;
  // Panels of the nodes a scenario changes are locked while it plays.
  document.querySelectorAll("#panels fieldset").forEach((f) => { f.disabled = running; });
  if (!sc) return;
  const value = sc.duration_s ? Math.round(100 * sc.t / sc.duration_s) / 100 : 0;
  if ($("scenario-progress").value !== value) $("scenario-progress").value = value;
  const words = {running: `playing ${sc.name}: ${sc.t.toFixed(1)} of ${sc.duration_s} s`,
                 done: `${sc.name} done: ${sc.bag}`, cancelled: `${sc.name} cancelled`,
                 failed: `${sc.name} failed: ${sc.message}`};
  const text = words[sc.state] || sc.state;
  if ($("scenario-status").textContent !== text) {
    $("scenario-status").textContent = text;
    if (sc.state !== "running") loadRuns();
  }
}

async function startScenario(name) {
  const r = await api("/api/scenario", {name});
  if (!r.ok) $("scenario-status").textContent = `refused: ${r.reason}`;
}

// ---------------------------------------------------------------- panels
function groupOf(name) {
  const dot = name.indexOf(".");
  return dot < 0 ? "general" : name.slice(0, dot);
}

function inputFor(p) {
  let el;
  if (p.type === "boolean") {
    el = document.createElement("input"); el.type = "checkbox"; el.checked = p.value;
  } else if (p.choices && p.choices.length) {
    el = document.createElement("select");
    for (const c of p.choices) { const o = document.createElement("option"); o.textContent = c;
      el.appendChild(o); }
    el.value = p.value;
  } else {
    el = document.createElement("input");
    el.type = (p.type === "double" || p.type === "integer") ? "number" : "text";
    if (p.type === "double") el.step = "any";
    if (p.min != null && Math.abs(p.min) < 1e300) el.min = p.min;
    if (p.max != null && Math.abs(p.max) < 1e300) el.max = p.max;
    el.value = Array.isArray(p.value) ? JSON.stringify(p.value) : p.value;
  }
  el.disabled = p.read_only;
  el.dataset.name = p.name;
  el.dataset.type = p.type;
  el.title = p.description + (p.read_only ? " (read-only: set at start)" : "");
  const mark = () => el.classList.add("changed");
  el.addEventListener("input", mark); el.addEventListener("change", mark);
  return el;
}

function valueOf(el) {
  const type = el.dataset.type;
  if (type === "boolean") return el.checked;
  if (type === "double") return Number(el.value);
  if (type === "integer") return parseInt(el.value, 10);
  if (type.endsWith("array")) {
    try { return JSON.parse(el.value); } catch (e) { return el.value; }
  }
  return el.value;
}

function buildPanel(node, params) {
  const panel = document.createElement("div");
  panel.className = "panel";
  panel.id = `panel-${node}`;
  const title = document.createElement("h3"); title.textContent = node; panel.appendChild(title);
  const groups = {};
  for (const p of params) {
    if (p.name === "use_sim_time" || p.name.startsWith("qos_overrides") ||
        p.name === "start_type_description_service") continue;
    (groups[groupOf(p.name)] = groups[groupOf(p.name)] || []).push(p);
  }
  for (const [group, rows] of Object.entries(groups)) {
    const fs = document.createElement("fieldset");
    fs.dataset.node = node; fs.dataset.group = group;
    const legend = document.createElement("legend"); legend.textContent = group;
    fs.appendChild(legend);
    for (const p of rows) {
      const row = document.createElement("div"); row.className = "row";
      const label = document.createElement("label"); label.textContent = p.name;
      label.title = p.description;
      row.appendChild(label); row.appendChild(inputFor(p)); fs.appendChild(row);
    }
    if (rows.some((p) => !p.read_only)) {
      const apply = document.createElement("button");
      apply.textContent = "Apply";
      apply.className = "apply";
      apply.title = `set every changed ${group} parameter together (all or none)`;
      const reason = document.createElement("div"); reason.className = "reason";
      apply.addEventListener("click", () => applyGroup(node, fs, reason));
      fs.appendChild(apply); fs.appendChild(reason);
    }
    panel.appendChild(fs);
  }
  return panel;
}

async function applyGroup(node, fs, reason) {
  const changed = [...fs.querySelectorAll(".changed")];
  if (!changed.length) { reason.textContent = "nothing changed"; reason.className = "reason";
    return; }
  const values = {};
  for (const el of changed) values[el.dataset.name] = valueOf(el);
  reason.textContent = "setting…"; reason.className = "reason";
  const r = await api(`/api/params/${node}`, {values});
  if (r.ok) {
    reason.textContent = "accepted"; reason.className = "reason accepted";
    changed.forEach((el) => el.classList.remove("changed"));
  } else {
    reason.textContent = `refused: ${r.reason}`; reason.className = "reason refused";
  }
}

// The line in place of a node's panel that says why it is not there (one per node).
function sayWhyNoPanel(box, node, kind, text) {
  let e = $(`error-${node}`);
  if (!e) { e = document.createElement("div"); e.id = `error-${node}`; box.appendChild(e); }
  e.className = `reason ${kind}`;
  e.textContent = `${node}: ${text}`;
}

async function loadPanels() {
  const nodes = await api("/api/nodes");
  const box = $("panels");
  if (!nodes.ok) { box.textContent = `cannot list the nodes: ${nodes.reason}`; return; }
  const {configured, on_graph: onGraph} = nodes.result;
  if (!onGraph.length) {
    box.textContent = "no node of the graph found yet; retrying…";
    setTimeout(loadPanels, 2000); return;
  }
  if (!Object.keys(state.panels).length) { box.textContent = ""; box.classList.remove("muted"); }
  let missing = false;
  for (const node of configured) {
    if (state.panels[node]) continue;
    if (!onGraph.includes(node)) {
      // a graph starting shows its nodes one by one: wait for this one, and say so
      sayWhyNoPanel(box, node, "muted", "not on the graph (yet); looking again every 2 s");
      missing = true;
      continue;
    }
    const r = await api(`/api/params/${node}`);
    if (!r.ok) {
      // said, and asked again: a node just discovered may not answer yet
      sayWhyNoPanel(box, node, "refused", `${r.reason} (retrying)`);
      missing = true;
      continue;
    }
    $(`error-${node}`)?.remove();
    state.panels[node] = r.result;
    box.appendChild(buildPanel(node, r.result));
  }
  if (state.status) showScenario(state.status.scenario);
  if (missing) setTimeout(loadPanels, 2000);
}

// ------------------------------------------------------------------ runs
async function loadRuns() {
  const r = await api("/api/runs");
  const list = $("runs-list");
  list.textContent = "";
  if (!r.ok) { list.innerHTML = `<tr><td class="reason refused"></td></tr>`;
    list.firstChild.firstChild.textContent = r.reason; return; }
  if (!r.result.length) { list.innerHTML = `<tr><td class="muted">no runs yet</td></tr>`; return; }
  for (const run of r.result) {
    const tr = document.createElement("tr");
    tr.dataset.run = run.name;
    const name = document.createElement("td"); name.textContent = run.name; tr.appendChild(name);
    for (const [key, kind, label] of [["report", "report", "report"],
                                      ["gap_report", "gap", "gap"]]) {
      const td = document.createElement("td");
      if (run[key]) {
        const a = document.createElement("a"); a.href = `/runs/${run[key]}`; a.target = "_blank";
        a.textContent = label; td.appendChild(a);
      } else {
        const b = document.createElement("button"); b.className = "small";
        b.textContent = `make ${label}`;
        b.addEventListener("click", async () => {
          b.disabled = true; b.textContent = "working…";
          td.querySelector(".reason")?.remove();
          const m = await api("/api/runs", {name: run.name, kind});
          if (m.ok) { loadRuns(); return; }
          // the command's own last line, on the page: a title alone is never seen
          b.textContent = `make ${label}`; b.disabled = false;
          const why = document.createElement("span"); why.className = "reason refused";
          why.textContent = ` failed: ${m.reason}`; td.appendChild(why);
        });
        td.appendChild(b);
      }
      tr.appendChild(td);
    }
    list.appendChild(tr);
  }
}

// ------------------------------------------------------------------ start
window.addEventListener("load", () => {
  makePlots();
  drawLoop();
  connect();
  $("record-start").addEventListener("click", () => record("start"));
  $("record-stop").addEventListener("click", () => record("stop"));
  document.querySelectorAll("[data-scenario]").forEach((b) =>
    b.addEventListener("click", () => startScenario(b.dataset.scenario)));
  $("scenario-cancel").addEventListener("click", () => api("/api/scenario", {action: "cancel"}));
  $("runs-refresh").addEventListener("click", loadRuns);
  $("bag-name").value = "live-" + new Date().toISOString().slice(0, 19).replace(/[:T]/g, "-");
  loadPanels();
  loadRuns();
  // A page whose socket is open but silent is as lost as a closed one.
  setInterval(() => {
    if (state.socket && state.socket.readyState === 1 && state.lastFrame &&
        performance.now() - state.lastFrame > 3000) {
      setConnection("bad", "server silent");
    }
  }, 1000);
});
