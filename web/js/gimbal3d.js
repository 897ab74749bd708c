// The 3D gimbal: a fixed base, the outer gimbal (a yoke turning about the vertical axis by
// theta), the inner gimbal (the payload, turning about the yoke's horizontal axis by phi) with
// its line-of-sight arrow, and the target direction of the reference as a second arrow. The
// base frame is the model's: z up, theta = 0 along x, LOS = (cos phi cos theta,
// cos phi sin theta, sin phi) (docs/theory.md section 1).

import {
  BoxGeometry,
  ConeGeometry,
  BufferGeometry,
  Color,
  CylinderGeometry,
  Float32BufferAttribute,
  Group,
  Line,
  LineBasicMaterial,
  Mesh,
  MeshLambertMaterial,
  TorusGeometry,
  Vector3,
} from "../vendor/three/three.min.js";
import { View3D } from "./view3d.js";
import { colors, onThemeChange } from "./theme.js";
import { lineOfSight } from "./model.js";

const ARROW = 2.1;

/** A solid arrow along +x from the origin (a shaft and a head), recolourable and turnable. */
function arrow(color, length) {
  const mat = new MeshLambertMaterial({ color: new Color(color) });
  const g = new Group();
  const head = 0.28;
  const shaft = new Mesh(new CylinderGeometry(0.035, 0.035, length - head, 12), mat);
  shaft.rotation.z = -Math.PI / 2;
  shaft.position.x = (length - head) / 2;
  const cone = new Mesh(new ConeGeometry(0.11, head, 20), mat);
  cone.rotation.z = -Math.PI / 2;
  cone.position.x = length - head / 2;
  g.add(shaft, cone);
  return {
    group: g,
    setColor: (c) => mat.color.set(c),
    setDirection: (v) => g.quaternion.setFromUnitVectors(new Vector3(1, 0, 0), v.clone().normalize()),
  };
}

export class GimbalView {
  constructor(host) {
    this.view = new View3D(host, { eye: [4.1, -4.9, 2.9], target: [0, 0, 0] });
    if (!this.view.ok) return;
    const scene = this.view.scene;
    const c = colors();
    this.mats = {
      base: new MeshLambertMaterial({ color: 0x777777 }),
      outer: new MeshLambertMaterial({ color: new Color(c.theta) }),
      inner: new MeshLambertMaterial({ color: new Color(c.phi) }),
      lens: new MeshLambertMaterial({ color: 0x222222 }),
      ring: new MeshLambertMaterial({ color: new Color(c.phi) }),
    };

    // Base: pedestal and post, with a mark along theta = 0.
    const base = new Group();
    const foot = new Mesh(new CylinderGeometry(0.75, 0.85, 0.22, 48), this.mats.base);
    foot.rotation.x = Math.PI / 2;
    foot.position.z = -1.45;
    const post = new Mesh(new CylinderGeometry(0.16, 0.16, 0.4, 24), this.mats.base);
    post.rotation.x = Math.PI / 2;
    post.position.z = -1.15;
    base.add(foot, post);
    this.zeroMark = new Line(
      new BufferGeometry().setAttribute("position", new Float32BufferAttribute([0.85, 0, -1.34, 1.5, 0, -1.34], 3)),
      new LineBasicMaterial({ color: new Color(c.muted) }),
    );
    base.add(this.zeroMark);
    scene.add(base);

    // Outer gimbal: turntable and yoke, turning about z by theta.
    this.outer = new Group();
    const table = new Mesh(new CylinderGeometry(0.55, 0.55, 0.1, 48), this.mats.outer);
    table.rotation.x = Math.PI / 2;
    table.position.z = -0.92;
    const bar = new Mesh(new BoxGeometry(0.22, 2.3, 0.14), this.mats.outer);
    bar.position.z = -0.92;
    const armGeo = new BoxGeometry(0.18, 0.14, 1.05);
    const arm1 = new Mesh(armGeo, this.mats.outer);
    arm1.position.set(0, 1.08, -0.42);
    const arm2 = new Mesh(armGeo, this.mats.outer);
    arm2.position.set(0, -1.08, -0.42);
    this.outer.add(table, bar, arm1, arm2);
    scene.add(this.outer);

    // Inner gimbal: ring, axle and payload tube, turning about the yoke's y axis by phi.
    this.inner = new Group();
    const ring = new Mesh(new TorusGeometry(0.78, 0.05, 12, 64), this.mats.ring);
    ring.rotation.x = Math.PI / 2; // in the x-z plane, around the elevation axis
    const axle = new Mesh(new CylinderGeometry(0.06, 0.06, 2.1, 16), this.mats.base);
    const tube = new Mesh(new CylinderGeometry(0.3, 0.3, 1.3, 32), this.mats.inner);
    tube.rotation.z = -Math.PI / 2; // along x
    const lens = new Mesh(new CylinderGeometry(0.24, 0.24, 0.04, 32), this.mats.lens);
    lens.rotation.z = -Math.PI / 2;
    lens.position.x = 0.66;
    this.los = arrow(c.state, ARROW);
    this.inner.add(ring, axle, tube, lens, this.los.group);
    this.outer.add(this.inner);

    this.target = arrow(c.reference, ARROW * 1.05);
    this.target.group.visible = false;
    scene.add(this.target.group);

    onThemeChange((cc) => this.recolor(cc));
  }

  recolor(c) {
    this.mats.outer.color.set(c.theta);
    this.mats.inner.color.set(c.phi);
    this.mats.ring.color.set(c.phi);
    this.los.setColor(c.state);
    this.target.setColor(c.reference);
    this.view.invalidate();
  }

  /** Show the configuration (theta, phi). */
  setState(theta, phi) {
    if (!this.view.ok) return;
    this.outer.rotation.z = theta;
    // A rotation by -phi about y takes the payload's x axis to (cos phi, 0, sin phi).
    this.inner.rotation.y = -phi;
    this.view.invalidate();
  }

  /** Show the target line of sight of a reference configuration (null: none). */
  setTarget(q) {
    if (!this.view.ok) return;
    if (!q) {
      this.target.group.visible = false;
    } else {
      const [x, y, z] = lineOfSight(q.theta, q.phi);
      this.target.setDirection(new Vector3(x, y, z));
      this.target.group.visible = true;
    }
    this.view.invalidate();
  }
}
