//! CPU rasterizer: coordinate-map images, visibility and AR overlays.
