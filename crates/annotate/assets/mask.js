// The visible-incus mask: one byte per frame pixel (1 = incus), drawn into a canvas of the
// frame's size. Every tool samples pixel centres, (i + 0.5, j + 0.5), the project's convention:
// a brush covers the pixels whose centre lies within its radius of the stroke, a polygon the
// pixels whose centre lies inside it (even-odd rule). Edits report the rectangle they changed,
// with its contents before and after, for undo.

const COLOUR = [70, 230, 120, 115]; // RGBA of a mask pixel on the canvas

export class Mask {
  constructor(canvas, width, height) {
    this.canvas = canvas;
    this.width = width;
    this.height = height;
    canvas.width = width;
    canvas.height = height;
    this.ctx = canvas.getContext("2d");
    this.data = new Uint8Array(width * height);
    this.image = this.ctx.createImageData(width, height);
  }

  count() {
    let n = 0;
    for (let i = 0; i < this.data.length; i++) n += this.data[i];
    return n;
  }

  // Copy of the rectangle [x0, x1) x [y0, y1).
  snapshot(r) {
    const out = new Uint8Array((r[2] - r[0]) * (r[3] - r[1]));
    let k = 0;
    for (let y = r[1]; y < r[3]; y++)
      for (let x = r[0]; x < r[2]; x++) out[k++] = this.data[y * this.width + x];
    return out;
  }

  restore(r, values) {
    let k = 0;
    for (let y = r[1]; y < r[3]; y++)
      for (let x = r[0]; x < r[2]; x++) this.data[y * this.width + x] = values[k++];
    this.paint(r);
  }

  clip(x0, y0, x1, y1) {
    return [Math.max(0, Math.floor(x0)), Math.max(0, Math.floor(y0)),
            Math.min(this.width, Math.ceil(x1)), Math.min(this.height, Math.ceil(y1))];
  }

  // Redraw the rectangle r of the canvas.
  paint(r) {
    if (r[2] <= r[0] || r[3] <= r[1]) return;
    const px = this.image.data;
    for (let y = r[1]; y < r[3]; y++)
      for (let x = r[0]; x < r[2]; x++) {
        const i = y * this.width + x, on = this.data[i];
        for (let c = 0; c < 4; c++) px[4 * i + c] = on ? COLOUR[c] : 0;
      }
    this.ctx.putImageData(this.image, 0, 0, r[0], r[1], r[2] - r[0], r[3] - r[1]);
  }

  // Run an edit `f` over the rectangle r; returns the undo record, or null if nothing changed.
  edit(r, f) {
    if (r[2] <= r[0] || r[3] <= r[1]) return null;
    const before = this.snapshot(r);
    f();
    const after = this.snapshot(r);
    let changed = false;
    for (let i = 0; i < after.length && !changed; i++) changed = after[i] !== before[i];
    if (!changed) return null;
    this.paint(r);
    return { rect: r, before, after };
  }

  // Brush segment from a to b with radius rad (frame px), setting `value`.
  stroke(a, b, rad, value, into) {
    const r = this.clip(Math.min(a[0], b[0]) - rad - 1, Math.min(a[1], b[1]) - rad - 1,
                        Math.max(a[0], b[0]) + rad + 1, Math.max(a[1], b[1]) + rad + 1);
    const dx = b[0] - a[0], dy = b[1] - a[1], len2 = dx * dx + dy * dy;
    for (let y = r[1]; y < r[3]; y++)
      for (let x = r[0]; x < r[2]; x++) {
        const cx = x + 0.5, cy = y + 0.5;
        let s = len2 > 0 ? ((cx - a[0]) * dx + (cy - a[1]) * dy) / len2 : 0;
        s = Math.max(0, Math.min(1, s));
        const ex = cx - a[0] - s * dx, ey = cy - a[1] - s * dy;
        if (ex * ex + ey * ey <= rad * rad) into.set(y * this.width + x, value);
      }
    return r;
  }

  // Pixels whose centre is inside polygon `pts` (even-odd), set to `value`.
  polygon(pts, value) {
    if (pts.length < 3) return null;
    const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
    const r = this.clip(Math.min(...xs), Math.min(...ys), Math.max(...xs) + 1, Math.max(...ys) + 1);
    return this.edit(r, () => {
      for (let y = r[1]; y < r[3]; y++) {
        const cy = y + 0.5, cuts = [];
        for (let i = 0; i < pts.length; i++) {
          const [x0, y0] = pts[i], [x1, y1] = pts[(i + 1) % pts.length];
          if ((y0 <= cy && cy < y1) || (y1 <= cy && cy < y0))
            cuts.push(x0 + (cy - y0) * (x1 - x0) / (y1 - y0));
        }
        cuts.sort((p, q) => p - q);
        for (let k = 0; k + 1 < cuts.length; k += 2) {
          // pixel centres x + 0.5 in [cuts[k], cuts[k+1])
          const from = Math.max(r[0], Math.ceil(cuts[k] - 0.5));
          const to = Math.min(r[2], Math.ceil(cuts[k + 1] - 0.5));
          for (let x = from; x < to; x++) this.data[y * this.width + x] = value;
        }
      }
    });
  }

  // Flood fill (4-connected) from pixel (x, y) over the region of its value, setting `value`.
  fill(x, y, value) {
    x = Math.floor(x); y = Math.floor(y);
    if (x < 0 || y < 0 || x >= this.width || y >= this.height) return null;
    const w = this.width, from = this.data[y * w + x];
    if (from === value) return null;
    const seen = [];
    let x0 = x, y0 = y, x1 = x + 1, y1 = y + 1;
    const stack = [y * w + x];
    const mark = new Uint8Array(this.data.length);
    mark[y * w + x] = 1;
    while (stack.length) {
      const i = stack.pop(), px = i % w, py = (i - px) / w;
      seen.push(i);
      if (px < x0) x0 = px; if (px + 1 > x1) x1 = px + 1;
      if (py < y0) y0 = py; if (py + 1 > y1) y1 = py + 1;
      const nb = [px > 0 ? i - 1 : -1, px + 1 < w ? i + 1 : -1, py > 0 ? i - w : -1, py + 1 < this.height ? i + w : -1];
      for (const j of nb) if (j >= 0 && !mark[j] && this.data[j] === from) { mark[j] = 1; stack.push(j); }
    }
    return this.edit([x0, y0, x1, y1], () => { for (const i of seen) this.data[i] = value; });
  }

  clear() { return this.edit([0, 0, this.width, this.height], () => this.data.fill(0)); }

  // Run lengths, row-major, starting with a (possibly empty) run of zeros: what the server saves.
  toRle() {
    const runs = [];
    let cur = 0, n = 0;
    for (let i = 0; i < this.data.length; i++) {
      if (this.data[i] !== cur) { runs.push(n); n = 0; cur = this.data[i]; }
      n++;
    }
    runs.push(n);
    return runs;
  }

  fromRle(runs) {
    let i = 0, on = 0;
    for (const n of runs) { this.data.fill(on, i, i + n); i += n; on = 1 - on; }
    this.paint([0, 0, this.width, this.height]);
  }
}

// A brush stroke collects its pixels first, so the whole stroke is one undo step.
export class Stroke {
  constructor(mask, rad, value) {
    this.mask = mask; this.rad = rad; this.value = value;
    this.changes = new Map();
    this.rect = null;
    this.set = (i, v) => { if (mask.data[i] !== v && !this.changes.has(i)) this.changes.set(i, mask.data[i]); mask.data[i] = v; };
    this.last = null;
  }

  to(p) {
    const a = this.last || p;
    const r = this.mask.stroke(a, p, this.rad, this.value, this);
    this.rect = this.rect ? [Math.min(this.rect[0], r[0]), Math.min(this.rect[1], r[1]),
                             Math.max(this.rect[2], r[2]), Math.max(this.rect[3], r[3])] : r;
    this.mask.paint(r);
    this.last = p;
  }

  // The undo record of the stroke (null when nothing changed).
  finish() {
    if (!this.changes.size || !this.rect) return null;
    const r = this.rect, m = this.mask;
    const after = m.snapshot(r);
    const before = after.slice();
    for (const [i, old] of this.changes) {
      const x = i % m.width, y = (i - x) / m.width;
      before[(y - r[1]) * (r[2] - r[0]) + (x - r[0])] = old;
    }
    return { rect: r, before, after };
  }
}
