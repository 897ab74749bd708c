// Colours come from the stylesheet's custom properties (css/app.css), which follow the
// system's light or dark preference; canvases and 3D scenes read them here and redraw when the
// preference changes.

const listeners = new Set();
const media = window.matchMedia("(prefers-color-scheme: dark)");
media.addEventListener("change", () => {
  for (const f of listeners) f(colors());
});

/** Call f(colors) whenever the colour scheme changes. */
export function onThemeChange(f) {
  listeners.add(f);
  return () => listeners.delete(f);
}

export function isDark() {
  return media.matches;
}

/** The palette, as CSS colour strings. */
export function colors() {
  const s = getComputedStyle(document.documentElement);
  const v = (name) => s.getPropertyValue(name).trim();
  return {
    bg: v("--bg"),
    panel: v("--panel"),
    fg: v("--fg"),
    muted: v("--muted"),
    grid: v("--grid"),
    accent: v("--accent"),
    state: v("--c-state"),
    trail: v("--c-trail"),
    reference: v("--c-reference"),
    geodesic: v("--c-geodesic"),
    cut: v("--c-cut"),
    theta: v("--c-theta"),
    phi: v("--c-phi"),
    theta2: v("--c-theta-ref"),
    phi2: v("--c-phi-ref"),
    norm: v("--c-norm"),
    limit: v("--c-limit"),
    kPos: v("--c-k-pos"),
    kNeg: v("--c-k-neg"),
    kZero: v("--c-k-zero"),
    point2: v("--c-point-q"),
  };
}

/** Parse "#rrggbb" (the palette's form) into [r, g, b] in 0..255. */
export function rgb(hex) {
  const m = /^#?([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})$/i.exec(hex.trim());
  if (!m) return [128, 128, 128];
  return [parseInt(m[1], 16), parseInt(m[2], 16), parseInt(m[3], 16)];
}

/**
 * The colour of curvature k on a diverging scale: kNeg at kMin (< 0), kZero at 0, kPos at kMax
 * (> 0), each side scaled to its own extreme so both show however unequal they are.
 * Returns [r, g, b].
 */
export function curvatureColor(k, [kMin, kMax], c) {
  const t = k >= 0 ? (kMax > 0 ? Math.min(1, k / kMax) : 0) : kMin < 0 ? -Math.min(1, k / kMin) : 0;
  const zero = rgb(c.kZero);
  const end = rgb(t >= 0 ? c.kPos : c.kNeg);
  const a = Math.abs(t);
  return zero.map((z, i) => Math.round(z + (end[i] - z) * a));
}
