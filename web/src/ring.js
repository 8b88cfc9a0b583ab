// Fixed-size ring buffers for the plots: memory is allocated once and never grows.
// No DOM, no socket.
//
//   const tbl = new RingTable(600, ["t", "v"]);
//   tbl.push([0.02, 0.5]);
//   tbl.column("v");   // Float64Array view, oldest first, no copy

/**
 * Columns of numbers with a fixed capacity. Each column is stored twice end to end (a "mirrored"
 * ring), so that the newest `count` samples are always one contiguous slice: views cost no copy.
 */
export class RingTable {
  /** @param {number} capacity rows kept @param {string[]} names column names */
  constructor(capacity, names) {
    this.capacity = capacity;
    this.names = names;
    this.index = Object.fromEntries(names.map((n, i) => [n, i]));
    this.cols = names.map(() => new Float64Array(2 * capacity));
    this.head = 0; // next write slot, in [0, capacity)
    this.count = 0;
    this.version = 0; // bumps on every change (redraw when it moved)
  }

  /** Append one row (values in the order of `names`); the oldest row drops out when full. */
  push(row) {
    const h = this.head, cap = this.capacity;
    for (let i = 0; i < this.cols.length; i++) {
      const x = row[i];
      const val = Number.isFinite(x) ? x : NaN;
      this.cols[i][h] = val;
      this.cols[i][h + cap] = val;
    }
    this.head = (h + 1) % cap;
    if (this.count < cap) this.count += 1;
    this.version += 1;
  }

  /** The column `name`, oldest first (a view into the buffer; valid until the next push). */
  column(name) {
    const start = this.count < this.capacity ? 0 : this.head;
    return this.cols[this.index[name]].subarray(start, start + this.count);
  }

  /** The newest value of `name`, or NaN when empty. */
  last(name) {
    if (this.count === 0) return NaN;
    const i = (this.head - 1 + this.capacity) % this.capacity;
    return this.cols[this.index[name]][i];
  }

  clear() {
    this.head = 0;
    this.count = 0;
    this.version += 1;
  }
}

/** A fixed window of recent numbers for medians / means (e.g. latency). */
export class Recent {
  constructor(capacity) {
    this.buf = new Float64Array(capacity);
    this.n = 0;
    this.i = 0;
  }

  push(x) {
    this.buf[this.i] = x;
    this.i = (this.i + 1) % this.buf.length;
    if (this.n < this.buf.length) this.n += 1;
  }

  /** The median of what is held, or NaN. */
  median() {
    if (!this.n) return NaN;
    const a = Array.from(this.buf.subarray(0, this.n)).sort((p, q) => p - q);
    return a[Math.floor(a.length / 2)];
  }
}
