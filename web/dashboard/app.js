// lane_following dashboard page: reconfigure widgets, live views, plots, arm / e-stop.
// Served by lane_following/ros/dashboard_node.py; nothing is fetched from anywhere else.
"use strict";
(function () {
  const CFG = window.DASHBOARD || {};
  const token = CFG.token || new URLSearchParams(location.search).get("token") || "";
  const state = {servers: {}, order: [], node: null, images: [], status: {}, now: 0, series: {},
                 latencies: [], pending: 0, estopPressedAt: null, frames: [0, 0]};
  window.dashboardState = state;  // read by the browser test
  const $ = (id) => document.getElementById(id);

  async function post(path, body, raw) {
    const headers = {};
    headers[CFG.tokenHeader || "X-Dashboard-Token"] = token;
    if (!raw) headers["Content-Type"] = "application/json";
    const r = await fetch(path, {method: "POST", headers: headers, body: raw ? body : JSON.stringify(body)});
    const data = await r.json().catch(() => ({ok: false, reason: "HTTP " + r.status}));
    if (r.status === 403) data.reason = data.reason || "wrong token";
    return data;
  }

  // ---- websocket --------------------------------------------------------------------------------
  let ws = null;
  const watching = [null, null];
  function connect() {
    ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    ws.binaryType = "arraybuffer";
    ws.onopen = () => { chip("st-conn", "connected", "good"); watching.forEach((t, i) => t && watch(i, t, true)); };
    ws.onclose = () => { chip("st-conn", "disconnected", "bad"); setTimeout(connect, 1000); };
    ws.onmessage = (ev) => (typeof ev.data === "string" ? onText(JSON.parse(ev.data)) : onFrame(ev.data));
  }
  function send(obj) { if (ws && ws.readyState === 1) ws.send(JSON.stringify(obj)); }

  function onText(m) {
    if (m.type === "servers") { setServers(m.servers); setImages(m.images); }
    else if (m.type === "values") { applyValues(m.node, m.values); }
    else if (m.type === "status") { state.status = m.status || {}; showStatus(); }
    else if (m.type === "tick") { onTick(m); }
    else if (m.type === "history") { state.series = m.points; state.now = m.now; draw(); }
  }

  // ---- reconfigure ------------------------------------------------------------------------------
  function setServers(list) {
    const prev = state.node;
    const key = JSON.stringify(list.map((s) => [s.node, s.groups]));
    if (key === state.serversKey) { list.forEach((s) => applyValues(s.node, s.values)); return; }
    state.serversKey = key;  // re-rendered only when a server or a description changed
    state.servers = {}; state.order = [];
    list.forEach((s) => { state.servers[s.node] = s; state.order.push(s.node); });
    const sel = $("node-select");
    sel.innerHTML = "";
    state.order.forEach((n) => { const o = document.createElement("option"); o.value = n; o.textContent = n; sel.appendChild(o); });
    state.node = state.servers[prev] ? prev : (state.order[0] || null);
    if (state.node) sel.value = state.node;
    renderParams();
  }
  $("node-select").onchange = (e) => { state.node = e.target.value; renderParams(); };

  function renderParams() {
    const root = $("params");
    root.innerHTML = "";
    const s = state.servers[state.node];
    if (!s) { root.textContent = "no dynamic_reconfigure server found yet"; return; }
    $("preset-save").href = "/api/preset?node=" + encodeURIComponent(s.node);
    root.appendChild(renderGroup(s, s.groups, true));
  }

  function renderGroup(s, g, isRoot) {
    const box = document.createElement(isRoot ? "div" : "fieldset");
    if (!isRoot) { const l = document.createElement("legend"); l.textContent = g.name; box.appendChild(l); }
    g.widgets.forEach((w) => box.appendChild(renderWidget(s, w)));
    g.groups.forEach((sub) => box.appendChild(renderGroup(s, sub, false)));
    return box;
  }

  function renderWidget(s, w) {
    const row = document.createElement("div");
    row.className = "param"; row.dataset.name = w.name; row.dataset.node = s.node;
    const label = document.createElement("label");
    label.textContent = w.name; label.title = w.description;
    row.appendChild(label);
    const value = s.values[w.name];
    let main, entry = null;
    if (w.kind === "checkbox") {
      main = document.createElement("input"); main.type = "checkbox"; main.checked = !!value;
      main.onchange = () => change(s.node, w, main.checked, row);
    } else if (w.kind === "dropdown") {
      main = document.createElement("select");
      w.options.forEach((o) => { const op = document.createElement("option"); op.value = JSON.stringify(o.value);
        op.textContent = o.name + " (" + o.value + ")"; op.title = o.description; main.appendChild(op); });
      main.value = JSON.stringify(value);
      main.onchange = () => change(s.node, w, JSON.parse(main.value), row);
    } else if (w.kind === "text") {
      main = document.createElement("input"); main.type = "text"; main.value = value == null ? "" : value;
      main.onchange = () => change(s.node, w, main.value, row);
    } else {
      main = document.createElement("input"); main.type = "range";
      main.min = w.min; main.max = w.max; main.step = w.kind === "int" ? 1 : "any";
      main.value = value;
      entry = document.createElement("input"); entry.type = "number"; entry.step = "any"; entry.value = value;
      main.oninput = () => { entry.value = main.value; };
      main.onchange = () => change(s.node, w, Number(main.value), row);
      entry.onchange = () => { if (entry.value !== "") change(s.node, w, Number(entry.value), row); };
      entry.className = "entry";
    }
    main.className = (main.className ? main.className + " " : "") + "main";
    main.title = w.description + (w.min != null ? " [" + w.min + " .. " + w.max + "]" : "");
    row.appendChild(main);
    if (entry) row.appendChild(entry); else row.appendChild(document.createElement("span"));
    const msg = document.createElement("div"); msg.className = "msg small"; msg.textContent = w.description;
    row.appendChild(msg);
    return row;
  }

  function showValue(row, w, v) {
    const main = row.querySelector(".main"), entry = row.querySelector(".entry");
    if (w.kind === "checkbox") main.checked = !!v;
    else if (w.kind === "dropdown") main.value = JSON.stringify(v);
    else main.value = v;
    if (entry) entry.value = v;
  }

  // One request in flight per parameter: a value chosen meanwhile (arrow keys, a quick drag) waits, and only
  // the newest waiting one is sent when the reply comes (latest wins, no queue of stale values).
  const inFlight = {};
  function change(node, w, value, row) {
    const key = node + " " + w.name;
    if (inFlight[key]) { inFlight[key].next = {value: value}; return; }
    inFlight[key] = {next: null};
    state.pending += 1;
    sendChange(node, w, value, row).finally(() => {
      const next = inFlight[key].next;
      delete inFlight[key];
      state.pending -= 1;
      if (next) change(node, w, next.value, row);
    });
  }
  async function sendChange(node, w, value, row) {
    const t0 = performance.now();
    const msg = row.querySelector(".msg");
    msg.className = "msg small"; msg.textContent = "sending " + value + " ...";
    const r = await post("/api/set", {node: node, name: w.name, value: value});
    const ms = performance.now() - t0;
    if (r.accepted !== undefined && r.accepted !== null) {
      showValue(row, w, r.accepted);
      const s = state.servers[node]; if (s) s.values[w.name] = r.accepted;
    }
    if (r.ok) {
      msg.className = "msg small accepted"; msg.textContent = "accepted " + r.accepted + " (" + ms.toFixed(0) + " ms)";
    } else {
      msg.className = "msg small rejected";
      msg.textContent = "rejected: " + (r.reason || "?") + (r.accepted !== undefined ? " - kept " + r.accepted : "");
    }
    state.latencies.push({name: w.name, ms: ms, ok: !!r.ok});
    $("last-change").textContent = node + " " + w.name + ": " + (r.ok ? "accepted" : "rejected") + " in " + ms.toFixed(0) + " ms";
  }

  function applyValues(node, values) {
    const s = state.servers[node];
    if (!s) return;
    s.values = values;
    if (node === state.node) {
      document.querySelectorAll("#params .param").forEach((row) => {
        const w = findWidget(s.groups, row.dataset.name);
        if (w && values[w.name] !== undefined && document.activeElement !== row.querySelector(".entry")) showValue(row, w, values[w.name]);
      });
    }
  }
  function findWidget(g, name) {
    for (const w of g.widgets) if (w.name === name) return w;
    for (const sub of g.groups) { const f = findWidget(sub, name); if (f) return f; }
    return null;
  }

  $("preset-load").onchange = async (e) => {
    const f = e.target.files[0]; if (!f || !state.node) return;
    const r = await post("/api/preset?node=" + encodeURIComponent(state.node), await f.text(), true);
    $("preset-msg").className = "msg " + (r.ok ? "accepted" : "rejected");
    $("preset-msg").textContent = r.ok ? "loaded " + f.name : "refused: " + r.reason;
    e.target.value = "";
  };

  // ---- arm / e-stop -----------------------------------------------------------------------------
  async function estop(on) {
    if (on) state.estopPressedAt = Date.now();
    const r = await post("/api/estop", {on: on});
    if (!r.ok) alert("e-stop request failed: " + r.reason);
  }
  $("btn-estop").onclick = () => estop(true);
  $("btn-estop-clear").onclick = () => estop(false);
  $("btn-arm").onclick = async () => {
    if (!confirm("Arm the vehicle (drive_on true)? It will start driving.")) return;
    const r = await post("/api/arm", {on: true});
    if (!r.ok) alert("arm refused: " + r.reason);
  };
  $("btn-disarm").onclick = () => post("/api/arm", {on: false});
  document.addEventListener("keydown", (e) => {
    const typing = e.target && (e.target.type === "text" || e.target.type === "number");
    if (e.key === "Escape" || (e.key === " " && !typing)) { e.preventDefault(); estop(true); }
  }, true);

  function chip(id, text, cls) { const el = $(id); el.textContent = text; el.className = "chip" + (cls ? " " + cls : ""); }
  function showStatus() {
    const st = state.status;
    if (!st || st.armed === undefined) return;
    chip("st-armed", st.armed ? "ARMED" : "disarmed", st.armed ? "good" : "warn");
    chip("st-reason", st.reason === "OK" ? "driving" : (st.reason || "-").toLowerCase(),
         st.reason === "OK" ? "good" : (st.reason === "DRIVE_OFF" ? "warn" : "bad"));
    chip("st-stale", st.reason === "STALE" ? "STALE input" : "input fresh", st.reason === "STALE" ? "bad" : "good");
    chip("st-estop", st.estop_latched ? "E-STOP latched" : "no e-stop", st.estop_latched ? "bad" : "good");
    $("st-detail").textContent = (st.detail || "") + (st.input_fault ? " [" + st.input_fault + "]" : "") +
      " enable " + st.enable_state + ", speed " + Number(st.speed_mps).toFixed(2) + " m/s" +
      (st.good_share != null ? ", good " + (100 * st.good_share).toFixed(0) + " %" : "") +
      (st.blind_s != null ? ", blind " + st.blind_s.toFixed(2) + " s" : "");
  }

  // ---- live views ---------------------------------------------------------------------------------
  function setImages(list) {
    state.images = list;
    document.querySelectorAll(".view").forEach((v, i) => {
      const sel = v.querySelector(".view-topic");
      const cur = watching[i];
      sel.innerHTML = "<option value=''>(off)</option>";
      list.forEach((t) => { const o = document.createElement("option"); o.value = t; o.textContent = t; sel.appendChild(o); });
      sel.value = cur || "";
      sel.onchange = () => { if (watching[i]) watch(i, watching[i], false); if (sel.value) watch(i, sel.value, true); };
    });
  }
  function watch(i, topic, on) {
    watching[i] = on ? topic : null;
    const other = watching[1 - i];
    if (on || other !== topic) send({type: "watch", topic: topic, on: on});
    document.querySelectorAll(".view")[i].querySelector(".view-info").textContent = on ? "waiting for " + topic : "off";
  }
  window.dashboardWatch = (i, topic) => { const sel = document.querySelectorAll(".view-topic")[i]; sel.value = topic; sel.onchange(); };
  const urls = [null, null];
  function onFrame(buf) {
    const n = new DataView(buf).getUint32(0);
    const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
    const blob = new Blob([new Uint8Array(buf, 4 + n)], {type: "image/jpeg"});
    const views = document.querySelectorAll(".view");
    let shown = false;
    watching.forEach((t, i) => {
      if (t !== head.topic) return;
      const img = views[i].querySelector(".view-img");
      const url = URL.createObjectURL(blob);
      img.onload = () => { if (urls[i]) URL.revokeObjectURL(urls[i]); urls[i] = url; };
      img.src = url;
      state.frames[i] += 1;
      views[i].querySelector(".view-info").textContent = head.topic + "  " + head.width + "x" + head.height +
        "  frame " + head.seq + "  (" + state.frames[i] + " shown)";
      shown = true;
    });
    send({type: "ack", topic: head.topic});  // one frame in flight: the server waits for this
    return shown;
  }

  // ---- plots ----------------------------------------------------------------------------------------
  const PLOTS = [
    {title: "lane offset (-1..1)", keys: ["lane_offset"], colors: ["#1565c0"]},
    {title: "steering command (rad; twist: rad/s)", keys: ["steering_cmd"], colors: ["#6a1b9a"]},
    {title: "speed (m/s): command, measured", keys: ["speed_cmd", "speed_meas"], colors: ["#2e7d32", "#ef6c00"]},
    {title: "detector time (ms)", keys: ["detector_ms"], colors: ["#c62828"]},
  ];
  const WINDOW = 30.0;
  function onTick(m) {
    state.now = m.now;
    Object.keys(m.points).forEach((k) => {
      const arr = state.series[k] || (state.series[k] = []);
      m.points[k].forEach((p) => arr.push(p));
      while (arr.length && arr[0][0] < m.now - WINDOW) arr.shift();
    });
    const r = m.rates || {};
    $("st-rates").textContent = Object.keys(r).sort().map((t) => t + " " + r[t].toFixed(1) + " Hz").join(", ");
    chip("st-dbw", m.dbw_enabled == null ? "DBW ?" : (m.dbw_enabled ? "DBW enabled" : "DBW disabled"),
         m.dbw_enabled ? "good" : "warn");
    $("cpu").textContent = "CPU (% of one core): " + Object.keys(m.cpu || {}).sort()
      .map((n) => n + " " + (m.cpu[n] == null ? "-" : m.cpu[n].toFixed(1))).join(", ");
    draw();
  }
  function draw() {
    const c = $("plot"), ctx = c.getContext("2d");
    const W = c.width, H = c.height, ph = H / PLOTS.length, left = 48, right = 8;
    ctx.clearRect(0, 0, W, H);
    ctx.font = "11px sans-serif";
    PLOTS.forEach((p, i) => {
      const top = i * ph + 14, h = ph - 24;
      let lo = Infinity, hi = -Infinity;
      p.keys.forEach((k) => (state.series[k] || []).forEach((q) => { lo = Math.min(lo, q[1]); hi = Math.max(hi, q[1]); }));
      if (!isFinite(lo)) { lo = -1; hi = 1; }
      if (hi - lo < 1e-6) { lo -= 0.5; hi += 0.5; }
      const pad = 0.05 * (hi - lo); lo -= pad; hi += pad;
      ctx.fillStyle = "#333"; ctx.fillText(p.title, left, top - 3);
      ctx.strokeStyle = "#ccc"; ctx.strokeRect(left, top, W - left - right, h);
      const fmt = (v) => (Math.abs(v) >= 100 ? v.toFixed(0) : Math.abs(v) >= 1 ? v.toFixed(2) : v.toFixed(3));
      ctx.fillText(fmt(hi), 2, top + 9); ctx.fillText(fmt(lo), 2, top + h);
      if (lo < 0 && hi > 0) { const y0 = top + h * hi / (hi - lo); ctx.strokeStyle = "#eee"; ctx.beginPath(); ctx.moveTo(left, y0); ctx.lineTo(W - right, y0); ctx.stroke(); }
      p.keys.forEach((k, j) => {
        const pts = state.series[k] || [];
        ctx.strokeStyle = p.colors[j]; ctx.beginPath();
        pts.forEach((q, n) => {
          const x = left + (W - left - right) * (1 - (state.now - q[0]) / WINDOW);
          const y = top + h * (hi - q[1]) / (hi - lo);
          if (n) ctx.lineTo(x, y); else ctx.moveTo(x, y);
        });
        ctx.stroke();
      });
    });
    ctx.fillStyle = "#666"; ctx.fillText("last 30 s", W - 60, H - 2);
  }

  connect();
})();
