// Flow control for render requests: at most one request in flight and one "latest" queued locally. The queued
// one goes out when the in-flight id is answered (frame or error), so the server never renders a view the user
// has already left, and what we show is never older than what we asked for last but one.

const ANSWER_TIMEOUT_MS = 15000;

export class RenderPacer {
  /** send(message) → bool; the connection decides whether it could send. */
  constructor(send) {
    this.send = send;
    this.nextId = 1;
    this.inFlight = null;
    this.queued = null;
    this.lastSent = null;
    this.stillDelayMs = 150;
    this.sentLog = new Map(); // id → {sentAt, eventAt, quality}: for the overlay's latency and the tests
    this.fallbackTimer = null;
    this.answerTimer = null;
  }

  /**
   * Asks for a view. `body` is a render request without type/id/quality. `eventAt` is the time of the input
   * that caused it. A queued request keeps both the newest input it shows (eventAt) and the oldest input merged
   * into it (firstEventAt): the latter is how long an input can wait to become visible.
   */
  request(body, { quality = 'still', eventAt = performance.now(), force = false } = {}) {
    const key = JSON.stringify(body);
    if (!force && !this.queued && this.lastSent && this.lastSent.key === key) {
      // Same view as last sent: an interactive request already gets the server's still follow-up.
      if (quality === this.lastSent.quality || quality === 'still') return;
    }
    const firstEventAt = this.queued ? Math.min(this.queued.firstEventAt, eventAt) : eventAt;
    this.queued = { body, key, quality, eventAt, firstEventAt };
    if (!this.inFlight) this.flush();
  }

  /** The gesture stopped: a request still waiting locally goes out as a still (the server would follow an
   *  interactive one with a still anyway, so this saves a frame instead of adding one). */
  endInteraction() {
    if (this.queued) this.queued.quality = 'still';
  }

  flush() {
    if (this.inFlight || !this.queued) return;
    const { body, key, quality, eventAt, firstEventAt } = this.queued;
    const id = this.nextId++;
    const sentAt = performance.now();
    if (!this.send({ type: 'render', id, ...body, quality })) return; // kept queued until we reconnect
    this.queued = null;
    this.inFlight = { id, sentAt };
    this.lastSent = { id, key, body, quality };
    this.sentLog.set(id, { sentAt, eventAt, firstEventAt, quality });
    if (this.sentLog.size > 64) this.sentLog.delete(this.sentLog.keys().next().value);
    clearTimeout(this.fallbackTimer);
    clearTimeout(this.answerTimer);
    // A lost answer must not freeze the view forever.
    this.answerTimer = setTimeout(() => this.answered(id), ANSWER_TIMEOUT_MS);
  }

  /** A frame or error for `id` arrived. */
  answered(id, quality) {
    if (this.inFlight && id >= this.inFlight.id) {
      this.inFlight = null;
      clearTimeout(this.answerTimer);
    }
    if (this.queued) {
      this.flush();
      return;
    }
    // Only when the server's still follow-up does not come (say a newer server without it) do we ask ourselves.
    if (quality === 'interactive' && this.lastSent && this.lastSent.id === id) {
      clearTimeout(this.fallbackTimer);
      this.fallbackTimer = setTimeout(() => {
        if (!this.inFlight && !this.queued && this.lastSent.id === id && !this.stillSeen(id)) {
          this.request(this.lastSent.body, { quality: 'still', force: true });
        }
      }, this.stillDelayMs + 1500);
    } else if (quality === 'still' && this.lastSent && this.lastSent.id === id) {
      clearTimeout(this.fallbackTimer);
    }
  }

  stillSeen(id) {
    return !!this.sentLog.get(id)?.stillSeen;
  }

  noteFrame(id, quality) {
    const entry = this.sentLog.get(id);
    if (entry && quality === 'still') entry.stillSeen = true;
  }

  /** The socket closed: nothing is in flight any more; the latest view is resent once we reconnect. */
  reset() {
    clearTimeout(this.fallbackTimer);
    clearTimeout(this.answerTimer);
    this.inFlight = null;
    if (!this.queued && this.lastSent) {
      const now = performance.now();
      this.queued = { body: this.lastSent.body, key: this.lastSent.key, quality: 'still', eventAt: now, firstEventAt: now };
    }
    this.lastSent = null;
  }
}
