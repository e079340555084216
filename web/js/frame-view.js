// The canvas that shows the frame stream: keeps its backing store at the box's device-pixel size (the size we
// request frames at), decodes JPEGs off the main thread, and draws only frames newer than the one shown.

const QUALITY_RANK = { interactive: 0, still: 1 };
const side = (x) => Math.max(1, Math.min(8192, Math.round(x)));

export class FrameView extends EventTarget {
  constructor(canvas) {
    super();
    this.canvas = canvas;
    this.context = canvas.getContext('2d', { alpha: false });
    this.shown = null; // {id, quality} of the frame on screen
    this.lastStill = null; // {header, jpeg} of the newest still drawn, for "save frame"
    this.lastBitmap = null;
    this.resizeTimer = null;
    this.observer = new ResizeObserver((entries) => this.onResize(entries[0]));
    try {
      this.observer.observe(canvas, { box: 'device-pixel-content-box' });
    } catch {
      this.observer.observe(canvas);
    }
    this.measure();
    this.paintBackground();
  }

  /** Takes the box's size now, so the first request need not wait for the observer's first report. */
  measure() {
    const rect = this.canvas.getBoundingClientRect();
    this.canvas.width = side(rect.width * devicePixelRatio);
    this.canvas.height = side(rect.height * devicePixelRatio);
  }

  /** Size requests use: the canvas's pixel size. */
  get pixelSize() {
    return { width: this.canvas.width, height: this.canvas.height };
  }

  onResize(entry) {
    const box = entry.devicePixelContentBoxSize?.[0], rect = this.canvas.getBoundingClientRect();
    const width = side(box ? box.inlineSize : rect.width * devicePixelRatio), height = side(box ? box.blockSize : rect.height * devicePixelRatio);
    if (width === this.canvas.width && height === this.canvas.height) return;
    this.canvas.width = width;
    this.canvas.height = height;
    // Resizing clears the canvas: redraw the last picture stretched until the new frame arrives.
    if (this.lastBitmap) this.context.drawImage(this.lastBitmap, 0, 0, width, height);
    else this.paintBackground();
    this.dispatchEvent(new CustomEvent('resize', { detail: { width, height } }));
  }

  paintBackground() {
    this.context.fillStyle = '#000';
    this.context.fillRect(0, 0, this.canvas.width, this.canvas.height);
  }

  isStale(header) {
    if (!this.shown) return false;
    if (header.id !== this.shown.id) return header.id < this.shown.id;
    return QUALITY_RANK[header.quality] < QUALITY_RANK[this.shown.quality];
  }

  /** Decodes and draws a frame unless a newer one is already on screen. Emits 'frame' once it is visible. */
  async show(header, jpeg) {
    if (this.isStale(header)) return false;
    const bitmap = await createImageBitmap(new Blob([jpeg], { type: 'image/jpeg' }));
    // Decoding is asynchronous: a newer frame may have been drawn meanwhile.
    if (this.isStale(header)) {
      bitmap.close();
      return false;
    }
    // Interactive frames come at a fraction of the requested size: scale them up to fill the canvas.
    this.context.imageSmoothingEnabled = true;
    this.context.imageSmoothingQuality = header.quality === 'still' ? 'high' : 'low';
    this.context.drawImage(bitmap, 0, 0, this.canvas.width, this.canvas.height);
    if (this.lastBitmap) this.lastBitmap.close();
    this.lastBitmap = bitmap;
    this.shown = { id: header.id, quality: header.quality };
    if (header.quality === 'still') this.lastStill = { header, jpeg };
    this.dispatchEvent(new CustomEvent('frame', { detail: { header, bytes: jpeg.byteLength, shownAt: performance.now() } }));
    return true;
  }
}
