// Time plots (uPlot) over bounded ring buffers: a scrolling window that follows the newest
// sample, frozen by the page's pause button or by a drag-zoom (double-click follows again).
// Angle series are wrapped to (-pi, pi] and broken where they wrap, as on the chart.

import uPlot from "../vendor/uplot/uplot.min.js";
import { h } from "./dom.js";
import { Ring } from "./ring.js";
import { colors, onThemeChange } from "./theme.js";
import { num } from "./format.js";
import { PI } from "./model.js";

const SYNC = uPlot.sync("gimbald");

export class TimePlot {
  /**
   * @param {HTMLElement} host
   * @param {object} o
   * @param {string} o.testid data-testid of the plot's element
   * @param {string} o.title
   * @param {string} o.unit y-axis label
   * @param {{label: string, color: string, dash?: number[]}[]} o.series colour = palette key
   * @param {boolean} [o.wrapped] the series are angles wrapped to (-pi, pi]
   * @param {() => number[]|null} [o.limits] draw each +-limit as a dashed line (torque limits)
   * @param {number} [o.capacity] most rows kept
   */
  constructor(host, o) {
    this.o = o;
    this.ring = new Ring(o.capacity || 4800, o.series.length + 1);
    this.window = 20;
    this.follow = true;
    this.onFollowChange = () => {};
    this.prev = null;
    this.el = h("figure", { class: "plot", testid: o.testid, "data-points": "0" });
    this.el.append(h("figcaption", {}, o.title));
    this.box = h("div", { class: "plot-box", role: "img", "aria-label": `${o.title} over simulated time` });
    this.el.append(this.box);
    host.append(this.el);
    this.make();
    new ResizeObserver(() => this.resize()).observe(this.box);
    onThemeChange(() => this.make());
  }

  make() {
    const c = colors();
    const data = this.plot ? this.plot.data : [[], ...this.o.series.map(() => [])];
    if (this.plot) this.plot.destroy();
    const axis = { stroke: c.muted, grid: { stroke: c.grid, width: 1 }, ticks: { stroke: c.grid } };
    const limits = () => (this.o.limits ? this.o.limits() || [] : []);
    const opts = {
      width: Math.max(200, this.box.clientWidth || 300),
      height: 170,
      scales: {
        x: { time: false },
        y: {
          range: (u, min, max) => {
            if (this.o.wrapped) return [-PI, PI];
            for (const l of limits()) {
              min = Math.min(min ?? -l, -l);
              max = Math.max(max ?? l, l);
            }
            if (min === null || max === null || !Number.isFinite(min)) return [-1, 1];
            if (min === max) return [min - 1, max + 1];
            const pad = 0.08 * (max - min);
            return [min - pad, max + pad];
          },
        },
      },
      series: [
        { label: "t (s)", value: (u, v) => (v === null ? "–" : v.toFixed(3)) },
        ...this.o.series.map((s) => ({
          label: s.label,
          stroke: c[s.color],
          width: 1.5,
          dash: s.dash,
          spanGaps: false,
          value: (u, v) => (v === null ? "–" : num(v, 4)),
        })),
      ],
      axes: [
        { ...axis, label: "t (s)", labelSize: 18, size: 34 },
        {
          ...axis,
          label: this.o.unit,
          labelSize: 18,
          size: 52,
          splits: this.o.wrapped ? () => [-PI, -PI / 2, 0, PI / 2, PI] : undefined,
          values: this.o.wrapped ? () => ["−π", "−π/2", "0", "π/2", "π"] : undefined,
        },
      ],
      legend: { live: true },
      cursor: { sync: { key: SYNC.key }, drag: { x: true, y: false, setScale: true } },
      hooks: {
        setSelect: [
          (u) => {
            if (u.select.width > 2) this.setFollow(false);
          },
        ],
        draw: [
          (u) => {
            const ls = limits();
            if (!ls.length) return;
            const ctx = u.ctx;
            ctx.save();
            ctx.strokeStyle = c.limit;
            ctx.setLineDash([6, 4]);
            ctx.lineWidth = 1.5 * (window.devicePixelRatio || 1);
            for (const y of ls.flatMap((l) => [l, -l])) {
              const py = u.valToPos(y, "y", true);
              ctx.beginPath();
              ctx.moveTo(u.bbox.left, py);
              ctx.lineTo(u.bbox.left + u.bbox.width, py);
              ctx.stroke();
            }
            ctx.restore();
          },
        ],
      },
    };
    this.plot = new uPlot(opts, data, this.box);
    this.plot.over.addEventListener("dblclick", () => this.setFollow(true));
    this.dirty = true;
  }

  resize() {
    if (!this.plot) return;
    const w = Math.max(200, this.box.clientWidth);
    if (w !== this.plot.width) this.plot.setSize({ width: w, height: 170 });
  }

  setFollow(f) {
    if (this.follow === f) return;
    this.follow = f;
    this.dirty = true;
    this.onFollowChange(f);
  }

  setWindow(seconds) {
    this.window = seconds;
    this.dirty = true;
  }

  clear() {
    this.ring.clear();
    this.prev = null;
    this.dirty = true;
  }

  /** Append a row; rows not after the newest are ignored (time only moves forward). */
  push(t, values) {
    const last = this.ring.last(0);
    if (this.ring.length && !(t > last)) return;
    if (this.o.wrapped && this.prev) {
      // Where an angle wraps, a gap row between the two samples breaks its line.
      let jumped = false;
      const gap = [0.5 * (last + t)];
      for (let k = 0; k < values.length; k++) {
        const a = this.prev[k];
        const b = values[k];
        const j = Math.abs(b - a) > PI;
        jumped ||= j;
        gap.push(j ? NaN : 0.5 * (a + b));
      }
      if (jumped) this.ring.push(gap);
    }
    this.prev = values;
    this.ring.push([t, ...values]);
    this.dirty = true;
  }

  get length() {
    return this.ring.length;
  }

  /** Draw if anything changed (the page calls this once per animation frame). */
  redraw() {
    if (!this.dirty || !this.follow) return;
    this.dirty = false;
    const tLast = this.ring.last(0);
    const from = Number.isNaN(tLast) ? 0 : this.ring.lowerBound(tLast - this.window);
    const data = this.ring.columnsFrom(from);
    this.plot.setData(data);
    // A full window ends at the newest sample; a shorter history starts at its left edge.
    const tFirst = data[0].length ? data[0][0] : 0;
    const x1 = Number.isNaN(tLast) ? 0 : tLast;
    const min = x1 - tFirst < this.window ? tFirst : x1 - this.window;
    this.plot.setScale("x", { min, max: min + this.window });
    this.el.setAttribute("data-points", String(this.ring.length));
  }
}
