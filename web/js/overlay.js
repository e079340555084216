// The statistics overlay: what the last frame cost and how the stream keeps up. Kept as numbers too
// (window.isowave.stats) so tests and curious users can read them without parsing text.

const WINDOW_MS = 1000;
const px = (x) => +x.toPrecision(2);

/** A header's lod in words: "≤ 0.37 px (p99 0.25) · levels 0–2", "exact", "unbounded". */
export function describeLod(lod) {
  if (!lod) return '–';
  const used = lod.levels.flatMap((n, l) => (n ? [l] : []));
  return (!lod.bounded ? 'unbounded' : lod.max_px ? `≤ ${px(lod.max_px)} px (p99 ${px(lod.p99_px)})` : 'exact') +
    (used.length ? ` · levels ${[...new Set([used[0], used.at(-1)])].join('–')}` : '');
}

export class Overlay {
  constructor(element) {
    this.element = element;
    this.shownTimes = [];
    this.stats = { fps: 0, latencyMs: null, eventLatencyMs: null, framesShown: 0 };
    this.render();
  }

  /** A frame became visible. `sent` is the pacer's record of its request (absent for unknown ids). */
  frameShown(header, bytes, shownAt, sent) {
    this.shownTimes.push(shownAt);
    while (this.shownTimes.length && this.shownTimes[0] < shownAt - WINDOW_MS) this.shownTimes.shift();
    const followUp = sent && sent.quality === 'interactive' && header.quality === 'still';
    Object.assign(this.stats, {
      framesShown: this.stats.framesShown + 1,
      fps: this.shownTimes.length * (1000 / WINDOW_MS),
      // The server's own still follow-up answers no request of ours: its wait says nothing about latency.
      latencyMs: sent && !followUp ? shownAt - sent.sentAt : this.stats.latencyMs,
      eventLatencyMs: sent && !followUp ? shownAt - sent.eventAt : this.stats.eventLatencyMs,
      renderMs: header.render_ms, encodeMs: header.encode_ms, queueMs: header.queue_ms,
      lod: header.lod, error: describeLod(header.lod),
      ratio: header.ratio, width: header.width, height: header.height, kb: bytes / 1024, quality: header.quality,
    });
    this.render();
  }

  render() {
    const s = this.stats;
    if (!s.framesShown) {
      this.element.textContent = 'waiting for the first frame…';
      return;
    }
    const ms = (x) => (x === null || x === undefined ? '–' : `${x.toFixed(1)} ms`);
    this.element.textContent = [
      `fps       ${s.fps.toFixed(0)}`,
      `latency   ${ms(s.latencyMs)}`,
      `render    ${ms(s.renderMs)}`,
      `encode    ${ms(s.encodeMs)}`,
      `error     ${s.error}`,
      `ratio     ${s.ratio.toFixed(2)}  (${s.width}×${s.height})`,
      `frame     ${s.kb.toFixed(1)} KB  ${s.quality}`,
    ].join('\n');
  }
}
