// The few closed-form quantities of the double-gimbal model the viewer draws without asking the
// server (docs/theory.md sections 1-4): the outer-axis inertia a(phi), the Gaussian curvature
// K(phi), the line of sight, and angle wrapping. Everything else (geodesics, cut locus,
// injectivity radius, the simulation) comes from the server.

export const PI = Math.PI;
export const TAU = 2 * Math.PI;

/** x wrapped to (-pi, pi]. */
export function wrapPi(x) {
  let y = x - TAU * Math.floor((x + PI) / TAU);
  // floor maps x = pi to -pi: keep the half-open interval (-pi, pi].
  if (y <= -PI) y += TAU;
  return y;
}

/** a(phi) = iz + jz cos^2 phi + jx sin^2 phi (docs/theory.md (7)). */
export function outerInertia(i, phi) {
  const c = Math.cos(phi);
  const s = Math.sin(phi);
  return i.iz + i.jz * c * c + i.jx * s * s;
}

/**
 * Gaussian curvature K(phi) = (1 - a_min a_max / a(phi)^2) / jy, 1/(kg m^2): positive near the
 * a_max parallels, negative near the a_min ones, 0 everywhere when jz = jx (flat).
 */
export function curvature(i, phi) {
  const aMin = i.iz + Math.min(i.jx, i.jz);
  const aMax = i.iz + Math.max(i.jx, i.jz);
  const a = outerInertia(i, phi);
  return (1 - (aMin * aMax) / (a * a)) / i.jy;
}

/** The extreme curvatures [K_min, K_max] (attained on the critical parallels). */
export function curvatureRange(i) {
  const k0 = curvature(i, 0);
  const k1 = curvature(i, PI / 2);
  return [Math.min(k0, k1), Math.max(k0, k1)];
}

/** Line of sight (cos phi cos theta, cos phi sin theta, sin phi) in the base frame. */
export function lineOfSight(theta, phi) {
  return [Math.cos(phi) * Math.cos(theta), Math.cos(phi) * Math.sin(theta), Math.sin(phi)];
}

/** The geometry endpoints take each inertia parameter in [1e-2, 1e2]. */
export function inGeometryRange(i) {
  return [i.iz, i.jx, i.jy, i.jz].every((x) => x >= 1e-2 && x <= 1e2);
}

/**
 * Split a polyline given in continuous (unwrapped) angles into pieces that each lie in the
 * chart (-pi, pi]^2: where a segment crosses the seam it is cut at the edge and continues from
 * the opposite edge, so no line is drawn across the chart. Returns arrays of [theta, phi].
 */
export function splitAtSeams(points) {
  const pieces = [];
  if (points.length === 0) return pieces;
  // Offset (multiples of 2 pi) that brings the current point into the chart.
  let [t0, p0] = points[0];
  let ot = wrapPi(t0) - t0;
  let op = wrapPi(p0) - p0;
  let piece = [[t0 + ot, p0 + op]];
  for (let k = 1; k < points.length; k++) {
    let [ax, ay] = [points[k - 1][0] + ot, points[k - 1][1] + op];
    const bx0 = points[k][0];
    const by0 = points[k][1];
    // Walk the segment a -> b, cutting at each edge it leaves through.
    for (let guard = 0; guard < 8; guard++) {
      const bx = bx0 + ot;
      const by = by0 + op;
      const out = edgeExit(ax, ay, bx, by);
      if (!out) {
        piece.push([bx, by]);
        break;
      }
      const [s, axis, dir] = out;
      const cx = ax + s * (bx - ax);
      const cy = ay + s * (by - ay);
      piece.push(axis === 0 ? [dir * PI, cy] : [cx, dir * PI]);
      pieces.push(piece);
      if (axis === 0) ot -= dir * TAU;
      else op -= dir * TAU;
      [ax, ay] = axis === 0 ? [-dir * PI, cy] : [cx, -dir * PI];
      piece = [[ax, ay]];
    }
  }
  if (piece.length > 1) pieces.push(piece);
  return pieces;
}

/** Where segment a -> b first leaves [-pi, pi]^2: [parameter, axis, +1 | -1], or null. */
function edgeExit(ax, ay, bx, by) {
  let best = null;
  const consider = (a, b, axis) => {
    if (b > PI && b !== a) {
      const s = (PI - a) / (b - a);
      if (s >= 0 && s <= 1 && (!best || s < best[0])) best = [s, axis, 1];
    } else if (b < -PI && b !== a) {
      const s = (-PI - a) / (b - a);
      if (s >= 0 && s <= 1 && (!best || s < best[0])) best = [s, axis, -1];
    }
  };
  consider(ax, bx, 0);
  consider(ay, by, 1);
  return best;
}

/**
 * Unwrap a sequence of wrapped angle pairs (each step taken as the shortest difference), for
 * point lists such as cut-locus branches, so splitAtSeams can draw them.
 */
export function unwrapSequence(points) {
  const out = [];
  let prev = null;
  for (const [t, p] of points) {
    if (!prev) {
      prev = [wrapPi(t), wrapPi(p)];
    } else {
      prev = [prev[0] + wrapPi(t - prev[0]), prev[1] + wrapPi(p - prev[1])];
    }
    out.push(prev);
  }
  return out;
}
