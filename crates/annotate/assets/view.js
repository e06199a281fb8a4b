// The view: zoom and pan of the frame in the viewport, and the conversions between screen
// (CSS pixel) and frame coordinates. Frame coordinates are continuous pixels as in the project:
// pixel (i, j) covers [i, i+1) x [j, j+1).

export class View {
  constructor(viewport, stage, width, height) {
    this.viewport = viewport;
    this.stage = stage;
    this.width = width;
    this.height = height;
    this.scale = 1;
    this.x = 0; // screen offset of the frame's origin inside the viewport (CSS px)
    this.y = 0;
    this.listeners = [];
    stage.style.width = width + "px";
    stage.style.height = height + "px";
  }

  onChange(f) { this.listeners.push(f); }

  apply() {
    this.stage.style.transform = `translate(${this.x}px, ${this.y}px) scale(${this.scale})`;
    this.stage.classList.toggle("pixelated", this.scale >= 2);
    for (const f of this.listeners) f();
  }

  // Fit the whole frame, or the box [x0, y0, x1, y1] of it, into the viewport.
  fit(box) {
    const r = this.viewport.getBoundingClientRect();
    const [x0, y0, x1, y1] = box || [0, 0, this.width, this.height];
    const s = Math.min(r.width / (x1 - x0), r.height / (y1 - y0)) * (box ? 0.85 : 1);
    this.scale = Math.max(0.05, Math.min(64, s));
    this.x = r.width / 2 - this.scale * (x0 + x1) / 2;
    this.y = r.height / 2 - this.scale * (y0 + y1) / 2;
    this.apply();
  }

  // Zoom by `factor` keeping the frame point under screen point (sx, sy) (viewport CSS px) fixed.
  zoomAt(sx, sy, factor) {
    const s = Math.max(0.05, Math.min(64, this.scale * factor));
    const u = (sx - this.x) / this.scale, v = (sy - this.y) / this.scale;
    this.scale = s;
    this.x = sx - u * s;
    this.y = sy - v * s;
    this.apply();
  }

  // Set the zoom and put frame point (u, v) at the viewport's centre.
  centreOn(u, v, scale) {
    const r = this.viewport.getBoundingClientRect();
    if (scale) this.scale = scale;
    this.x = r.width / 2 - u * this.scale;
    this.y = r.height / 2 - v * this.scale;
    this.apply();
  }

  panBy(dx, dy) { this.x += dx; this.y += dy; this.apply(); }

  // Viewport CSS px of an event.
  local(ev) {
    const r = this.viewport.getBoundingClientRect();
    return [ev.clientX - r.left, ev.clientY - r.top];
  }

  // Frame point of an event.
  toFrame(ev) {
    const [sx, sy] = this.local(ev);
    return [(sx - this.x) / this.scale, (sy - this.y) / this.scale];
  }

  // Viewport CSS px of frame point (u, v).
  toScreen(u, v) { return [this.x + u * this.scale, this.y + v * this.scale]; }

  inside(u, v) { return u >= 0 && v >= 0 && u < this.width && v < this.height; }
}
