// The configuration space drawn as a torus in space: theta around the vertical axis, phi
// around the tube (phi = 0 on the outer equator), coloured by the Gaussian curvature K(phi)
// of the kinetic-energy metric (the embedding is only a picture: its own curvature is not
// the metric's). On it: the trail, the state, the reference, the minimal geodesics and the
// cut locus, as on the flat chart.

import {
  BufferAttribute,
  BufferGeometry,
  Color,
  Float32BufferAttribute,
  Group,
  Line,
  LineBasicMaterial,
  Mesh,
  MeshLambertMaterial,
  SphereGeometry,
} from "../vendor/three/three.min.js";
import { View3D } from "./view3d.js";
import { colors, curvatureColor, onThemeChange } from "./theme.js";
import { curvature, curvatureRange, unwrapSequence, wrapPi } from "./model.js";

const R = 2.0; // major radius
const r = 0.8; // tube radius
const LIFT = 1.015; // curves float just above the surface

/** The embedding of (theta, phi), at a fraction `lift` of the tube radius. */
export function torusPoint(theta, phi, lift = LIFT) {
  const rr = r * lift;
  const w = R + rr * Math.cos(phi);
  return [w * Math.cos(theta), w * Math.sin(theta), rr * Math.sin(phi)];
}

export class TorusView {
  constructor(host, { trailCapacity = 2400 } = {}) {
    this.view = new View3D(host, { eye: [0, -7.4, 6.0] });
    this.capacity = trailCapacity;
    if (!this.view.ok) return;
    const c = colors();
    this.c = c;
    this.surfaceGeo = this.buildSurface();
    this.surface = new Mesh(
      this.surfaceGeo,
      new MeshLambertMaterial({ vertexColors: true }),
    );
    this.view.scene.add(this.surface);

    this.trailPos = new Float32Array(3 * trailCapacity);
    const tg = new BufferGeometry();
    tg.setAttribute("position", new BufferAttribute(this.trailPos, 3));
    tg.setDrawRange(0, 0);
    this.trail = new Line(tg, new LineBasicMaterial({ color: new Color(c.trail) }));
    this.trail.frustumCulled = false;
    this.view.scene.add(this.trail);

    const dot = (color, size) =>
      new Mesh(new SphereGeometry(size, 16, 12), new LineBasicMaterial({ color: new Color(color) }));
    this.stateDot = dot(c.state, 0.1);
    this.refDot = dot(c.reference, 0.12);
    this.refDot.visible = false;
    this.stateDot.visible = false;
    this.view.scene.add(this.stateDot, this.refDot);
    this.geodesics = new Group();
    this.cut = new Group();
    this.marks = new Group();
    this.view.scene.add(this.geodesics, this.cut, this.marks);
    onThemeChange((cc) => this.recolor(cc));
  }

  buildSurface() {
    const nu = 128;
    const nv = 64;
    const pos = [];
    const idx = [];
    for (let j = 0; j <= nv; j++) {
      const phi = -Math.PI + (2 * Math.PI * j) / nv;
      for (let i = 0; i <= nu; i++) {
        const theta = -Math.PI + (2 * Math.PI * i) / nu;
        pos.push(...torusPoint(theta, phi, 1));
      }
    }
    for (let j = 0; j < nv; j++) {
      for (let i = 0; i < nu; i++) {
        const a = j * (nu + 1) + i;
        const b = a + nu + 1;
        idx.push(a, b, a + 1, b, b + 1, a + 1);
      }
    }
    const g = new BufferGeometry();
    g.setAttribute("position", new Float32BufferAttribute(pos, 3));
    g.setAttribute("color", new Float32BufferAttribute(new Float32Array(pos.length), 3));
    g.setIndex(idx);
    g.computeVertexNormals();
    this.grid = { nu, nv };
    return g;
  }

  /** Colour the surface by K(phi) of this inertia. */
  setInertia(inertia) {
    this.inertia = inertia;
    if (!this.view.ok) return;
    const { nu, nv } = this.grid;
    const col = this.surfaceGeo.getAttribute("color");
    const range = curvatureRange(inertia);
    for (let j = 0; j <= nv; j++) {
      const phi = -Math.PI + (2 * Math.PI * j) / nv;
      const [rr, gg, bb] = curvatureColor(curvature(inertia, phi), range, this.c);
      const color = new Color(`rgb(${rr},${gg},${bb})`);
      for (let i = 0; i <= nu; i++) col.setXYZ(j * (nu + 1) + i, color.r, color.g, color.b);
    }
    col.needsUpdate = true;
    this.view.invalidate();
  }

  recolor(c) {
    this.c = c;
    if (this.inertia) this.setInertia(this.inertia);
    this.trail.material.color.set(c.trail);
    this.stateDot.material.color.set(c.state);
    this.refDot.material.color.set(c.reference);
    for (const l of this.geodesics.children) l.material.color.set(c.geodesic);
    for (const l of this.cut.children) l.material.color.set(c.cut);
    this.view.invalidate();
  }

  /** Redraw the trail from a ring of [theta, phi] rows (any lift: the torus has no seam). */
  setTrail(ring) {
    if (!this.view.ok) return;
    const n = Math.min(ring.length, this.capacity);
    const from = ring.length - n;
    for (let k = 0; k < n; k++) {
      const [x, y, z] = torusPoint(ring.get(from + k, 0), ring.get(from + k, 1));
      this.trailPos[3 * k] = x;
      this.trailPos[3 * k + 1] = y;
      this.trailPos[3 * k + 2] = z;
    }
    this.trail.geometry.setDrawRange(0, n);
    this.trail.geometry.getAttribute("position").needsUpdate = true;
    this.view.invalidate();
  }

  setState(q) {
    if (!this.view.ok || !q) return;
    this.stateDot.visible = true;
    this.stateDot.position.set(...torusPoint(q.theta, q.phi, 1.03));
    this.view.invalidate();
  }

  setReference(q) {
    if (!this.view.ok) return;
    this.refDot.visible = !!q;
    if (q) this.refDot.position.set(...torusPoint(q.theta, q.phi, 1.03));
    this.view.invalidate();
  }

  /** Markers [{theta, phi, cls}] with colours from the palette by cls. */
  setMarkers(markers) {
    if (!this.view.ok) return;
    this.marks.clear();
    for (const m of markers || []) {
      const color = m.cls === "mark-q" ? this.c.point2 : m.cls === "mark-inj" ? this.c.cut : this.c.reference;
      const s = new Mesh(new SphereGeometry(0.085, 16, 12), new LineBasicMaterial({ color: new Color(color) }));
      s.position.set(...torusPoint(m.theta, m.phi, 1.03));
      this.marks.add(s);
    }
    this.view.invalidate();
  }

  polyline(points, color) {
    const pos = [];
    for (const [t, p] of points) pos.push(...torusPoint(t, p, 1.02));
    const g = new BufferGeometry().setAttribute("position", new Float32BufferAttribute(pos, 3));
    return new Line(g, new LineBasicMaterial({ color: new Color(color) }));
  }

  setGeodesics(paths) {
    if (!this.view.ok) return;
    disposeAll(this.geodesics);
    for (const path of paths || []) {
      this.geodesics.add(this.polyline(path.map((p) => [p.theta, p.phi]), this.c.geodesic));
    }
    this.view.invalidate();
  }

  setCutLocus(branches) {
    if (!this.view.ok) return;
    disposeAll(this.cut);
    for (const b of branches || []) {
      let pts = unwrapSequence(b.points.map((p) => [p.theta, p.phi]));
      if ((b.kind === "antipodal_meridian" || b.kind === "antipodal_parallel") && pts.length > 2) {
        const [t0, p0] = pts[0];
        const [tl, pl] = pts[pts.length - 1];
        pts = pts.concat([[tl + wrapPi(t0 - tl), pl + wrapPi(p0 - pl)]]);
      }
      this.cut.add(this.polyline(pts, this.c.cut));
    }
    this.view.invalidate();
  }
}

function disposeAll(group) {
  for (const o of group.children) {
    o.geometry.dispose();
    o.material.dispose();
  }
  group.clear();
}
