// The evoctl console page: instruments from the WebSocket's frames, commands over the REST API.
// Charts are uPlot; each gets its whole (windowed) data once per animation frame when new
// data arrived (setData, as uPlot's streaming demos do). window.__console exposes counters
// for tests and measurements: frames drawn, frames received, sample-to-draw latencies.
"use strict";

(function () {
  const TOKEN = window.EVOCTL_TOKEN;
  const WINDOW_S = 30;
  const C = (window.__console = {
    frames: 0, received: 0, samples: 0, latencies: [], fps: 0, dropped: 0,
    events: [], status: null, lastReply: null, connected: false,
  });

  const COLORS = { a: "#1f77b4", b: "#d62728", c: "#2ca02c", d: "#9467bd", ref: "#555" };
  let fast = { t: [], pitch: [], yaw: [], pitch_ref: [], yaw_ref: [], v_pitch: [], v_yaw: [], e_pitch: [], e_yaw: [] };
  let models = [];
  let replacements = [];
  let ga = null;
  let lastWall = null;
  let dirty = false;
  let lastSlowKey = "";
  let lastGa = null;
  let liveRun = true;
  let viewOnly = false;
  let limits = {};

  function marks(u) {
    // every model replacement as a vertical line
    const ctx = u.ctx;
    const [x0, x1] = [u.scales.x.min, u.scales.x.max];
    ctx.save();
    ctx.strokeStyle = "rgba(230,120,0,0.8)";
    ctx.setLineDash([4, 3]);
    ctx.lineWidth = 1.5;
    for (const t of replacements) {
      if (t < x0 || t > x1) continue;
      const x = Math.round(u.valToPos(t, "x", true));
      ctx.beginPath();
      ctx.moveTo(x, u.bbox.top);
      ctx.lineTo(x, u.bbox.top + u.bbox.height);
      ctx.stroke();
    }
    ctx.restore();
  }

  function chart(id, title, ylabel, series, opts = {}) {
    const el = document.getElementById(id);
    const o = {
      title, width: 560, height: 200,
      scales: { x: { time: false }, ...(opts.scales || {}) },
      axes: [{ label: opts.xlabel || "t (s)", ...(opts.xincrs ? { incrs: opts.xincrs } : {}) }, { label: ylabel }, ...(opts.axes || [])],
      series: [{ label: opts.xlabel || "t (s)" }, ...series],
      legend: { live: false },
      cursor: { drag: { x: false, y: false } },
      hooks: opts.marks ? { draw: [marks] } : {},
    };
    const data = [[], ...series.map(() => [])];
    return new uPlot(o, data, el);
  }

  let charts = {};
  function makeCharts() {
    const s = (label, stroke, extra = {}) => ({ label, stroke, width: 1.5, ...extra });
    charts.pitch = chart("c-pitch", "Pitch", "pitch (deg)", [s("pitch", COLORS.a), s("pitch ref", COLORS.ref, { dash: [5, 4] })]);
    charts.yaw = chart("c-yaw", "Yaw", "yaw (deg)", [s("yaw", COLORS.a), s("yaw ref", COLORS.ref, { dash: [5, 4] })]);
    charts.volts = chart("c-volts", "Motor voltages", "voltage (V)", [s("V_p", COLORS.a), s("V_y", COLORS.b)]);
    charts.error = chart("c-error", "Tracking error", "error (deg)", [s("pitch", COLORS.a), s("yaw", COLORS.b)]);
    const step = { paths: uPlot.paths.stepped({ align: 1 }) };
    charts.k = chart("c-k", "Model gains (replacements dashed)", "k (rad/(V s²))",
      [s("k11", COLORS.a, step), s("k12", COLORS.b, step), s("k21", COLORS.c, step), s("k22", COLORS.d, step)], { marks: true });
    charts.a = chart("c-a", "Model damping rates", "a (1/s)", [s("a_p", COLORS.a, step), s("a_y", COLORS.b, step)], { marks: true });
    charts.ga = chart("c-ga", "Last instance: best and mean per generation", "ident. criterion (nat)",
      [s("ident best", COLORS.a), s("ident mean", COLORS.a, { dash: [4, 3] }),
       s("tune best", COLORS.b, { scale: "itae" }), s("tune mean", COLORS.b, { scale: "itae", dash: [4, 3] })],
      { xlabel: "generation (#)", xincrs: [1, 2, 5, 10, 20, 50], scales: { itae: {} }, axes: [{ scale: "itae", side: 1, label: "tuning ITAE (rad s²)", grid: { show: false } }] });
    C.axes = Object.values(charts).flatMap((u) => u.axes.map((a) => a.label));
  }

  function append(smp) {
    if (!smp) return;
    for (const k of Object.keys(fast)) {
      const src = smp[k];
      const dst = fast[k];
      for (let i = 0; i < src.length; i++) dst.push(src[i]);
    }
    C.samples += smp.t.length;
    lastWall = smp.wall;
    const tmax = fast.t[fast.t.length - 1];
    let cut = 0;
    while (cut < fast.t.length && fast.t[cut] < tmax - WINDOW_S) cut++;
    if (liveRun && cut > 0) for (const k of Object.keys(fast)) fast[k] = fast[k].slice(cut);
    dirty = true;
  }

  function fmt(x, d = 3) { return x === null || x === undefined ? "–" : Number(x).toPrecision(d); }

  function applyState(state) {
    if (!state) return;
    const st = state.status || {};
    C.status = st;
    if (state.models) models = state.models;
    ga = state.ga || ga;
    const badge = (id, text, cls) => { const e = document.getElementById(id); e.textContent = text; e.className = "badge " + (cls || ""); };
    if (st.estop) badge("ctrl", "EMERGENCY STOP (0 V)", "bad");
    else if (st.fallback) badge("ctrl", "fallback LQR+I", "warn");
    else if (st.gains) badge("ctrl", "PID", "ok");
    if (st.evolving !== undefined) badge("ga", st.evolving ? "GA evolving" : "GA halted", st.evolving ? "ok" : "");
    if (state.ended) badge("mode", liveRun ? "run ended" : "recorded run", "");
    const lp = st.loop || {};
    const us = (x) => (x === null || x === undefined ? "–" : (x * 1e6).toFixed(0) + " µs");
    document.getElementById("timing").innerHTML =
      `<tr><td>period p50</td><td>${lp.period_p50 ? (lp.period_p50 * 1e3).toFixed(3) + " ms" : "–"}</td></tr>` +
      `<tr><td>jitter p50 / p99 / max</td><td>${us(lp.jitter_p50)} / ${us(lp.jitter_p99)} / ${us(lp.jitter_max)}</td></tr>` +
      `<tr><td>overruns</td><td>${lp.overruns ?? "–"} in ${lp.steps ?? "–"} steps</td></tr>` +
      `<tr><td>excitation</td><td>${st.excitation ? (st.excitation.on ? "on" : "off") + " × " + st.excitation.scale : "–"}</td></tr>` +
      `<tr><td>GA budget</td><td id="budget">${budgetText(st.budget)}</td></tr>` +
      `<tr><td>page</td><td>${C.fps.toFixed(0)} fps, latency p95 ${p95().toFixed(0)} ms, ${C.dropped} frames dropped</td></tr>`;
    document.getElementById("budget-now").textContent = st.budget ? "now " + budgetText(st.budget) : "";
    const g = st.gains;
    document.getElementById("gv").textContent = st.gains_version !== undefined && st.gains_version !== null ? "v" + st.gains_version : "";
    if (g) {
      const row = (ax) => `<tr><td>${ax}</td><td>kp ${fmt(g[ax].kp)}</td><td>ki ${fmt(g[ax].ki)}</td><td>kd ${fmt(g[ax].kd)}</td></tr>`;
      document.getElementById("gains").innerHTML = "<tr><th></th><th>V/rad</th><th>V/(rad s)</th><th>V s/rad</th></tr>" + row("pitch") + row("yaw");
    }
    if (st.t !== undefined) document.getElementById("clock").textContent = `t = ${Number(st.t).toFixed(1)} s`;
    dirty = true;
  }

  function budgetText(b) {
    // generations per instance of the identification and tuning loops, and the factor
    if (!b) return "–";
    const x = b.scale === null || b.scale === undefined ? "" : ` (× ${b.scale} of the run's)`;
    return `ident ${b.ident_generations} / tune ${b.tune_generations} generations${x}`;
  }

  function addEvents(evs, initial = false) {
    if (!evs) return;
    const ol = document.getElementById("events");
    for (const e of evs) {
      C.events.push(e);
      if (e.kind === "model_replaced" && !initial) replacements.push(e.t);
      // an instance that changed nothing shows in the GA chart, not in the log
      if (e.kind === "instance" && e.reason.endsWith(": no change")) { C.quiet = (C.quiet || 0) + 1; continue; }
      const li = document.createElement("li");
      li.className = "ev-" + e.kind + (e.source === "operator" ? " ev-operator" : "");
      li.textContent = `${Number(e.t).toFixed(2)} s  ${e.kind}${e.source ? " (" + e.source + ")" : ""}: ${e.reason}`;
      ol.insertBefore(li, ol.firstChild);
    }
    while (ol.childNodes.length > 300) ol.removeChild(ol.lastChild);
    if (C.quiet) document.getElementById("nquiet").textContent = `(and ${C.quiet} instances without change)`;
  }

  function p95() {
    const a = C.latencies.slice(-300).sort((x, y) => x - y);
    return a.length ? a[Math.floor(0.95 * (a.length - 1))] : NaN;
  }

  function draw() {
    const t = fast.t;
    charts.pitch.setData([t, fast.pitch, fast.pitch_ref]);
    charts.yaw.setData([t, fast.yaw, fast.yaw_ref]);
    charts.volts.setData([t, fast.v_pitch, fast.v_yaw]);
    charts.error.setData([t, fast.e_pitch, fast.e_yaw]);
    const slowKey = models.length + ":" + replacements.length + ":" + (ga ? ga.index : "") + ":" + (t.length ? Math.floor(t[t.length - 1]) : 0);
    if (models.length && slowKey !== lastSlowKey) {
      // the model and GA charts change a few times a second at most: redraw them only then
      lastSlowKey = slowKey;
      const tm = models.map((m) => m.t);
      const tend = Math.max(tm[tm.length - 1], t.length ? t[t.length - 1] : 0);
      const last = models[models.length - 1].model;
      const col = (k) => [...models.map((m) => m.model[k]), last[k]];
      const xs = [...tm, tend];
      charts.k.setData([xs, col("k11"), col("k12"), col("k21"), col("k22")]);
      charts.a.setData([xs, col("a_p"), col("a_y")]);
    }
    if (ga && ga.ident && ga.index !== lastGa) {
      lastGa = ga.index;
      const n = Math.max(ga.ident.best.length, ga.tune ? ga.tune.best.length : 0);
      const gen = Array.from({ length: n }, (_, i) => i + 1);
      const pad = (a) => (a ? [...a, ...Array(n - a.length).fill(null)] : Array(n).fill(null));
      charts.ga.setData([gen, pad(ga.ident.best), pad(ga.ident.mean), pad(ga.tune && ga.tune.best), pad(ga.tune && ga.tune.mean)]);
    }
    C.frames++;
    if (lastWall !== null && liveRun) {
      C.latencies.push(Date.now() - lastWall * 1000);
      if (C.latencies.length > 2000) C.latencies.splice(0, 1000);
      lastWall = null;
    }
  }

  let fpsCount = 0;
  let fpsT0 = performance.now();
  function tick() {
    if (dirty) { dirty = false; draw(); fpsCount++; }
    const now = performance.now();
    if (now - fpsT0 >= 1000) { C.fps = (fpsCount * 1000) / (now - fpsT0); fpsCount = 0; fpsT0 = now; }
    requestAnimationFrame(tick);
  }

  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const ws = new WebSocket(`${proto}//${location.host}/ws?token=${encodeURIComponent(TOKEN)}`);
    ws.onopen = () => { C.connected = true; setConn("connected", "ok"); };
    ws.onclose = () => { C.connected = false; setConn("disconnected", "bad"); };
    ws.onmessage = (msg) => {
      const m = JSON.parse(msg.data);
      C.received++;
      if (m.dropped) C.dropped = m.dropped;
      if (m.op === "init") {
        liveRun = m.live; viewOnly = m.view_only; limits = m.limits || {};
        for (const k of Object.keys(fast)) fast[k] = [];
        document.getElementById("mode").textContent = m.live ? "live run" : "recorded run";
        if (viewOnly) document.getElementById("controls").classList.add("hidden");
        replacements = (m.replacements || []).slice();
        append(m.samples);
        addEvents(m.events, true);
        applyState(m.state);
      } else if (m.op === "frame") {
        append(m.samples);
        addEvents(m.events);
        applyState(m.state);
      }
    };
  }
  function setConn(text, cls) { const e = document.getElementById("conn"); e.textContent = text; e.className = "badge " + cls; }

  async function post(path, body) {
    const out = document.getElementById("reply");
    out.textContent = "…";
    try {
      const r = await fetch(path, {
        method: "POST",
        headers: { "content-type": "application/json", authorization: "Bearer " + TOKEN },
        body: JSON.stringify(body),
      });
      const j = await r.json();
      C.lastReply = { status: r.status, body: j };
      if (r.ok && j.ok) { out.textContent = "applied at t = " + Number(j.t).toFixed(2) + " s"; out.className = "reply ok"; }
      else { out.textContent = "refused: " + (j.reason || JSON.stringify(j.detail)); out.className = "reply bad"; }
    } catch (e) {
      out.textContent = "error: " + e; out.className = "reply bad";
    }
  }

  function wire() {
    document.getElementById("b-setpoint").onclick = () => {
      const p = document.getElementById("sp-pitch").value;
      const y = document.getElementById("sp-yaw").value;
      const body = {};
      if (p !== "") body.pitch_deg = Number(p);
      if (y !== "") body.yaw_deg = Number(y);
      post("api/setpoint", body);
    };
    document.getElementById("b-exc").onclick = () => {
      post("api/excitation", { on: document.getElementById("exc-on").checked, scale: Number(document.getElementById("exc-scale").value) });
    };
    document.getElementById("b-budget").onclick = () => {
      post("api/budget", { scale: Number(document.getElementById("budget-scale").value) });
    };
    for (const b of document.querySelectorAll("button[data-action]")) b.onclick = () => post("api/command", { action: b.dataset.action });
  }

  document.addEventListener("DOMContentLoaded", () => {
    makeCharts();
    wire();
    connect();
    requestAnimationFrame(tick);
  });
})();
