// The sweeps page: the tenant's sweeps, a form to start one, and the server's picture of the
// chosen sweep (basin map or a metric's heat map over two of its axes).

import { api, ApiError } from "./api.js";
import { h, $, replace } from "./dom.js";

const list = $("#sweep-list");
const listStatus = $("#list-status");
const startStatus = $("#start-status");
const specBox = $("#spec-json");
const selX = $("#map-x");
const selY = $("#map-y");
const selMetric = $("#map-metric");
const img = $("#map");
const caption = $("#map-caption");
const stats = $("#sweep-stats");

const METRICS = [
  "equilibrium", "settling_time", "overshoot_theta", "overshoot_phi", "rise_time_theta",
  "rise_time_phi", "peak_torque_theta", "peak_torque_phi", "saturated_time_theta",
  "saturated_time_phi", "control_energy", "final_error",
];

let chosen = null; // {id, axes}
let drawn = ""; // the picture shown: id, query and runs done
let objectUrl = null;

function setOptions(sel, values, keep) {
  const current = keep && values.includes(sel.value) ? sel.value : null;
  replace(sel, ...values.map((v) => h("option", { value: v }, v)));
  if (current) sel.value = current;
}

async function choose(id) {
  const s = await api.getSweep(id);
  chosen = { id, axes: s.axes };
  setOptions(selX, s.axes, false);
  setOptions(selY, s.axes, false);
  if (s.axes.length > 1) selY.value = s.axes[1];
  setOptions(selMetric, METRICS, true);
  drawn = "";
  await draw(s);
}

async function draw(s) {
  if (!chosen) return;
  if (chosen.axes.length < 2) {
    caption.textContent = "This sweep has one axis: the picture needs two.";
    return;
  }
  const q = new URLSearchParams({ x: selX.value, y: selY.value, metric: selMetric.value });
  const key = `${chosen.id}?${q}#${s.runs_done}`;
  if (key === drawn) return;
  drawn = key;
  try {
    const blob = await api.sweepMap(chosen.id, q.toString());
    if (objectUrl) URL.revokeObjectURL(objectUrl);
    objectUrl = URL.createObjectURL(blob);
    img.src = objectUrl;
    img.alt = `${selMetric.value} of sweep ${s.name || s.id} over ${selX.value} and ${selY.value}`;
    img.dataset.key = key;
    caption.textContent = `${s.name || s.id}: ${s.runs_done} of ${s.runs} runs (${s.status})`;
    caption.className = "caption";
  } catch (e) {
    caption.textContent = `Could not draw it: ${e.message}`;
    caption.className = "caption error";
  }
  const rows = [["status", s.status], ["runs", `${s.runs_done} / ${s.runs}`]];
  for (const e of s.equilibria) rows.push([`equilibrium ${e.index} (${e.kind})`, `${e.runs} runs`]);
  for (const [k, v] of Object.entries(s.statistics)) {
    rows.push([k, `mean ${v.mean.toPrecision(4)}, ${v.min.toPrecision(4)} to ${v.max.toPrecision(4)}`]);
  }
  replace(stats, ...rows.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]));
}

function row(s) {
  const open = h("button", { type: "button", "data-id": s.id }, "Draw");
  open.addEventListener("click", () => choose(s.id).catch(showError));
  const cancel = h("button", { type: "button", class: "secondary" }, "Cancel");
  cancel.disabled = !(s.status === "queued" || s.status === "running");
  cancel.addEventListener("click", () => api.cancelSweep(s.id).then(refresh).catch(showError));
  return h(
    "tr",
    { "data-sweep": s.id },
    h("td", {}, s.name || s.id.slice(0, 8)),
    h("td", { "data-testid": "sweep-status" }, s.status),
    h("td", {}, `${s.runs_done} / ${s.runs}`),
    h("td", {}, open, " ", cancel),
  );
}

function showError(e) {
  listStatus.textContent = e.message;
  listStatus.className = "status error";
}

async function refresh() {
  try {
    const sweeps = await api.listSweeps();
    if (!sweeps.length) {
      replace(list, h("tr", {}, h("td", { colspan: 4, class: "muted" }, "No sweeps yet: start one.")));
    } else {
      replace(list, ...sweeps.map(row));
    }
    listStatus.textContent = `${sweeps.length} sweeps`;
    listStatus.className = "status muted";
    const mine = chosen && sweeps.find((s) => s.id === chosen.id);
    if (mine) await draw(mine);
  } catch (e) {
    showError(e);
  }
}

async function start() {
  let spec;
  try {
    spec = JSON.parse(specBox.value);
  } catch (e) {
    startStatus.textContent = `Not JSON: ${e.message}`;
    startStatus.className = "status error";
    return;
  }
  try {
    const s = await api.createSweep(spec);
    startStatus.textContent = `Started ${s.id}: ${s.runs} runs`;
    startStatus.className = "status";
    await refresh();
    await choose(s.id);
  } catch (e) {
    const detail = e instanceof ApiError ? e.problem.detail || e.message : e.message;
    startStatus.textContent = `Refused: ${detail}`;
    startStatus.className = "status error";
  }
}

for (const sel of [selX, selY, selMetric]) {
  sel.addEventListener("change", () => refresh());
}
$("#start").addEventListener("click", start);

api
  .openapi()
  .then((doc) => {
    const ex = doc.components?.schemas?.SweepSpec?.example;
    if (ex && !specBox.value) specBox.value = JSON.stringify(ex, null, 2);
  })
  .catch(() => {});
refresh();
setInterval(refresh, 1000);
