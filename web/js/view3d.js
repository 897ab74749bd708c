// A three.js view in a host element: renderer, scene, camera with orbit and zoom (mouse,
// touch, and the arrow keys when focused), rendered only when something changed. Without WebGL
// the host says so and the rest of the page keeps working.

import {
  AmbientLight,
  Color,
  DirectionalLight,
  PerspectiveCamera,
  Scene,
  SRGBColorSpace,
  Vector3,
  WebGLRenderer,
  OrbitControls,
} from "../vendor/three/three.min.js";
import { h } from "./dom.js";
import { colors, onThemeChange } from "./theme.js";

/** Most renders per second of a view when WebGL runs in software. */
const SOFTWARE_FPS = 10;

/** Whether WebGL runs in software here (asked once, of a throwaway context). */
const SOFTWARE = (() => {
  try {
    const gl = document.createElement("canvas").getContext("webgl2");
    if (!gl) return false;
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    gl.getExtension("WEBGL_lose_context")?.loseContext();
    return /swiftshader|llvmpipe|software|softpipe/i.test(name);
  } catch {
    return false;
  }
})();

export class View3D {
  /**
   * @param {HTMLElement} host
   * @param {object} o
   * @param {number[]} o.eye camera position (z is up, as in the model's base frame)
   * @param {number[]} [o.target]
   */
  constructor(host, { eye, target = [0, 0, 0] }) {
    this.host = host;
    this.dirty = true;
    this.frames = 0;
    try {
      this.renderer = new WebGLRenderer({ antialias: !SOFTWARE, powerPreference: "low-power" });
    } catch (e) {
      this.renderer = null;
      host.append(h("p", { class: "no-webgl" }, "3D view unavailable: this browser has no WebGL."));
      return;
    }
    this.renderer.outputColorSpace = SRGBColorSpace;
    this.renderer.setPixelRatio(Math.min(2, window.devicePixelRatio || 1));
    this.renderer.domElement.setAttribute("aria-hidden", "true");
    host.append(this.renderer.domElement);
    this.scene = new Scene();
    this.scene.background = new Color(colors().bg);
    onThemeChange((c) => {
      this.scene.background = new Color(c.bg);
      this.invalidate();
    });
    this.camera = new PerspectiveCamera(40, 1, 0.05, 100);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(...eye);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.set(...target);
    this.controls.enableDamping = false;
    this.controls.listenToKeyEvents(host);
    this.controls.addEventListener("change", () => this.invalidate());
    this.controls.update();
    this.scene.add(new AmbientLight(0xffffff, 1.2));
    const sun = new DirectionalLight(0xffffff, 2.0);
    sun.position.set(3, -4, 6);
    this.scene.add(sun);
    new ResizeObserver(() => this.resize()).observe(host);
    this.resize();
    // A software WebGL (no GPU) pays for every frame on the CPU: no multisampling, and at
    // most SOFTWARE_FPS renders a second, so the stream, the chart and the plots keep their
    // full rate.
    this.software = SOFTWARE;
    this.minInterval = this.software ? 1000 / SOFTWARE_FPS : 0; // ms between renders
    this.lastRender = 0;
    this.onScreen = true;
    new IntersectionObserver((entries) => {
      this.onScreen = entries.some((e) => e.isIntersecting);
      if (this.onScreen) this.invalidate();
    }).observe(host);
    const loop = (now) => {
      if (this.dirty && now - this.lastRender >= this.minInterval && this.visible()) {
        this.dirty = false;
        this.lastRender = now;
        this.renderer.render(this.scene, this.camera);
        this.frames += 1;
      }
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  get ok() {
    return this.renderer !== null;
  }

  visible() {
    return this.onScreen && this.host.offsetParent !== null;
  }

  invalidate() {
    this.dirty = true;
  }

  resize() {
    if (!this.renderer) return;
    const w = Math.max(1, this.host.clientWidth);
    const hh = Math.max(1, this.host.clientHeight);
    this.renderer.setSize(w, hh, true);
    this.camera.aspect = w / hh;
    this.camera.updateProjectionMatrix();
    this.invalidate();
  }

  /** Reset the camera to look from `eye`. */
  look(eye) {
    this.camera.position.copy(new Vector3(...eye));
    this.controls.update();
    this.invalidate();
  }
}
