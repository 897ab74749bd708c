// New-session presets from the article ("Dynamics and control on the torus", Osborne, Hicks,
// Fuentes, IEEE Control Systems Magazine 2008). Figure 10's inertia (iz 2, jx 1, jy 4, jz 2)
// unless said otherwise.

const FIG10 = { iz: 2, jx: 1, jy: 4, jz: 2 };
const TIGHT = { method: "dopri5", dt: 0.01, rtol: 1e-10, atol: 1e-12 };

export const PRESETS = [
  {
    key: "fig10-parallel",
    title: "Figure 10: parallel",
    about:
      "Free motion along the unstable parallel phi = pi/2 (a = a_min). The article's 0.8164 is sqrt(2/3) to four digits; the exact value keeps E = 1.",
    body: {
      name: "Figure 10 parallel geodesic",
      inertia: FIG10,
      initial: { theta: 0, phi: Math.PI / 2, theta_dot: Math.sqrt(2 / 3), phi_dot: 0 },
      integrator: TIGHT,
    },
  },
  {
    key: "fig10-asymptotic",
    title: "Figure 10: asymptotic",
    about:
      "Free motion that approaches the unstable parallel phi = pi/2. The article's (0.6123, 0.3535) is just inside the separatrix; the exact condition c^2/(2E) = a_min gives theta_dot = sqrt(3/8), phi_dot = sqrt(1/8).",
    body: {
      name: "Figure 10 asymptotic geodesic",
      inertia: FIG10,
      initial: { theta: 0, phi: 0, theta_dot: Math.sqrt(3 / 8), phi_dot: Math.sqrt(1 / 8) },
      integrator: TIGHT,
    },
  },
  {
    key: "fig10-bound",
    title: "Figure 10: bound",
    about: "Free motion oscillating between two turning parallels around phi = 0, the article's (0, 1, 0.7794, 0).",
    body: {
      name: "Figure 10 bound geodesic",
      inertia: FIG10,
      initial: { theta: 0, phi: 1, theta_dot: 0.7794, phi_dot: 0 },
      integrator: TIGHT,
    },
  },
  {
    key: "fig17-waypoints",
    title: "Figure 17: geometric PD waypoints",
    about:
      "Setpoint-to-setpoint maneuver: the geometric PD (a spring-damper along geodesics, beta = 4, alpha = 4) moves between held setpoints along minimal geodesics, away from each setpoint's cut locus.",
    body: {
      name: "Figure 17 setpoint-to-setpoint",
      inertia: FIG10,
      integrator: { method: "dopri5", dt: 0.01, rtol: 1e-8, atol: 1e-10 },
      controller: { type: "geometric_pd", beta: 4, alpha: 4 },
      reference: {
        type: "waypoints",
        points: [
          { theta: 1.0, phi: 0.5, hold: 6 },
          { theta: 2.5, phi: -0.8, hold: 6 },
          { theta: -2.2, phi: 1.2, hold: 6 },
          { theta: -0.5, phi: -1.0, hold: 6 },
          { theta: 0, phi: 0, hold: 6 },
        ],
      },
    },
  },
  {
    key: "pointing",
    title: "Pointing at a direction",
    about:
      "The gravity-like pointing law (35)-(37): a virtual field pulls the line of sight toward azimuth 1.2, elevation 0.6 (kp = 4, kd = 3).",
    body: {
      name: "Pointing toward a direction",
      inertia: FIG10,
      initial: { theta: -2.0, phi: -0.5 },
      integrator: { method: "dopri5", dt: 0.01 },
      controller: { type: "pointing", kp: 4, kd: [3, 3] },
      reference: { type: "direction", azimuth: 1.2, elevation: 0.6 },
    },
  },
  {
    key: "augmented-pd-sinusoid",
    title: "Augmented PD tracking a sinusoid",
    about: "Theorem 1's augmented PD (k = 4, kd = 3) with covariant feedforward, tracking a sinusoid in both angles.",
    body: {
      name: "Augmented PD sinusoid",
      inertia: FIG10,
      integrator: { method: "dopri5", dt: 0.01 },
      controller: { type: "augmented_pd", k: 4, kd: [3, 3] },
      reference: {
        type: "sinusoid",
        center: { theta: 0, phi: 0 },
        amplitude: { theta: 1.5, phi: 0.6 },
        frequency_hz: { theta: 0.1, phi: 0.2 },
        phase: { theta: 0, phi: 0 },
      },
    },
  },
  {
    key: "pid-unwrapped",
    title: "Unwrapped PID: the long way round",
    about:
      "The 'circular corridor' pathology: a PID on the raw angle difference goes 5.6 rad the long way from theta = 2.8 to -2.8 instead of 0.68 rad across the seam.",
    body: {
      name: "Unwrapped PID, the long way round",
      inertia: FIG10,
      initial: { theta: 2.8, phi: 0 },
      integrator: { method: "rk4", dt: 0.002 },
      controller: { type: "pid", kp: [4, 4], ki: [0, 0], kd: [4, 4], unwrapped: true },
      reference: { type: "setpoint", theta: -2.8, phi: 0.3 },
    },
  },
  {
    key: "cut-locus-arc",
    title: "Anisotropic: the extra cut-locus arc",
    about:
      "A strongly anisotropic inertia (iz 0.3, jx 0.2, jy 1.5, jz 5), whose cut loci have a reflected-parallel arc besides the two rings; geometric PD to a setpoint.",
    body: {
      name: "Anisotropic geometric PD",
      inertia: { iz: 0.3, jx: 0.2, jy: 1.5, jz: 5.0 },
      initial: { theta: -2.0, phi: 2.0 },
      integrator: { method: "dopri5", dt: 0.01, rtol: 1e-8, atol: 1e-10 },
      controller: { type: "geometric_pd", beta: 2, alpha: 3 },
      reference: { type: "setpoint", theta: 0.4, phi: 0.3 },
    },
  },
];

/** Inertia presets of the geometry playground. */
export const INERTIA_PRESETS = [
  { key: "fig10", title: "Figure 10", inertia: FIG10 },
  { key: "flat", title: "Flat (jz = jx)", inertia: { iz: 2, jx: 1, jy: 4, jz: 1 } },
  { key: "anisotropic", title: "Anisotropic (extra arc)", inertia: { iz: 0.3, jx: 0.2, jy: 1.5, jz: 5.0 } },
  { key: "rigid", title: "A rigid body", inertia: { iz: 1.0, jx: 0.4, jy: 0.7, jz: 0.9 } },
];
