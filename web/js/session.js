// The live view of one session, fed by its websocket stream: the 3D gimbal, the torus and the
// flat chart (trail, reference, minimal geodesics to the reference, its cut locus, curvature),
// time plots, the controls, and the stream's health. Buffers are bounded: the trail keeps
// TRAIL points, each plot PLOT_ROWS rows, whatever the stream's length.

import { api, ApiError } from "./api.js";
import { h, $, replace } from "./dom.js";
import { fixed, num } from "./format.js";
import { FlatChart } from "./chart.js";
import { GimbalView } from "./gimbal3d.js";
import { TorusView } from "./torus3d.js";
import { TimePlot } from "./plots.js";
import { Stream } from "./stream.js";
import { SchemaForm } from "./schemaform.js";
import { inGeometryRange, wrapPi } from "./model.js";

const TRAIL = 2400;
const PLOT_ROWS = 4800;
/** Geometry requests: at most one in flight, spaced at least this far apart (ms). */
const GEODESIC_EVERY_MS = 150;
const CUT_LOCUS_EVERY_MS = 500;

const id = decodeURIComponent(location.pathname.split("/").filter(Boolean).pop());
const params = new URLSearchParams(location.search);
const hz = Math.min(1000, Math.max(1, Number(params.get("hz")) || 60));

const simTime = $("#sim-time");
const runState = $("#run-state");
const streamStatus = $("#stream-status");
const streamHealth = $("#stream-health");
const geodesicCount = $("#geodesic-count");
const cutInfo = $("#cut-info");

let session = null; // the session's REST view (inertia, controller, reference, plant)
let latest = null; // the latest state (frame or sample)
let stream = null;
let resuming = null; // frames held back while the gap after a reconnect is filled
let lastPushedT = -Infinity;

const gimbal = new GimbalView($("#view-3d"));
const torus = new TorusView($("#torus-3d"), { trailCapacity: TRAIL });
const chart = new FlatChart($("#chart"), {
  label: "Flat chart of the torus, theta from minus pi (left) to pi (right), phi from minus pi (bottom) to pi (top). Click, or use the arrow keys and Enter, to set a setpoint.",
  onPick: (q) => setSetpoint(q),
  trailCapacity: TRAIL,
  pickHint: "click to set the setpoint here",
});

const plotsHost = $("#plots");
const plots = {
  angles: new TimePlot(plotsHost, {
    testid: "plot-angles",
    title: "Angles (wrapped to (−π, π])",
    unit: "rad",
    wrapped: true,
    capacity: PLOT_ROWS,
    series: [
      { label: "θ", color: "theta" },
      { label: "φ", color: "phi" },
      { label: "θ ref", color: "theta2", dash: [5, 4] },
      { label: "φ ref", color: "phi2", dash: [5, 4] },
    ],
  }),
  rates: new TimePlot(plotsHost, {
    testid: "plot-rates",
    title: "Rates",
    unit: "rad/s",
    capacity: PLOT_ROWS,
    series: [
      { label: "θ̇", color: "theta" },
      { label: "φ̇", color: "phi" },
    ],
  }),
  torques: new TimePlot(plotsHost, {
    testid: "plot-torques",
    title: "Torques (dashed: torque limits)",
    unit: "N m",
    capacity: PLOT_ROWS,
    limits: () => session?.plant?.torque_limit || null,
    series: [
      { label: "u θ", color: "theta" },
      { label: "u φ", color: "phi" },
    ],
  }),
  energy: new TimePlot(plotsHost, {
    testid: "plot-energy",
    title: "Kinetic energy",
    unit: "J",
    capacity: PLOT_ROWS,
    series: [{ label: "E", color: "norm" }],
  }),
  error: new TimePlot(plotsHost, {
    testid: "plot-error",
    title: "Tracking error",
    unit: "rad",
    capacity: PLOT_ROWS,
    series: [
      { label: "e θ", color: "theta" },
      { label: "e φ", color: "phi" },
      { label: "|e| (metric)", color: "norm" },
    ],
  }),
};
const allPlots = Object.values(plots);

// ---- state in -------------------------------------------------------------------------

/** Take one state (a stream frame or a trajectory sample) into every view. */
function take(s) {
  // A change without time passing (a new reference while paused) still shows.
  if (!latest || s.t >= latest.t) latest = s;
  if (!(s.t > lastPushedT)) return;
  lastPushedT = s.t;
  const r = s.reference || null;
  const e = s.tracking_error || null;
  plots.angles.push(s.t, [wrapPi(s.theta), wrapPi(s.phi), r ? wrapPi(r.theta) : NaN, r ? wrapPi(r.phi) : NaN]);
  plots.rates.push(s.t, [s.theta_dot, s.phi_dot]);
  plots.torques.push(s.t, [s.torque.theta, s.torque.phi]);
  plots.energy.push(s.t, [s.energy]);
  plots.error.push(s.t, e ? [e.theta, e.phi, e.norm] : [NaN, NaN, NaN]);
  chart.pushTrail(s.theta_unwrapped, s.phi_unwrapped);
  trailDirty = true;
}

/** Show the latest state (once per animation frame). */
function show() {
  const s = latest;
  if (!s) return;
  simTime.textContent = fixed(s.t, 3);
  const q = { theta: s.theta, phi: s.phi };
  gimbal.setState(s.theta, s.phi);
  chart.setState(q);
  torus.setState(q);
  const r = s.reference ? { theta: s.reference.theta, phi: s.reference.phi } : null;
  if (!sameRef(r, shownRef)) {
    shownRef = r;
    chart.setReference(r);
    torus.setReference(r);
    gimbal.setTarget(r);
    cutWanted = true;
  }
  if (s.running !== undefined) {
    runState.textContent = s.running ? "running" : "paused";
    runState.dataset.state = s.running ? "open" : "";
    runState.dataset.running = String(s.running);
  }
  geodesicWanted = true;
}

let shownRef = null;
function sameRef(a, b) {
  if (!a || !b) return a === b;
  return Math.abs(a.theta - b.theta) < 1e-9 && Math.abs(a.phi - b.phi) < 1e-9;
}

/** Fill the plots and trail from the history: samples after `since`, thinned to ~hz. */
async function backfill(since) {
  const traj = await api.trajectory(id, since);
  let lastT = -Infinity;
  const n = traj.samples.length;
  traj.samples.forEach((s, k) => {
    if (s.t - lastT >= 1 / hz || k === n - 1) {
      take(s);
      lastT = s.t;
    }
  });
}

function onFrame(f) {
  if (resuming) {
    if (resuming.length < 4 * hz) resuming.push(f);
    return;
  }
  take(f);
  dirty = true;
}

/** Take the history after `since`, then the frames that arrived meanwhile (held back). */
async function fillFrom(since) {
  resuming = resuming || [];
  try {
    await backfill(since);
  } catch (e) {
    note(`Could not fetch the recorded samples: ${e.message}`, true);
  }
  const held = resuming;
  resuming = null;
  for (const f of held) take(f);
  dirty = true;
}

/** After a reconnect: the samples missed while disconnected, then the live frames again. */
function onResume(lastT) {
  resuming = [];
  return fillFrom(lastT);
}

// ---- geometry overlays ----------------------------------------------------------------

let geodesicWanted = false;
let cutWanted = false;
let geodesicBusy = false;
let cutBusy = false;
let lastGeodesicAt = 0;
let lastCutAt = 0;

function geometryAllowed() {
  return session && inGeometryRange(session.inertia);
}

async function updateGeodesics() {
  const s = latest;
  const r = shownRef;
  geodesicWanted = false;
  if (!r || !s) {
    chart.setGeodesics([]);
    torus.setGeodesics([]);
    geodesicCount.textContent = "–";
    return;
  }
  geodesicBusy = true;
  lastGeodesicAt = performance.now();
  try {
    const d = await api.distance({
      inertia: session.inertia,
      from: { theta: s.theta, phi: s.phi },
      to: r,
      path_points: 96,
    });
    const paths = d.geodesics.map((g) => g.path || []);
    chart.setGeodesics(paths);
    torus.setGeodesics(paths);
    geodesicCount.textContent = String(d.geodesics.length);
    geodesicCount.dataset.onCutLocus = String(d.on_cut_locus);
    geodesicCount.dataset.distance = String(d.distance);
    geodesicCount.title = `distance ${num(d.distance, 6)}${d.on_cut_locus ? ", on the cut locus: several minimal geodesics tie" : ""}`;
  } catch (e) {
    geodesicCount.textContent = "?";
    geodesicCount.title = e.message;
  } finally {
    geodesicBusy = false;
  }
}

async function updateCutLocus() {
  const r = shownRef;
  cutWanted = false;
  if (!r) {
    chart.setCutLocus([]);
    torus.setCutLocus([]);
    cutInfo.textContent = "";
    return;
  }
  cutBusy = true;
  lastCutAt = performance.now();
  try {
    const c = await api.cutLocus({ inertia: session.inertia, point: r, points_per_branch: 96 });
    chart.setCutLocus(c.branches);
    torus.setCutLocus(c.branches);
    cutInfo.textContent = `(${c.branches.map((b) => b.kind.replaceAll("_", " ")).join(", ")}; dist(r, C(r)) = ${num(c.distance_to_cut_locus, 4)})`;
  } catch (e) {
    cutInfo.textContent = `(cut locus: ${e.message})`;
  } finally {
    cutBusy = false;
  }
}

function geometryTick(now) {
  if (!geometryAllowed()) return;
  if (cutWanted && !cutBusy && now - lastCutAt >= CUT_LOCUS_EVERY_MS) updateCutLocus();
  if (geodesicWanted && !geodesicBusy && now - lastGeodesicAt >= GEODESIC_EVERY_MS) updateGeodesics();
}

// ---- commands -------------------------------------------------------------------------

const statusLine = h("p", { class: "status", role: "status", "aria-live": "polite", "data-testid": "command-status" });

function note(text, error = false) {
  statusLine.textContent = text;
  statusLine.className = `status ${error ? "error" : "ok"}`;
}

/** A command over the stream when it is open, else the REST call. */
async function command(cmd, rest) {
  try {
    if (stream && stream.state === "open") await stream.send(cmd);
    else await rest();
    return true;
  } catch (e) {
    note(e instanceof ApiError || e.problem ? e.message : `${e.message}`, true);
    return false;
  }
}

async function setSetpoint(q) {
  const reference = { type: "setpoint", theta: wrapPi(q.theta), phi: wrapPi(q.phi) };
  if (await command({ type: "set_reference", reference }, () => api.putReference(id, reference))) {
    note(`Setpoint θ = ${num(reference.theta, 4)}, φ = ${num(reference.phi, 4)}`);
    refForm?.set(reference);
    refresh();
  }
}

async function refresh() {
  try {
    session = await api.getSession(id);
  } catch (e) {
    note(`Could not read the session: ${e.message}`, true);
    return;
  }
  $("#title").textContent = session.name || `Session ${id.slice(0, 8)}`;
  document.title = `gimbald · ${session.name || id.slice(0, 8)}`;
  $("#controller-name").textContent = `controller: ${session.controller.type}`;
}

function numberInput(idAttr, label, value, attrs = {}) {
  return [
    h("label", { for: idAttr }, label),
    h("input", { id: idAttr, type: "number", step: "any", value, inputmode: "decimal", ...attrs }),
  ];
}

async function buildControls() {
  const host = $("#controls");
  const rate = () => Number($("#run-rate").value) || 1;
  const run = h("button", { type: "button", class: "primary", "data-testid": "btn-run" }, "Run");
  run.addEventListener("click", async () => {
    const body = { rate: rate() };
    if (await command({ type: "run", ...body }, () => api.run(id, body))) note(`Running at ×${body.rate}`);
  });
  const pause = h("button", { type: "button", "data-testid": "btn-pause" }, "Pause");
  pause.addEventListener("click", async () => {
    if (await command({ type: "pause" }, () => api.pause(id))) note("Paused");
  });
  const step = h("button", { type: "button", "data-testid": "btn-step" }, "Step");
  step.addEventListener("click", async () => {
    const duration = Number($("#step-duration").value);
    if (await command({ type: "step", duration }, () => api.step(id, { duration }))) note(`Stepped ${duration} s`);
  });
  const setBtn = h("button", { type: "button", "data-testid": "btn-setpoint" }, "Set setpoint");
  setBtn.addEventListener("click", () => setSetpoint({ theta: Number($("#sp-theta").value), phi: Number($("#sp-phi").value) }));
  const csv = h(
    "a",
    { class: "button", href: api.trajectoryCsvUrl(id), download: "", "data-testid": "download-csv" },
    "Download trajectory (CSV)",
  );
  const hzSelect = h(
    "select",
    { id: "stream-hz" },
    [10, 30, 60, 120].map((x) => h("option", { value: x, selected: x === hz || null }, `${x} Hz`)),
  );
  hzSelect.addEventListener("change", () => {
    const u = new URL(location.href);
    u.searchParams.set("hz", hzSelect.value);
    location.href = u.href;
  });

  const left = h(
    "div",
    {},
    h(
      "section",
      { "aria-label": "Run" },
      h("h2", {}, "Run"),
      h("div", { class: "inline" }, run, pause, ...numberInput("run-rate", "rate ×", 1, { min: 0.01, max: 1000 })),
      h("div", { class: "inline" }, step, ...numberInput("step-duration", "by (s)", 0.5, { min: 0 })),
    ),
    h(
      "section",
      { "aria-label": "Setpoint" },
      h("h2", {}, "Setpoint"),
      h("p", { class: "muted" }, "Click the flat chart, or type it:"),
      h(
        "div",
        { class: "inline" },
        ...numberInput("sp-theta", "θ", 0, { min: -Math.PI, max: Math.PI }),
        ...numberInput("sp-phi", "φ", 0, { min: -Math.PI, max: Math.PI }),
        setBtn,
      ),
    ),
    h(
      "section",
      { "aria-label": "Stream and data" },
      h("h2", {}, "Stream and data"),
      h("div", { class: "inline" }, h("label", { for: "stream-hz" }, "frame rate"), hzSelect, csv),
      h("dl", { class: "readout", id: "health" }),
    ),
    statusLine,
  );
  const right = h("div", {});
  host.append(left, right);

  const doc = await api.openapi();
  const sf = new SchemaForm(doc);
  ctlForm = sf.field({ $ref: "#/components/schemas/ControllerSpec" }, "controller", { required: true });
  refForm = sf.field({ $ref: "#/components/schemas/ReferenceSpec" }, "reference", { required: true });
  ctlForm.set(session.controller);
  if (session.reference) refForm.set(session.reference);
  const applyCtl = h("button", { type: "button", class: "primary", "data-testid": "apply-controller" }, "Apply controller");
  applyCtl.addEventListener("click", async () => {
    const controller = ctlForm.get();
    if (await command({ type: "set_controller", controller }, () => api.putController(id, controller))) {
      note(`Controller: ${controller.type}`);
      refresh();
    }
  });
  const applyRef = h("button", { type: "button", "data-testid": "apply-reference" }, "Apply reference");
  applyRef.addEventListener("click", async () => {
    const reference = refForm.get();
    if (await command({ type: "set_reference", reference }, () => api.putReference(id, reference))) {
      note(`Reference: ${reference.type}`);
      refresh();
    }
  });
  right.append(
    h("section", { "aria-label": "Controller" }, h("h2", {}, "Controller and gains"), ctlForm.el, applyCtl),
    h("section", { "aria-label": "Reference" }, h("h2", {}, "Reference"), h("details", {}, h("summary", {}, "edit the reference"), refForm.el, applyRef)),
  );
}
let ctlForm = null;
let refForm = null;

// ---- health and the frame loop --------------------------------------------------------

const renders = new Float64Array(240);
let renderN = 0;
let dirty = true;
let trailDirty = false;
let lastHealthAt = 0;

function renderRate() {
  const now = performance.now();
  let n = 0;
  for (let k = 0; k < Math.min(renderN, renders.length); k++) if (now - renders[k] <= 1000) n += 1;
  return n;
}

function showHealth(now) {
  if (!stream || now - lastHealthAt < 250) return;
  lastHealthAt = now;
  const st = stream.stats();
  streamStatus.textContent = st.state;
  streamStatus.dataset.state = st.state;
  streamStatus.dataset.frames = String(st.frames);
  streamStatus.dataset.fps = String(st.framesPerSecond);
  streamStatus.dataset.dropped = String(st.dropped);
  streamStatus.dataset.reconnects = String(st.reconnects);
  streamHealth.textContent = `${st.framesPerSecond} frames/s · dropped ${st.dropped} · lag ${num(st.lag, 3)} s`;
  const rows = [
    ["state", st.state + (st.reconnects ? ` (${st.reconnects} reconnects)` : "")],
    ["frames/s", `${st.framesPerSecond} of ${hz} asked`],
    ["frames", String(st.frames)],
    ["dropped", String(st.dropped)],
    ["lag", `${num(st.lag, 3)} s`],
    ["latency", `${num(st.latencyMs, 3)} ms`],
    ["drawn/s", String(renderRate())],
  ];
  const dl = document.getElementById("health");
  if (dl) replace(dl, ...rows.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]));
}

function loop(now) {
  if (dirty) {
    dirty = false;
    show();
    for (const p of allPlots) p.redraw();
    if (trailDirty) {
      trailDirty = false;
      torus.setTrail(chart.trail);
    }
    renders[renderN % renders.length] = now;
    renderN += 1;
  }
  geometryTick(now);
  showHealth(now);
  requestAnimationFrame(loop);
}

// ---- start ----------------------------------------------------------------------------

$("#plots-pause").addEventListener("click", () => {
  const paused = allPlots.some((p) => p.follow);
  for (const p of allPlots) p.setFollow(!paused);
});
for (const p of allPlots) {
  p.onFollowChange = () => {
    const anyFrozen = allPlots.some((x) => !x.follow);
    const btn = $("#plots-pause");
    btn.setAttribute("aria-pressed", String(anyFrozen));
    btn.textContent = anyFrozen ? "Follow" : "Pause plots";
    if (!anyFrozen) dirty = true;
  };
}
$("#plots-window").addEventListener("change", (ev) => {
  for (const p of allPlots) p.setWindow(Number(ev.target.value));
  dirty = true;
});

async function start() {
  await refresh();
  if (!session) return;
  chart.setInertia(session.inertia);
  torus.setInertia(session.inertia);
  if (!geometryAllowed()) {
    cutInfo.textContent = "(geometry overlays need every inertia parameter in [0.01, 100])";
  }
  latest = null;
  // Open the stream first and hold its frames while the recent history loads, so the plots
  // and the trail have no gap between the two.
  resuming = [];
  stream = new Stream(id, {
    hz,
    onFrame,
    onStatus: (st) => {
      lastHealthAt = 0;
      showHealth(performance.now());
      if (st.state === "deleted") note("This session was deleted: the stream has ended.", true);
    },
    onResume,
  });
  await fillFrom(Math.max(0, session.state.t - 20) - 1e-9);
  if (!latest) take(session.state);
  dirty = true;
  buildControls().catch((e) => note(`Could not build the controls: ${e.message}`, true));
  requestAnimationFrame(loop);
}

// A hook for tests and the curious: the stream, buffers and rates.
window.gimbaldViewer = {
  get stream() {
    return stream;
  },
  plots,
  chart,
  gimbal,
  torus,
  stats: () => ({
    stream: stream ? stream.stats() : null,
    drawnPerSecond: renderRate(),
    trail: chart.trail.length,
    trailCapacity: chart.trail.capacity,
    plotRows: Object.fromEntries(Object.entries(plots).map(([k, p]) => [k, p.length])),
    plotCapacity: PLOT_ROWS,
    heap: performance.memory ? performance.memory.usedJSHeapSize : null,
    gimbalFrames: gimbal.view.frames,
    torusFrames: torus.view.frames,
  }),
};

start();
