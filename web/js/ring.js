// Fixed-capacity ring buffers: the viewer's memory stays bounded however long a stream runs.

/** Rows of `columns` numbers, at most `capacity` of them; the oldest is overwritten. */
export class Ring {
  constructor(capacity, columns) {
    this.capacity = capacity;
    this.columns = columns;
    this.data = Array.from({ length: columns }, () => new Float64Array(capacity));
    this.start = 0;
    this.length = 0;
  }

  clear() {
    this.start = 0;
    this.length = 0;
  }

  /** Append a row (NaN marks a gap). */
  push(row) {
    let i;
    if (this.length < this.capacity) {
      i = (this.start + this.length) % this.capacity;
      this.length += 1;
    } else {
      i = this.start;
      this.start = (this.start + 1) % this.capacity;
    }
    for (let c = 0; c < this.columns; c++) this.data[c][i] = row[c];
  }

  /** Value of column c in row k (0 = oldest). */
  get(k, c) {
    return this.data[c][(this.start + k) % this.capacity];
  }

  /** The newest value of column c, or NaN when empty. */
  last(c) {
    return this.length ? this.get(this.length - 1, c) : NaN;
  }

  /** Index of the first row whose column 0 is >= x (binary search; column 0 must be sorted). */
  lowerBound(x) {
    let lo = 0;
    let hi = this.length;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (this.get(mid, 0) < x) lo = mid + 1;
      else hi = mid;
    }
    return lo;
  }

  /** Drop rows whose column 0 is >= x (a time series going back, e.g. after a restore). */
  truncateFrom(x) {
    this.length = this.lowerBound(x);
  }

  /**
   * Rows from..length as plain arrays per column, NaN as null (what uPlot draws as a gap).
   */
  columnsFrom(from = 0) {
    const n = Math.max(0, this.length - from);
    const out = [];
    for (let c = 0; c < this.columns; c++) {
      const col = new Array(n);
      const d = this.data[c];
      for (let k = 0; k < n; k++) {
        const v = d[(this.start + from + k) % this.capacity];
        col[k] = Number.isNaN(v) ? null : v;
      }
      out.push(col);
    }
    return out;
  }
}
