// The geometry playground: pick an inertia, pick two points p and q, and see every minimal
// geodesic between them, the distance, the cut locus of p and the injectivity radius of the
// torus, on the flat chart and on the embedded torus. Every number comes from the server's
// exact geometry endpoints.

import { api } from "./api.js";
import { h, $, replace } from "./dom.js";
import { num } from "./format.js";
import { FlatChart } from "./chart.js";
import { TorusView } from "./torus3d.js";
import { INERTIA_PRESETS } from "./presets.js";
import { wrapPi } from "./model.js";

const NAMES = ["iz", "jx", "jy", "jz"];
const HELP = {
  iz: "outer gimbal about the outer axis",
  jx: "inner gimbal about the line of sight",
  jy: "inner gimbal about its rotation axis",
  jz: "inner gimbal about the third axis",
};
const LOG_MIN = -2; // the geometry endpoints take 1e-2 .. 1e2
const LOG_MAX = 2;

let inertia = { ...INERTIA_PRESETS[0].inertia };
let p = { theta: 0.4, phi: 0.3 };
let q = { theta: 2.6, phi: -2.2 };
let next = "p";
let generation = 0;

const status = $("#geo-status");
const results = $("#results");
const list = $("#geodesic-list");
const count = $("#geodesic-count");
const cutInfo = $("#cut-info");
const torus = new TorusView($("#torus-3d"));
const chart = new FlatChart($("#chart"), {
  label: "Flat chart of the torus, theta from minus pi (left) to pi (right), phi from minus pi (bottom) to pi (top). Click, or use the arrow keys and Enter, to place p and then q.",
  onPick: (pt) => {
    if (next === "p") {
      p = pt;
      next = "q";
    } else {
      q = pt;
      next = "p";
    }
    syncInputs();
    update();
  },
});

// ---- inertia sliders (log scale) and presets ------------------------------------------

const sliders = {};
const boxes = {};
function buildInertia() {
  const host = $("#sliders");
  for (const n of NAMES) {
    const sid = `slider-${n}`;
    const s = h("input", {
      id: sid,
      type: "range",
      min: LOG_MIN,
      max: LOG_MAX,
      step: 0.01,
      "aria-describedby": `help-${n}`,
      "data-testid": `inertia-${n}`,
    });
    const b = h("input", {
      type: "number",
      step: "any",
      min: 0.01,
      max: 100,
      "aria-label": `${n} value, kg m²`,
      "data-testid": `inertia-${n}-value`,
    });
    s.addEventListener("input", () => {
      inertia[n] = Number((10 ** Number(s.value)).toPrecision(3));
      b.value = String(inertia[n]);
      update();
    });
    b.addEventListener("change", () => {
      const v = Number(b.value);
      if (v >= 0.01 && v <= 100) {
        inertia[n] = v;
        s.value = String(Math.log10(v));
        update();
      }
    });
    sliders[n] = s;
    boxes[n] = b;
    host.append(h("label", { for: sid, title: HELP[n] }, n), s, b);
    host.append(h("small", { id: `help-${n}`, class: "sr-only" }, HELP[n]));
  }
  const presets = $("#inertia-presets");
  for (const pr of INERTIA_PRESETS) {
    presets.append(
      h(
        "button",
        {
          type: "button",
          "data-testid": `inertia-preset-${pr.key}`,
          onclick: () => {
            inertia = { ...pr.inertia };
            syncInertia();
            update();
          },
        },
        pr.title,
      ),
    );
  }
}

function syncInertia() {
  for (const n of NAMES) {
    sliders[n].value = String(Math.log10(inertia[n]));
    boxes[n].value = String(inertia[n]);
  }
}

// ---- typed points ---------------------------------------------------------------------

const pointInputs = {};
function buildPoints() {
  const host = $("#point-inputs");
  for (const [name, get] of [
    ["p", () => p],
    ["q", () => q],
  ]) {
    const row = h("div", { class: "inline" }, h("strong", {}, name));
    for (const axis of ["theta", "phi"]) {
      const iid = `pt-${name}-${axis}`;
      const input = h("input", {
        id: iid,
        type: "number",
        step: "any",
        "data-testid": `point-${name}-${axis}`,
      });
      input.addEventListener("change", () => {
        const v = Number(input.value);
        if (!Number.isFinite(v)) return;
        const pt = { ...get(), [axis]: v };
        if (name === "p") p = pt;
        else q = pt;
        update();
      });
      pointInputs[iid] = input;
      row.append(h("label", { for: iid }, axis === "theta" ? "θ" : "φ"), input);
    }
    host.append(row);
  }
}

function syncInputs() {
  pointInputs["pt-p-theta"].value = String(Number(p.theta.toFixed(6)));
  pointInputs["pt-p-phi"].value = String(Number(p.phi.toFixed(6)));
  pointInputs["pt-q-theta"].value = String(Number(q.theta.toFixed(6)));
  pointInputs["pt-q-phi"].value = String(Number(q.phi.toFixed(6)));
}

// ---- the server's answers -------------------------------------------------------------

/** The injectivity radius depends on the inertia only: one request per inertia. */
const injectivity = new Map();

let timer = null;
function update() {
  // A new generation at once, so answers still in flight for the old points are dropped.
  generation += 1;
  const gen = generation;
  clearTimeout(timer);
  timer = setTimeout(() => compute(gen), 120);
  chart.setMarkers([
    { ...p, cls: "mark-p", label: "p" },
    { ...q, cls: "mark-q", label: "q" },
  ]);
}

function row(label, value, testid) {
  return [h("dt", {}, label), h("dd", { "data-testid": testid }, value)];
}

async function compute(gen) {
  status.textContent = "Computing…";
  status.className = "status";
  const inr = { ...inertia };
  chart.setInertia(inr);
  torus.setInertia(inr);
  const from = { theta: wrapPi(p.theta), phi: wrapPi(p.phi) };
  const to = { theta: wrapPi(q.theta), phi: wrapPi(q.phi) };
  try {
    const key = JSON.stringify(inr);
    if (!injectivity.has(key)) injectivity.set(key, api.injectivityRadius({ inertia: inr }));
    const [d, c, i] = await Promise.all([
      api.distance({ inertia: inr, from, to, path_points: 160 }),
      api.cutLocus({ inertia: inr, point: from, points_per_branch: 128 }),
      injectivity.get(key),
    ]);
    if (gen !== generation) return;
    const paths = d.geodesics.map((g) => g.path || []);
    chart.setGeodesics(paths);
    torus.setGeodesics(paths);
    chart.setCutLocus(c.branches);
    torus.setCutLocus(c.branches);
    const marks = [
      { ...from, cls: "mark-p", label: "p" },
      { ...to, cls: "mark-q", label: "q" },
      { ...i.attained_at, cls: "mark-inj", label: "injectivity radius attained at" },
    ];
    chart.setMarkers(marks);
    torus.setMarkers(marks);
    count.textContent = String(d.geodesics.length);
    count.dataset.onCutLocus = String(d.on_cut_locus);
    cutInfo.textContent = `(${c.branches.map((b) => b.kind.replaceAll("_", " ")).join(", ")})`;
    replace(
      results,
      ...row("dist(p, q)", num(d.distance, 8), "distance"),
      ...row("minimal geodesics", `${d.geodesics.length}${d.on_cut_locus ? " (q is on the cut locus of p)" : ""}`, "geodesics"),
      ...row("dist(p, C(p))", num(c.distance_to_cut_locus, 6), "distance-to-cut-locus"),
      ...row("cut locus", `${c.branches.length} branches${c.uncertified ? `, ${c.uncertified} points uncertified` : ""}`, "cut-branches"),
      ...row("injectivity radius", num(i.injectivity_radius, 6), "injectivity-radius"),
      ...row("attained at", `θ ${num(i.attained_at.theta, 4)}, φ ${num(i.attained_at.phi, 4)}`, "injectivity-at"),
      ...row("shortest closed geodesic", num(i.shortest_closed_geodesic_length, 6), "shortest-closed"),
      ...row("π / √K_max", i.conjugate_radius_bound === undefined ? "– (K ≤ 0)" : num(i.conjugate_radius_bound, 6), "conjugate-bound"),
      ...row("article's estimate π √jy", num(i.article_estimate, 6), "article-estimate"),
    );
    replace(
      list,
      ...d.geodesics.map((g) =>
        h(
          "li",
          {},
          `${g.family.kind}${g.family.turning_points !== undefined ? ` (${g.family.turning_points} turning points)` : ""}, length ${num(g.length, 8)}, winding (${g.winding.theta}, ${g.winding.phi})`,
        ),
      ),
    );
    const K = await api.curvature({ inertia: inr, phi: from.phi });
    if (gen !== generation) return;
    results.append(...row("K at p", num(K.gaussian_curvature, 6), "curvature-at-p"));
    status.textContent = "";
    results.dataset.generation = String(gen);
    $("#inertia-note").textContent =
      inr.jz === inr.jx ? "jz = jx: the torus is flat." : `K ranges over the colour band; |jz − jx| = ${num(Math.abs(inr.jz - inr.jx), 3)}.`;
  } catch (e) {
    injectivity.delete(JSON.stringify(inr));
    if (gen !== generation) return;
    status.textContent = `The server could not answer: ${e.message}`;
    status.className = "status error";
  }
}

buildInertia();
buildPoints();
syncInertia();
syncInputs();
update();

window.gimbaldGeometry = {
  setPoints(a, b) {
    p = a;
    q = b;
    syncInputs();
    update();
  },
  setInertia(i) {
    inertia = { ...i };
    syncInertia();
    update();
  },
  get generation() {
    return generation;
  },
};
