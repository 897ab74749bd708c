// Number formatting for labels and readouts.

/** A number with `digits` significant figures, or "–" for missing values. */
export function num(x, digits = 4) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a >= 1e5 || a < 1e-3) return x.toExponential(digits - 1);
  return Number(x.toPrecision(digits)).toString();
}

/** Fixed decimals (the simulated time, rates). */
export function fixed(x, decimals = 3) {
  if (x === null || x === undefined || Number.isNaN(x)) return "–";
  return x.toFixed(decimals);
}

/** An angle in radians with 3 decimals. */
export function rad(x) {
  return fixed(x, 3);
}
