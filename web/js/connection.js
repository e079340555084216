// The WebSocket session: connect, parse frames, reconnect with jittered exponential backoff, and tell apart
// "server unreachable" from "token refused" (a browser hides the HTTP status of a refused upgrade, so we ask
// /api/health and /api/datasets over HTTP when the socket fails before opening). The URL names the dataset, so
// that a proxy in front of several servers sends the session to the one that holds its render tree.

// Capped near 1 s: behind a proxy, a server that went away (1012 on a drain, a crash) is replaced by another at
// once, so waiting longer only delays the picture. The jitter keeps a server's clients from all coming back at
// the same instant.
const BACKOFF_START_MS = 100;
const BACKOFF_CAP_MS = 1000;
/** A close the server means as "come back now, elsewhere": going away (1001), service restart (1012). Their
 *  first retry waits only the jitter. */
const RECONNECT_AT_ONCE = new Set([1001, 1012]);

/** A wait in [base/2, base): exponential backoff with jitter. */
export function jitteredDelay(baseMs, random = Math.random) {
  return baseMs * (0.5 + 0.5 * random());
}

/** Splits a binary frame message: 4-byte little-endian header length N, N bytes of JSON, then the JPEG. */
export function parseFrameMessage(buffer) {
  if (buffer.byteLength < 4) throw new Error('frame shorter than its length prefix');
  const headerLength = new DataView(buffer).getUint32(0, true);
  if (4 + headerLength > buffer.byteLength) throw new Error('frame header runs past the message');
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, headerLength)));
  return { header, jpeg: new Uint8Array(buffer, 4 + headerLength) };
}

export function authHeaders(token) {
  return token ? { Authorization: `Bearer ${token}` } : {};
}

/**
 * Events (EventTarget): 'open' (hello received), 'message' (detail: JSON message), 'frame' (detail: {header,
 * jpeg}), 'state' (detail: {state, text, code}) with state one of connecting | open | retrying | refused.
 */
export class Connection extends EventTarget {
  constructor({ baseUrl = location.href, token = '', dataset = '' } = {}) {
    super();
    this.baseUrl = new URL(baseUrl);
    this.token = token;
    this.dataset = dataset;
    this.instance = '';
    this.socket = null;
    this.hello = null;
    this.backoffMs = BACKOFF_START_MS;
    this.retryTimer = null;
  }

  connect() {
    clearTimeout(this.retryTimer);
    const url = new URL('ws', this.baseUrl);
    url.protocol = this.baseUrl.protocol === 'https:' ? 'wss:' : 'ws:';
    url.search = '';
    if (this.dataset) url.searchParams.set('dataset', this.dataset);
    if (this.token) url.searchParams.set('token', this.token);
    this.emitState('connecting', 'Connecting…');
    const socket = new WebSocket(url);
    socket.binaryType = 'arraybuffer';
    this.socket = socket;
    let opened = false;
    socket.onopen = () => {
      opened = true;
      socket.send(JSON.stringify({ type: 'hello', id: 0, client: 'isowave-web', protocol: 1 }));
    };
    socket.onmessage = (event) => {
      if (socket !== this.socket) return;
      if (typeof event.data !== 'string') {
        try {
          this.dispatchEvent(new CustomEvent('frame', { detail: parseFrameMessage(event.data) }));
        } catch (err) {
          this.emitState('open', `Unreadable frame from the server: ${err.message}`, 'client');
        }
        return;
      }
      let message;
      try {
        message = JSON.parse(event.data);
      } catch {
        return;
      }
      if (message.type === 'hello' && !this.hello) {
        this.hello = message;
        this.instance = message.instance || '';
        this.backoffMs = BACKOFF_START_MS;
        const where = message.instance ? ` (${message.instance})` : '';
        this.emitState('open', `Connected to ${message.name || 'isowave'} ${message.version || ''}`.trim() + where);
        this.dispatchEvent(new CustomEvent('open', { detail: message }));
        return;
      }
      this.dispatchEvent(new CustomEvent('message', { detail: message }));
    };
    socket.onclose = (event) => {
      if (socket !== this.socket) return;
      this.socket = null;
      this.hello = null;
      this.dispatchEvent(new CustomEvent('close'));
      if (!opened) this.diagnoseRefusal();
      else {
        if (RECONNECT_AT_ONCE.has(event.code)) this.backoffMs = 0;
        this.scheduleRetry(`Connection lost (${event.code}${event.reason ? ': ' + event.reason : ''}).`);
      }
    };
  }

  /** The upgrade failed: find out whether the server is down or refused us, and say so. */
  async diagnoseRefusal() {
    let reason = 'Server unreachable.';
    try {
      const get = (path) => fetch(new URL(path, this.baseUrl), { cache: 'no-store', headers: authHeaders(this.token) });
      const health = await get('api/health');
      if (health.ok) {
        const probe = await get('api/datasets');
        if (probe.status === 401) {
          this.emitState('refused', 'Access refused: the token is missing or wrong. Open the link with ?token=… and reload.', 'unauthorized');
          return;
        }
        // A link to a dataset the server no longer serves: the upgrade naming it is refused (404). Connect
        // without it; the page then falls back to the first dataset listed.
        const listed = probe.ok ? ((await probe.json()).datasets || []).map((d) => d.name) : [];
        if (probe.ok && this.dataset && !listed.includes(this.dataset)) {
          this.dataset = '';
          this.backoffMs = 0;
          reason = 'The dataset of this link is not served here.';
        } else {
          reason = `The server answered but refused the WebSocket (HTTP ${probe.status}).`;
        }
      } else if (health.status === 503) {
        reason = 'The server is starting or restarting.';
      }
    } catch {
      // fetch failing as well means the server is down or unreachable: the default reason.
    }
    this.scheduleRetry(reason);
  }

  scheduleRetry(reason) {
    // A reconnect at once (backoffMs 0) still waits 50 to 100 ms of jitter.
    const wait = jitteredDelay(this.backoffMs || BACKOFF_START_MS);
    this.backoffMs = Math.min(BACKOFF_CAP_MS, Math.max(BACKOFF_START_MS, this.backoffMs * 2));
    this.emitState('retrying', `${reason} Retrying in ${(wait / 1000).toFixed(1)} s…`);
    this.retryTimer = setTimeout(() => this.connect(), wait);
  }

  emitState(state, text, code = '') {
    this.dispatchEvent(new CustomEvent('state', { detail: { state, text, code } }));
  }

  get isOpen() {
    return !!(this.socket && this.socket.readyState === WebSocket.OPEN && this.hello);
  }

  send(message) {
    if (!this.isOpen) return false;
    this.socket.send(JSON.stringify(message));
    return true;
  }

  /** The session's dataset changed: reconnect so that a proxy hashing on it sends us to its server. */
  setDataset(name) {
    if (!name || name === this.dataset) return;
    this.dataset = name;
    if (!this.socket) return; // the next connect names it
    const old = this.socket;
    this.socket = null;
    this.hello = null;
    old.onclose = null;
    old.close(1000, 'dataset changed');
    this.dispatchEvent(new CustomEvent('close'));
    this.connect();
  }
}
