// The flat chart of the torus: (theta, phi) in (-pi, pi]^2, theta to the right, phi up.
//
// The plotting area (data-testid="chart-flat") is a square whose box spans exactly the chart:
// its left edge is theta = -pi, its right edge theta = pi, its bottom phi = -pi, its top
// phi = pi. A canvas underneath draws the curvature band (K depends on phi only) and the trail;
// an SVG on top draws the overlays in chart coordinates (radians), so tests and screen readers
// can read them: the cut locus (data-testid="cut-locus", one path per branch), the minimal
// geodesics, the reference, the state and any markers. Every polyline is cut where it crosses
// the seam, so nothing is drawn across the chart.

import { h } from "./dom.js";
import { PI, TAU, wrapPi, splitAtSeams, unwrapSequence, curvature, curvatureRange } from "./model.js";
import { colors, curvatureColor, onThemeChange } from "./theme.js";
import { Ring } from "./ring.js";
import { num } from "./format.js";

const TICKS = [
  [-PI, "−π"],
  [-PI / 2, "−π/2"],
  [0, "0"],
  [PI / 2, "π/2"],
  [PI, "π"],
];

/** Kinds of cut-locus branches that are closed rings (the rest are arcs). */
const RING_KINDS = new Set(["antipodal_meridian", "antipodal_parallel"]);

export class FlatChart {
  /**
   * @param {HTMLElement} host where the chart (axes, plotting area, legend) goes
   * @param {object} o
   * @param {(q: {theta, phi}, ev) => void} [o.onPick] a click or Enter on the plotting area
   * @param {string} o.label accessible name of the plotting area
   * @param {number} [o.trailCapacity] most trail points kept
   */
  constructor(host, { onPick, label, trailCapacity = 2400, pickHint = "" }) {
    this.onPick = onPick;
    this.trail = new Ring(trailCapacity, 2);
    this.inertia = null;
    this.state = null;
    this.reference = null;
    this.cursor = null;
    this.colors = colors();

    this.canvas = h("canvas", { "aria-hidden": "true" });
    this.svg = h("svg:svg", {
      viewBox: `${-PI} ${-PI} ${TAU} ${TAU}`,
      preserveAspectRatio: "none",
      "aria-hidden": "true",
    });
    const flip = h("svg:g", { transform: "scale(1,-1)" });
    this.svg.append(flip);
    // Markers move every frame: their own layer, so the overlays above are not repainted.
    this.svgMarks = h("svg:svg", {
      viewBox: `${-PI} ${-PI} ${TAU} ${TAU}`,
      preserveAspectRatio: "none",
      "aria-hidden": "true",
      class: "marks-layer",
    });
    const flipMarks = h("svg:g", { transform: "scale(1,-1)" });
    this.svgMarks.append(flipMarks);
    this.gGrid = h("svg:g", { class: "grid" });
    this.gCut = h("svg:g", { class: "cut-locus", testid: "cut-locus", "data-branches": "0" });
    this.gGeo = h("svg:g", { class: "geodesics", testid: "chart-geodesics", "data-count": "0" });
    this.gMarks = h("svg:g", { class: "marks" });
    flip.append(this.gGrid, this.gCut, this.gGeo);
    flipMarks.append(this.gMarks);
    this.markEls = new Map();
    for (const [v] of TICKS) {
      flip.append(
        h("svg:line", { x1: v, x2: v, y1: -PI, y2: PI, class: "gridline" }),
        h("svg:line", { y1: v, y2: v, x1: -PI, x2: PI, class: "gridline" }),
      );
    }

    this.area = h(
      "div",
      {
        class: "chart-flat",
        testid: "chart-flat",
        tabindex: "0",
        role: "application",
        "aria-label": label,
        "aria-describedby": "",
      },
      this.canvas,
      this.svg,
      this.svgMarks,
    );
    this.live = h("p", { class: "sr-only", "aria-live": "polite" });
    const yTicks = h(
      "div",
      { class: "ticks y-ticks", "aria-hidden": "true" },
      TICKS.slice().reverse().map(([, t]) => h("span", {}, t)),
    );
    const xTicks = h(
      "div",
      { class: "ticks x-ticks", "aria-hidden": "true" },
      TICKS.map(([, t]) => h("span", {}, t)),
    );
    this.legend = h("div", { class: "chart-legend" });
    this.readout = h("span", { class: "chart-readout", "aria-hidden": "true" }, "\u00a0");
    host.append(
      h(
        "div",
        { class: "chart-frame" },
        h("span", { class: "axis-name y-name", "aria-hidden": "true" }, "φ"),
        yTicks,
        this.area,
        h("span", {}),
        h("span", {}),
        xTicks,
      ),
      h("div", { class: "chart-under" }, h("span", { class: "axis-name" }, "θ →"), this.readout),
      this.legend,
      this.live,
    );
    if (pickHint) this.area.setAttribute("title", pickHint);

    this.area.addEventListener("click", (ev) => {
      const q = this.toChart(ev.clientX, ev.clientY);
      if (q && this.onPick) this.onPick(q, ev);
    });
    this.area.addEventListener("pointermove", (ev) => {
      const q = this.toChart(ev.clientX, ev.clientY);
      if (q) this.readout.textContent = `θ ${num(q.theta, 3)}, φ ${num(q.phi, 3)}`;
    });
    this.area.addEventListener("keydown", (ev) => this.key(ev));
    new ResizeObserver(() => this.resize()).observe(this.area);
    onThemeChange((c) => {
      this.colors = c;
      this.band = null;
      this.schedule();
    });
    this.pending = false;
  }

  /** Chart coordinates of a viewport point, or null outside the plotting area. */
  toChart(x, y) {
    const r = this.area.getBoundingClientRect();
    const u = (x - r.left) / r.width;
    const v = (y - r.top) / r.height;
    if (u < 0 || u > 1 || v < 0 || v > 1) return null;
    return { theta: -PI + u * TAU, phi: PI - v * TAU };
  }

  /** Radians per CSS pixel (the precision of a click). */
  pixelSize() {
    const r = this.area.getBoundingClientRect();
    return TAU / Math.max(1, Math.min(r.width, r.height));
  }

  /** Arrow keys move a cursor (shift: finer), Enter picks it: the chart without a mouse. */
  key(ev) {
    const step = ev.shiftKey ? PI / 64 : PI / 16;
    const c = this.cursor || { theta: this.reference?.theta ?? 0, phi: this.reference?.phi ?? 0 };
    let moved = true;
    if (ev.key === "ArrowLeft") c.theta = wrapPi(c.theta - step);
    else if (ev.key === "ArrowRight") c.theta = wrapPi(c.theta + step);
    else if (ev.key === "ArrowUp") c.phi = wrapPi(c.phi + step);
    else if (ev.key === "ArrowDown") c.phi = wrapPi(c.phi - step);
    else moved = false;
    if (moved) {
      ev.preventDefault();
      this.cursor = { theta: wrapPi(c.theta), phi: wrapPi(c.phi) };
      this.live.textContent = `cursor at theta ${num(this.cursor.theta, 3)}, phi ${num(this.cursor.phi, 3)}`;
      this.drawMarks();
    } else if (ev.key === "Enter" && this.onPick) {
      ev.preventDefault();
      this.onPick({ ...c }, ev);
    } else if (ev.key === "Escape") {
      this.cursor = null;
      this.drawMarks();
    }
  }

  resize() {
    const r = this.area.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(r.width * dpr));
    const hgt = Math.max(1, Math.round(r.height * dpr));
    if (this.canvas.width !== w || this.canvas.height !== hgt) {
      this.canvas.width = w;
      this.canvas.height = hgt;
      this.band = null;
      this.schedule();
    }
  }

  setInertia(inertia) {
    this.inertia = inertia;
    this.band = null;
    this.drawLegend();
    this.schedule();
  }

  clearTrail() {
    this.trail.clear();
    this.schedule();
  }

  /** Append a trail point in continuous (unwrapped) angles. */
  pushTrail(thetaUnwrapped, phiUnwrapped) {
    this.trail.push([thetaUnwrapped, phiUnwrapped]);
    this.schedule();
  }

  setState(q) {
    this.state = q;
    this.drawMarks();
  }

  setReference(q) {
    this.reference = q;
    this.drawMarks();
  }

  /** Extra markers [{theta, phi, label, cls}] (the playground's p and q). */
  setMarkers(markers) {
    this.markers = markers;
    this.drawMarks();
  }

  /** Minimal geodesics: arrays of {theta, phi} in continuous angles (the server's paths). */
  setGeodesics(paths) {
    this.gGeo.replaceChildren();
    (paths || []).forEach((path, k) => {
      const pts = path.map((p) => [p.theta, p.phi]);
      this.gGeo.append(
        h("svg:path", {
          d: pathData(splitAtSeams(pts)),
          class: `geodesic geodesic-${k}`,
          "data-index": k,
          "vector-effect": "non-scaling-stroke",
        }),
      );
    });
    this.gGeo.setAttribute("data-count", String((paths || []).length));
  }

  /** The cut locus: the server's branches, points wrapped to [0, 2 pi). */
  setCutLocus(branches) {
    this.gCut.replaceChildren();
    let total = 0;
    for (const b of branches || []) {
      let pts = unwrapSequence(b.points.map((p) => [p.theta, p.phi]));
      if (RING_KINDS.has(b.kind) && pts.length > 2) {
        // Close the ring with the first point's lift next to the last one.
        const [t0, p0] = pts[0];
        const [tl, pl] = pts[pts.length - 1];
        pts = pts.concat([[tl + wrapPi(t0 - tl), pl + wrapPi(p0 - pl)]]);
      }
      total += b.points.length;
      this.gCut.append(
        h("svg:path", {
          d: pathData(splitAtSeams(pts)),
          class: `cut-branch cut-${b.kind}`,
          "data-kind": b.kind,
          "data-points": b.points.length,
          "vector-effect": "non-scaling-stroke",
        }),
      );
    }
    this.gCut.setAttribute("data-branches", String((branches || []).length));
    this.gCut.setAttribute("data-points", String(total));
  }

  /** Place (or hide) the markers: elements are made once and moved, never rebuilt. */
  drawMarks() {
    const want = [];
    if (this.reference) want.push(["reference", this.reference, "mark-reference", "reference"]);
    (this.markers || []).forEach((m, k) => want.push([`m${k}`, m, m.cls, m.label]));
    if (this.state) want.push(["state", this.state, "mark-state", "state"]);
    const seen = new Set();
    for (const [key, q, cls, label] of want) {
      seen.add(key);
      let el = this.markEls.get(key);
      if (!el || el.dataset.cls !== cls) {
        if (el) el.g.remove();
        const circle = h("svg:circle", { r: cls === "mark-reference" ? 0.12 : 0.07, "vector-effect": "non-scaling-stroke" });
        const g = h("svg:g", { class: `mark ${cls}` }, circle, label ? h("svg:title", {}, label) : null);
        el = { g, circle, dataset: { cls } };
        this.markEls.set(key, el);
        this.gMarks.append(g);
      }
      const t = wrapPi(q.theta);
      const p = wrapPi(q.phi);
      if (el.t !== t || el.p !== p) {
        el.t = t;
        el.p = p;
        el.circle.setAttribute("cx", t);
        el.circle.setAttribute("cy", p);
        el.g.setAttribute("data-theta", t);
        el.g.setAttribute("data-phi", p);
      }
    }
    for (const [key, el] of this.markEls) {
      if (!seen.has(key)) {
        el.g.remove();
        this.markEls.delete(key);
      }
    }
    // The state marker stays on top.
    const st = this.markEls.get("state");
    if (st && st.g !== this.gMarks.lastChild && !this.cursorEls) this.gMarks.append(st.g);
    if (this.cursorEls) for (const l of this.cursorEls) l.remove();
    this.cursorEls = null;
    if (this.cursor) {
      const { theta: t, phi: p } = this.cursor;
      this.cursorEls = [
        h("svg:line", { x1: t - 0.2, x2: t + 0.2, y1: p, y2: p, class: "cursor", "vector-effect": "non-scaling-stroke" }),
        h("svg:line", { x1: t, x2: t, y1: p - 0.2, y2: p + 0.2, class: "cursor", "vector-effect": "non-scaling-stroke" }),
      ];
      this.gMarks.append(...this.cursorEls);
    }
  }

  drawLegend() {
    this.legend.replaceChildren();
    if (!this.inertia) return;
    const range = curvatureRange(this.inertia);
    const [kMin, kMax] = range;
    const bar = h("canvas", { class: "colorbar", width: 160, height: 10, "aria-hidden": "true" });
    const ctx = bar.getContext("2d");
    for (let x = 0; x < 160; x++) {
      // Left half: kMin .. 0, right half: 0 .. kMax (each side on its own scale).
      const u = x / 159;
      const k = u < 0.5 ? kMin * (1 - 2 * u) : kMax * (2 * u - 1);
      const [r, gg, b] = curvatureColor(k, range, this.colors);
      ctx.fillStyle = `rgb(${r},${gg},${b})`;
      ctx.fillRect(x, 0, 1, 10);
    }
    const flat = kMin === 0 && kMax === 0;
    this.legend.append(
      h("span", {}, "curvature K(φ):"),
      h("span", { "data-testid": "k-min" }, num(kMin, 3)),
      bar,
      h("span", { "data-testid": "k-max" }, num(kMax, 3)),
      h("span", { class: "muted" }, flat ? "(flat: jz = jx)" : "(0 in the middle)"),
    );
  }

  schedule() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.draw();
    });
  }

  /** The curvature band: one row per pixel, coloured by K(phi) (independent of theta). */
  drawBand() {
    const { width: w, height: hh } = this.canvas;
    const band = document.createElement("canvas");
    band.width = 1;
    band.height = hh;
    const ctx = band.getContext("2d");
    const img = ctx.createImageData(1, hh);
    const c = this.colors;
    const range = this.inertia ? curvatureRange(this.inertia) : [0, 0];
    for (let y = 0; y < hh; y++) {
      const phi = PI - ((y + 0.5) / hh) * TAU;
      const k = this.inertia ? curvature(this.inertia, phi) : 0;
      const [r, g, b] = curvatureColor(k, range, c);
      img.data.set([r, g, b, 255], 4 * y);
    }
    ctx.putImageData(img, 0, 0);
    this.band = { canvas: band, w, h: hh };
  }

  draw() {
    const ctx = this.canvas.getContext("2d");
    const { width: w, height: hh } = this.canvas;
    if (!this.band || this.band.h !== hh) this.drawBand();
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(this.band.canvas, 0, 0, w, hh);
    // The trail, older parts fainter, cut at the seam.
    const n = this.trail.length;
    if (n < 2) return;
    const sx = w / TAU;
    const sy = hh / TAU;
    const X = (t) => (t + PI) * sx;
    const Y = (p) => (PI - p) * sy;
    const dpr = window.devicePixelRatio || 1;
    ctx.lineWidth = 2 * dpr;
    ctx.lineCap = "round";
    ctx.strokeStyle = this.colors.trail;
    const buckets = 6;
    for (let b = 0; b < buckets; b++) {
      const from = Math.floor((b * (n - 1)) / buckets);
      const to = Math.floor(((b + 1) * (n - 1)) / buckets);
      ctx.globalAlpha = 0.25 + (0.75 * (b + 1)) / buckets;
      ctx.beginPath();
      for (let k = from; k < to; k++) {
        const at = this.trail.get(k, 0);
        const ap = this.trail.get(k, 1);
        const bt = this.trail.get(k + 1, 0);
        const bp = this.trail.get(k + 1, 1);
        if (Number.isNaN(at) || Number.isNaN(bt)) continue;
        const wt = wrapPi(at);
        const wp = wrapPi(ap);
        const et = wt + (bt - at);
        const ep = wp + (bp - ap);
        if (et > -PI && et <= PI && ep > -PI && ep <= PI) {
          ctx.moveTo(X(wt), Y(wp));
          ctx.lineTo(X(et), Y(ep));
        } else {
          for (const piece of splitAtSeams([[at, ap], [bt, bp]])) {
            ctx.moveTo(X(piece[0][0]), Y(piece[0][1]));
            for (const [t, p] of piece.slice(1)) ctx.lineTo(X(t), Y(p));
          }
        }
      }
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }
}

/** SVG path data of polylines in chart coordinates. */
function pathData(pieces) {
  return pieces
    .filter((p) => p.length > 1)
    .map((p) => "M" + p.map(([t, q]) => `${t.toFixed(5)} ${q.toFixed(5)}`).join(" L"))
    .join(" ");
}
