// gearbox-diag dashboard: plain JavaScript over the service's own API, charts drawn as SVG.
// The admin token lives in `token` below and nowhere else (no URL, cookie or storage).
"use strict";

let token = "";
let jobTimer = null;
const $ = (id) => document.getElementById(id);
const PALETTE = ["#1a7f37", "#0969da", "#bf8700", "#cf222e", "#8250df", "#1b7c83", "#953800"];
const SVG = "http://www.w3.org/2000/svg";

// ---- API ---------------------------------------------------------------------------------------

/** Calls the API; throws an Error whose message is the problem+json title and detail. */
async function api(method, path, { body, admin = false, form = null } = {}) {
  const headers = {};
  if (admin) {
    if (!token) throw new Error("Admin: type the admin token first.");
    headers["Authorization"] = "Bearer " + token;
  }
  let payload;
  if (form) payload = form;
  else if (body !== undefined) {
    headers["Content-Type"] = "application/json";
    payload = typeof body === "string" ? body : JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, { method, headers, body: payload });
  } catch (e) {
    throw new Error("The server cannot be reached: " + e.message);
  }
  const text = await response.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = text; }
  if (!response.ok) {
    const title = data && data.title ? data.title : response.status + " " + response.statusText;
    const detail = data && data.detail ? data.detail : "";
    throw new Error(`${title} (${response.status})${detail ? ": " + detail : ""}`);
  }
  return data;
}

function showProblem(error) {
  const box = $("problem");
  box.textContent = error.message || String(error);
  box.hidden = false;
}

function clearProblem() { $("problem").hidden = true; }

/** Runs `work` with `button` disabled; errors go to the alert box. */
async function guarded(button, work) {
  clearProblem();
  if (button) button.disabled = true;
  try { await work(); } catch (e) { showProblem(e); } finally { if (button) button.disabled = false; }
}

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") node.className = v; else node.setAttribute(k, v);
  }
  for (const c of children) node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return node;
}

const modelQuery = (name) => (name && name !== "default" ? "?model=" + encodeURIComponent(name) : "");
const pct = (x) => (100 * x).toFixed(1) + " %";

// ---- Status ------------------------------------------------------------------------------------

async function refreshStatus() {
  try {
    const ready = await api("GET", "/ready");
    $("status").textContent = `ready: serving ${ready.model.name} ${ready.model.version}`;
  } catch (e) {
    $("status").textContent = "not ready: " + e.message;
  }
}

// ---- Records -----------------------------------------------------------------------------------

/** A CSV (header of channel names, rows of numbers) as a /diagnose body for `contract`. */
function csvToRequest(text, contract, rate, speed) {
  const lines = text.split(/\r?\n/).filter((l) => l.trim() !== "");
  if (lines.length < 2) throw new Error("The CSV needs a header row and at least one row of samples.");
  const names = lines[0].split(",").map((s) => s.trim());
  const columns = names.map(() => []);
  for (let i = 1; i < lines.length; i++) {
    const cells = lines[i].split(",");
    if (cells.length !== names.length) throw new Error(`CSV line ${i + 1}: ${cells.length} cells, the header has ${names.length}.`);
    cells.forEach((c, k) => {
      const v = Number(c);
      if (!Number.isFinite(v)) throw new Error(`CSV line ${i + 1}, column ${names[k]}: "${c}" is not a number.`);
      columns[k].push(v);
    });
  }
  const known = new Map((contract.channels || []).map((c) => [c.name, c]));
  const fallback = (contract.channels || [])[0] || { quantity: "acceleration", unit: "m/s^2" };
  const channels = names.map((name, k) => {
    const c = known.get(name) || fallback;
    return { name, quantity: c.quantity, unit: c.unit, samples: columns[k] };
  });
  const body = { channels };
  const fs = rate || contract.sample_rate_hz;
  if (fs) body.sample_rate_hz = fs;
  if (speed) body.shaft_speed_hz = speed;
  return body;
}

async function diagnoseFile(event) {
  event.preventDefault();
  await guarded($("file-go"), async () => {
    const file = $("file").files[0];
    if (!file) throw new Error("Choose a CSV or JSON file first.");
    const model = $("file-model").value.trim() || "default";
    const info = await api("GET", "/model" + modelQuery(model));
    const text = await file.text();
    const rate = Number($("file-rate").value) || null;
    const speed = Number($("file-speed").value) || null;
    let body;
    if (file.name.toLowerCase().endsWith(".json")) {
      try { body = JSON.parse(text); } catch (e) { throw new Error(`${file.name} is not JSON: ${e.message}`); }
      if (rate) body.sample_rate_hz = rate;
      if (speed) body.shaft_speed_hz = speed;
    } else {
      body = csvToRequest(text, info.input_contract, rate, speed);
    }
    await diagnose(body, model, info, file.name);
  });
}

async function simulateAndDiagnose(event) {
  event.preventDefault();
  await guarded($("sim-go"), async () => {
    const model = $("sim-model").value.trim() || "default";
    const number = (id) => ($(id).value === "" ? null : Number($(id).value));
    const request = {
      crack_depth_mm: number("sim-depth"),
      speed_hz: number("sim-speed"),
      load_nm: number("sim-load"),
      snr_db: number("sim-snr"),
      duration_s: number("sim-duration"),
      seed: number("sim-seed"),
      model,
    };
    for (const k of Object.keys(request)) if (request[k] === null) delete request[k];
    const info = await api("GET", "/model" + modelQuery(model));
    const body = await api("POST", "/simulate", { body: request });
    await diagnose(body, model, info, `simulated ${request.crack_depth_mm ?? 0} mm at ${request.speed_hz ?? 30} Hz`);
  });
}

async function diagnose(body, model, info, what) {
  const response = await api("POST", "/diagnose" + modelQuery(model), { body });
  renderDiagnosis(response, body, info, what);
}

// ---- The diagnosis -----------------------------------------------------------------------------

function renderDiagnosis(r, body, info, what) {
  $("result").hidden = false;
  const verdict = $("verdict");
  verdict.className = r.verdict;
  verdict.replaceChildren(
    el("strong", {}, { cracked: "Cracked", anomalous: "Anomalous" }[r.verdict] || "Healthy"),
    r.anomaly
      ? ` — score ${r.anomaly.score.toFixed(2)} against the threshold ${r.anomaly.threshold.toFixed(2)} (healthy-only model: it has never seen a crack)`
      : ` — class ${r.class}` + (r.verdict === "cracked" && classHasDepth(info, r.class) ? `, depth ${r.crack_depth_mm.toFixed(2)} mm` : ""),
    el("span", { class: "detail" },
      `${what}; model ${r.model.name} ${r.model.version}; ${r.windows.length} windows; ` +
      (r.shaft_speed ? `shaft speed ${r.shaft_speed.hz.toFixed(3)} Hz (${r.shaft_speed.source})` : "no shaft speed")),
  );
  const probs = el("table", {}, el("tr", {}, el("th", { class: "label" }, "class"), el("th", {}, "probability")));
  Object.entries(r.probabilities).sort((a, b) => b[1] - a[1]).forEach(([k, v]) =>
    probs.append(el("tr", {}, el("td", { class: "label" }, k), el("td", {}, pct(v)))));
  verdict.append(probs);
  const warnings = $("warnings");
  warnings.replaceChildren(...(r.warnings || []).map((w) => el("div", { class: "warning", role: "note" }, "Warning: " + w)));
  drawWindows(r);
  const channel = body.channels && body.channels[0];
  const fs = body.sample_rate_hz || info.input_contract.sample_rate_hz;
  const shaft = r.shaft_speed ? r.shaft_speed.hz : null;
  const gearbox = info.metadata && info.metadata.gearbox;
  const teeth = gearbox ? (gearbox.mesh_order || (gearbox.pair && gearbox.pair.pinion_teeth)) : null;
  if (channel && fs) {
    drawSpectrum(channel, fs, shaft, teeth);
    drawSynchronousAverage(channel, fs, shaft, teeth);
  } else {
    $("chart-spectrum").textContent = "No sample rate: the spectrum needs one.";
    $("chart-tsa").textContent = "";
  }
}

/** False for a class of unknown extent (a measured broken tooth): its depth means nothing. */
function classHasDepth(info, name) {
  const c = ((info.metadata && info.metadata.classes) || []).find((k) => k.name === name);
  return !c || (c.crack_depth_mm !== null && c.crack_depth_mm !== undefined);
}

function drawWindows(r) {
  const xs = r.windows.map((w, i) => (w.start_s ?? i));
  const xlabel = r.windows[0] && r.windows[0].start_s != null ? "window start, s" : "window";
  if (r.anomaly) {
    const series = [
      { name: "anomaly score", color: PALETTE[0], xs, ys: r.windows.map((w) => w.anomaly.score) },
      { name: "threshold", color: PALETTE[1], xs, ys: r.windows.map(() => r.anomaly.threshold) },
    ];
    plot($("chart-windows"), series, { xlabel, ylabel: "anomaly score", ymin: 0, points: true });
    return;
  }
  const classes = Object.keys(r.probabilities);
  const series = classes.map((c, k) => ({ name: c, color: PALETTE[k % PALETTE.length], xs, ys: r.windows.map((w) => w.probabilities[c] ?? 0) }));
  plot($("chart-windows"), series, { xlabel: r.windows[0] && r.windows[0].start_s != null ? "window start, s" : "window", ylabel: "probability", ymin: 0, ymax: 1, points: true });
}

/** In-place radix-2 FFT of (re, im), length a power of two. */
function fft(re, im) {
  const n = re.length;
  for (let i = 1, j = 0; i < n; i++) {
    let bit = n >> 1;
    for (; j & bit; bit >>= 1) j ^= bit;
    j ^= bit;
    if (i < j) { [re[i], re[j]] = [re[j], re[i]]; [im[i], im[j]] = [im[j], im[i]]; }
  }
  for (let len = 2; len <= n; len <<= 1) {
    const ang = (-2 * Math.PI) / len;
    for (let i = 0; i < n; i += len) {
      for (let k = 0; k < len / 2; k++) {
        const wr = Math.cos(ang * k), wi = Math.sin(ang * k);
        const ar = re[i + k + len / 2], ai = im[i + k + len / 2];
        const tr = ar * wr - ai * wi, ti = ar * wi + ai * wr;
        re[i + k + len / 2] = re[i + k] - tr; im[i + k + len / 2] = im[i + k] - ti;
        re[i + k] += tr; im[i + k] += ti;
      }
    }
  }
}

// A channel's samples as numbers: a JSON array as it is, or the base64 form the API also takes
// (little-endian doubles, 8 bytes each), decoded for the plots.
function sampleValues(channel) {
  if (typeof channel.samples !== "string") return channel.samples;
  const bytes = Uint8Array.from(atob(channel.samples), (c) => c.charCodeAt(0));
  const view = new DataView(bytes.buffer);
  const values = new Float64Array(Math.floor(bytes.length / 8));
  for (let i = 0; i < values.length; i++) values[i] = view.getFloat64(8 * i, true);
  return Array.from(values);
}

function drawSpectrum(channel, fs, shaft, teeth) {
  const x = sampleValues(channel);
  let n = 1;
  while (n * 2 <= Math.min(x.length, 65536)) n *= 2;
  const mean = x.slice(0, n).reduce((a, b) => a + b, 0) / n;
  const re = new Float64Array(n), im = new Float64Array(n);
  for (let i = 0; i < n; i++) re[i] = (x[i] - mean) * (0.5 - 0.5 * Math.cos((2 * Math.PI * i) / (n - 1)));
  fft(re, im);
  const half = n / 2, df = fs / n;
  // At most ~800 points drawn: the maximum of each bin group keeps the lines.
  const step = Math.max(1, Math.floor(half / 800));
  const xs = [], ys = [];
  for (let i = 1; i < half; i += step) {
    let m = 0;
    for (let k = i; k < Math.min(i + step, half); k++) m = Math.max(m, Math.hypot(re[k], im[k]));
    xs.push(i * df); ys.push(20 * Math.log10(m + 1e-30));
  }
  const markers = [];
  if (shaft && teeth) {
    const mesh = shaft * teeth;
    for (let h = 1; h * mesh < fs / 2 && h <= 6; h++) {
      markers.push({ x: h * mesh, label: `${h}x mesh`, color: "#cf222e" });
      markers.push({ x: h * mesh - shaft, color: "#bf8700" }, { x: h * mesh + shaft, color: "#bf8700" });
    }
  }
  $("spectrum-caption").textContent = `Spectrum of ${channel.name}` + (markers.length ? ` (mesh orders red, ±1 shaft-order sidebands amber; mesh ${(shaft * teeth).toFixed(1)} Hz)` : "");
  plot($("chart-spectrum"), [{ name: channel.name, color: "#0969da", xs, ys }], { xlabel: "frequency, Hz", ylabel: "dB", markers });
}

function drawSynchronousAverage(channel, fs, shaft, teeth) {
  const cap = $("tsa-caption");
  if (!shaft) {
    cap.textContent = "Synchronous average: no shaft speed";
    $("chart-tsa").replaceChildren();
    return;
  }
  const x = sampleValues(channel), bins = 256;
  const perRev = fs / shaft;
  const revs = Math.floor((x.length - 1) / perRev);
  if (revs < 1) {
    cap.textContent = "Synchronous average: the record is shorter than a revolution";
    $("chart-tsa").replaceChildren();
    return;
  }
  const avg = new Float64Array(bins);
  for (let r = 0; r < revs; r++) {
    for (let b = 0; b < bins; b++) {
      const t = (r + b / bins) * perRev, i = Math.floor(t), f = t - i;
      avg[b] += ((1 - f) * x[i] + f * x[Math.min(i + 1, x.length - 1)]) / revs;
    }
  }
  const xs = Array.from({ length: bins }, (_, b) => (360 * b) / bins);
  const markers = teeth ? Array.from({ length: teeth }, (_, k) => ({ x: (360 * k) / teeth, color: "#d0d7de", label: k === 0 ? "tooth 1" : null })) : [];
  cap.textContent = `Synchronous average of ${channel.name} over ${revs} revolutions` + (teeth ? ` (grey: the ${teeth} teeth)` : "");
  plot($("chart-tsa"), [{ name: channel.name, color: "#8250df", xs, ys: Array.from(avg) }], { xlabel: "pinion angle, degrees", ylabel: channel.unit || "", markers });
}

// ---- Charts ------------------------------------------------------------------------------------

function svgNode(tag, attrs) {
  const n = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) n.setAttribute(k, v);
  return n;
}

/** A line chart of `series` ({name, color, xs, ys}) into `box`, with optional vertical markers. */
function plot(box, series, opts = {}) {
  const W = 520, H = 260, L = 52, R = 10, T = 10, B = 36;
  const allX = series.flatMap((s) => s.xs), allY = series.flatMap((s) => s.ys);
  const x0 = Math.min(...allX), x1 = Math.max(...allX, x0 + 1e-9);
  let y0 = opts.ymin ?? Math.min(...allY), y1 = opts.ymax ?? Math.max(...allY);
  if (y1 <= y0) y1 = y0 + 1;
  const sx = (x) => L + ((x - x0) / (x1 - x0)) * (W - L - R);
  const sy = (y) => T + (1 - (y - y0) / (y1 - y0)) * (H - T - B);
  const svg = svgNode("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": (opts.ylabel || "") + " against " + (opts.xlabel || "") });
  svg.append(svgNode("rect", { x: L, y: T, width: W - L - R, height: H - T - B, fill: "none", stroke: "#d0d7de" }));
  for (let k = 0; k <= 4; k++) {
    const yv = y0 + ((y1 - y0) * k) / 4, xv = x0 + ((x1 - x0) * k) / 4;
    const ty = svgNode("text", { x: L - 4, y: sy(yv) + 3, "text-anchor": "end" }); ty.textContent = fmt(yv); svg.append(ty);
    const tx = svgNode("text", { x: sx(xv), y: H - B + 14, "text-anchor": "middle" }); tx.textContent = fmt(xv); svg.append(tx);
  }
  for (const m of opts.markers || []) {
    if (m.x < x0 || m.x > x1) continue;
    svg.append(svgNode("line", { x1: sx(m.x), x2: sx(m.x), y1: T, y2: H - B, stroke: m.color, "stroke-dasharray": "3 3" }));
    if (m.label) { const t = svgNode("text", { x: sx(m.x) + 2, y: T + 10 }); t.textContent = m.label; svg.append(t); }
  }
  for (const s of series) {
    const d = s.xs.map((x, i) => `${i ? "L" : "M"}${sx(x).toFixed(1)},${sy(Math.min(y1, Math.max(y0, s.ys[i]))).toFixed(1)}`).join("");
    svg.append(svgNode("path", { d, fill: "none", stroke: s.color, "stroke-width": 1.5 }));
    if (opts.points) s.xs.forEach((x, i) => svg.append(svgNode("circle", { cx: sx(x), cy: sy(s.ys[i]), r: 2, fill: s.color })));
  }
  const xl = svgNode("text", { x: (L + W - R) / 2, y: H - 4, "text-anchor": "middle" }); xl.textContent = opts.xlabel || ""; svg.append(xl);
  const yl = svgNode("text", { x: 12, y: (T + H - B) / 2, transform: `rotate(-90 12 ${(T + H - B) / 2})`, "text-anchor": "middle" }); yl.textContent = opts.ylabel || ""; svg.append(yl);
  const legend = el("div", { class: "legend" }, ...series.map((s) => el("span", {}, svgLegend(s.color), s.name)));
  box.replaceChildren(svg, legend);
}

function svgLegend(color) { const i = document.createElement("i"); i.style.background = color; return i; }

function fmt(v) {
  const a = Math.abs(v);
  if (a !== 0 && (a < 0.01 || a >= 1e5)) return v.toExponential(1);
  return a >= 100 ? v.toFixed(0) : a >= 10 ? v.toFixed(1) : v.toFixed(2);
}

// ---- Models ------------------------------------------------------------------------------------

async function showModel(event) {
  if (event) event.preventDefault();
  await guarded(null, async () => {
    const name = $("model-name").value.trim() || "default";
    const m = await api("GET", "/model" + modelQuery(name));
    const md = m.metadata, held = (md.metrics && md.metrics.held_out) || {};
    const box = $("model-info");
    const facts = el("table", {});
    const row = (k, v) => facts.append(el("tr", {}, el("th", { class: "label" }, k), el("td", { class: "label" }, v)));
    row("served as", m.model);
    row("name / version", `${m.name} / ${m.version} (${m.source})`);
    row("created", md.created);
    row("classes", md.classes.map((c) => c.name).join(", "));
    row("features", (md.selected_features || []).join(", "));
    row("input", (m.input_contract.channels || []).map((c) => `${c.name} (${c.quantity}, ${c.unit})`).join(", ") +
      (m.input_contract.sample_rate_hz ? ` at ${m.input_contract.sample_rate_hz} Hz` : ", any sample rate"));
    if (md.gearbox) row("gearbox", `${md.gearbox.name || ""} ${md.gearbox.pair ? md.gearbox.pair.pinion_teeth + "/" + md.gearbox.pair.gear_teeth + " teeth" : ""}`);
    if (held.runs !== undefined) row("held out", `${held.runs} runs, ${held.windows} windows: all classes ${pct(held.window_accuracy)} per window, ${pct(held.record_accuracy)} per record; healthy vs cracked ${pct(held.binary_window_accuracy)} / ${pct(held.binary_record_accuracy)}`);
    if (md.metrics && md.metrics.cv_accuracy !== undefined) row("cross-validated accuracy", pct(md.metrics.cv_accuracy));
    if (md.training && md.training.config) row("recipe", el("details", {}, el("summary", {}, "training configuration"), el("pre", {}, JSON.stringify(md.training.config, null, 2))));
    const parts = [el("h3", {}, `Model ${m.model}`), facts];
    if (held.confusion) parts.push(el("h3", {}, "Held-out confusion matrix (windows)"), confusionTable(held.confusion));
    const path = md.metrics && md.metrics.selection_path;
    if (path && path.length) {
      const chart = el("div", { class: "chart", id: "chart-selection" });
      parts.push(el("h3", {}, "Forward selection: cross-validated accuracy as features are added"), chart);
      box.replaceChildren(...parts);
      plot(chart, [{ name: "cv accuracy", color: "#0969da", xs: path.map((_, i) => i + 1), ys: path.map((p) => p[1]) }],
        { xlabel: "features (" + path.map((p) => p[0]).join(", ") + ")", ylabel: "accuracy", points: true });
    } else {
      box.replaceChildren(...parts);
    }
    if (token) {
      await showVersions(name);
      await showGateBySnr(m.version);
    } else {
      $("model-versions").replaceChildren(el("p", {}, "Type the admin token to list versions and activate one."));
    }
  });
}

/** Accuracy against SNR from the quality gate of the job that trained `version` (its fresh
 * runs, scored clean and at every SNR band of the recipe, beside the model it replaced). */
async function showGateBySnr(version) {
  const list = await api("GET", "/admin/jobs", { admin: true });
  const job = (list.jobs || []).find((j) => j.model_version === version && j.gate);
  const box = el("div", { id: "gate-snr" });
  $("model-versions").append(box);
  if (!job) {
    box.append(el("p", {}, "Accuracy against SNR: this version was not trained by a retrain job kept here, so no gate scores are recorded " +
      "(the shipped models' are in docs/evaluation.md, made by gearbox-diag evaluate)."));
    return;
  }
  const bands = job.gate.challenger.by_snr;
  const series = [{ name: `this version (${job.gate.runs} gate runs)`, color: "#0969da", xs: bands.map((_, i) => i), ys: bands.map((b) => b.accuracy) }];
  const champion = job.gate.champion;
  if (champion) series.push({ name: `the model it replaced (${champion.version})`, color: "#bf8700", xs: champion.by_snr.map((_, i) => i), ys: champion.by_snr.map((b) => b.accuracy) });
  const chart = el("div", { class: "chart", id: "chart-gate-snr" });
  box.append(el("h3", {}, "Accuracy against SNR (record accuracy on the quality gate's fresh runs)"), chart);
  plot(chart, series, { xlabel: "SNR band: " + bands.map((b, i) => `${i} = ${b.name}`).join(", "), ylabel: "accuracy", ymin: 0, ymax: 1, points: true });
}

function confusionTable(c) {
  const max = Math.max(1, ...c.counts.flat());
  const t = el("table", {}, el("tr", {}, el("th", { class: "label" }, "truth \\ predicted"), ...c.labels.map((l) => el("th", {}, l))));
  c.counts.forEach((row, i) => {
    t.append(el("tr", {}, el("th", { class: "label" }, c.labels[i]), ...row.map((v, j) => {
      const td = el("td", {}, v);
      const a = v / max;
      td.style.background = i === j ? `rgba(26,127,55,${0.15 + 0.6 * a})` : v ? `rgba(207,34,46,${0.15 + 0.6 * a})` : "";
      return td;
    })));
  });
  return t;
}

async function showVersions(name) {
  const list = await api("GET", "/admin/models", { admin: true });
  const entry = (list.models || []).find((m) => m.model === name);
  const box = $("model-versions");
  const names = el("table", {}, el("tr", {}, ...["model", "active version", "versions", ""].map((h) => el("th", { class: "label" }, h))));
  for (const m of list.models || []) {
    const show = el("button", { type: "button", class: "secondary" }, "Show");
    show.addEventListener("click", () => { $("model-name").value = m.model; showModel(); });
    const active = m.active ? (m.active.version || m.active) : (m.fallback ? (m.fallback.version || "fallback") : "—");
    names.append(el("tr", {}, el("td", { class: "label" }, m.model), el("td", { class: "label" }, typeof active === "string" ? active : JSON.stringify(active)),
      el("td", { class: "label" }, (m.versions || []).length), el("td", {}, show)));
  }
  const all = [el("h3", {}, "Every model"), names];
  if (!entry) { box.replaceChildren(...all, el("p", {}, `No registry for ${name}.`)); return; }
  const t = el("table", {}, el("tr", {}, el("th", { class: "label" }, "version"), el("th", {}, "held-out accuracy"), el("th", { class: "label" }, "modified"), el("th", {}, "")));
  for (const v of entry.versions || []) {
    const cell = el("td", {});
    if (v.active) cell.append("active");
    else if (!v.error) {
      const b = el("button", { type: "button", class: "secondary" }, "Activate");
      b.addEventListener("click", () => guarded(b, async () => {
        await api("POST", `/admin/models/${encodeURIComponent(v.version)}/activate` + modelQuery(name), { admin: true });
        await showModel(); await refreshStatus();
      }));
      cell.append(b);
    } else cell.append(v.error);
    t.append(el("tr", {}, el("td", { class: "label" }, v.version), el("td", {}, v.held_out_accuracy != null ? pct(v.held_out_accuracy) : "—"), el("td", { class: "label" }, v.modified || ""), cell));
  }
  box.replaceChildren(...all, el("h3", {}, `Versions of ${name}`), t);
}

// ---- Admin -------------------------------------------------------------------------------------

async function useToken(event) {
  event.preventDefault();
  token = $("token").value;
  await guarded($("token-go"), async () => {
    await showJobs();
    await showModel();
  });
}

async function startRetrain(event) {
  event.preventDefault();
  await guarded($("retrain-go"), async () => {
    let patch;
    try { patch = JSON.parse($("retrain-body").value || "{}"); } catch (e) { throw new Error("The recipe patch is not JSON: " + e.message); }
    if (typeof patch !== "object" || patch === null || Array.isArray(patch)) throw new Error("The recipe patch must be a JSON object.");
    const model = $("retrain-model").value.trim();
    if (model && model !== "default") patch.model = model;
    const job = await api("POST", "/admin/retrain", { body: patch, admin: true });
    watchJob(job.id);
  });
}

function watchJob(id) {
  clearInterval(jobTimer);
  const cancel = $("job-cancel");
  cancel.hidden = false;
  cancel.onclick = () => guarded(cancel, async () => { await api("DELETE", `/admin/jobs/${id}`, { admin: true }); });
  const tick = async () => {
    try {
      const j = await api("GET", `/admin/jobs/${id}`, { admin: true });
      renderJob(j);
      if (j.state !== "running") { clearInterval(jobTimer); cancel.hidden = true; showJobs().catch(showProblem); refreshStatus(); }
    } catch (e) { clearInterval(jobTimer); showProblem(e); }
  };
  tick();
  jobTimer = setInterval(tick, 1000);
}

function renderJob(j) {
  const bar = el("div", { class: "progress", role: "progressbar", "aria-valuemin": "0", "aria-valuemax": "100", "aria-valuenow": String(Math.round(100 * j.stage_progress)) });
  const fill = el("div", {}); fill.style.width = (100 * j.stage_progress).toFixed(0) + "%"; bar.append(fill);
  const text = `Job ${j.id.slice(0, 8)} for ${j.model}: ${j.state}` + (j.stage ? `, stage ${j.stage} ${pct(j.stage_progress)}` : "") +
    `, ${j.elapsed_s.toFixed(1)} s` + (j.cancel_requested && j.state === "running" ? " (cancel requested)" : "") +
    (j.model_version ? `; version ${j.model_version}` : "") + (j.activated ? ", activated" : "") + (j.error ? `; ${j.error}` : "");
  $("job").replaceChildren(el("p", { id: "job-state", "data-state": j.state }, text), bar);
}

async function showJobs() {
  const list = await api("GET", "/admin/jobs", { admin: true });
  const jobs = (list.jobs || []).slice(0, 10);
  const t = el("table", {}, el("tr", {}, ...["job", "model", "state", "submitted", "version", "error"].map((h) => el("th", { class: "label" }, h))));
  for (const j of jobs) t.append(el("tr", {}, ...[j.id.slice(0, 8), j.model, j.state, j.submitted_at, j.model_version || "", j.error || ""].map((v) => el("td", { class: "label" }, v))));
  $("jobs").replaceChildren(el("h3", {}, "Recent jobs"), t);
}

async function uploadDataset(event) {
  event.preventDefault();
  await guarded(event.submitter, async () => {
    const manifest = $("upload-manifest").files[0];
    const files = $("upload-files").files;
    if (!manifest || !files.length) throw new Error("Choose a manifest and the CSV files it lists.");
    const form = new FormData();
    form.append("manifest", manifest, manifest.name);
    for (const f of files) form.append("file", f, f.name);
    const d = await api("POST", "/admin/datasets", { form, admin: true });
    $("upload-result").textContent = `Dataset ${d.id}: ${d.files} files, ${d.rows} rows, labels ${JSON.stringify(d.labels)}.`;
  });
}

// ---- Start -------------------------------------------------------------------------------------

document.addEventListener("DOMContentLoaded", () => {
  $("file-form").addEventListener("submit", diagnoseFile);
  $("sim-form").addEventListener("submit", simulateAndDiagnose);
  $("model-form").addEventListener("submit", showModel);
  $("token-form").addEventListener("submit", useToken);
  $("retrain-form").addEventListener("submit", startRetrain);
  $("upload-form").addEventListener("submit", uploadDataset);
  refreshStatus();
  showModel();
});
