// The websocket stream of one session: state frames in, commands out, with its health
// (frames per second, dropped frames, lag, latency) and automatic reconnection. After a
// reconnect the caller is told the last simulated time it saw, so it can fetch the samples it
// missed with `trajectory?since=`.

import { streamUrl } from "./api.js";

/** Backoff of reconnection attempts, s: doubling from the first to the last. */
const BACKOFF_FIRST = 0.25;
const BACKOFF_MAX = 4;
/** A command without an answer in this time fails. */
const COMMAND_TIMEOUT_MS = 10000;

export class Stream {
  /**
   * @param {string} id session id
   * @param {object} o
   * @param {number} o.hz frames per second to ask for
   * @param {(frame: object) => void} o.onFrame every state frame
   * @param {(stats: object) => void} o.onStatus connection state changes
   * @param {(lastT: number) => void} o.onResume after a reconnect, with the last t seen
   */
  constructor(id, { hz = 60, onFrame, onStatus, onResume }) {
    this.id = id;
    this.hz = hz;
    this.onFrame = onFrame;
    this.onStatus = onStatus || (() => {});
    this.onResume = onResume || (() => {});
    this.ws = null;
    this.state = "connecting";
    this.closedByUs = false;
    this.attempt = 0;
    this.nextId = 1;
    this.pending = new Map();
    this.frames = 0; // frames received in all
    this.dropped = 0; // sum of the server's `dropped` counts
    this.lastDropped = 0;
    this.lastFrame = null;
    this.lastT = undefined;
    this.reconnects = 0;
    this.recent = new Float64Array(256); // arrival times of the latest frames (ms), a ring
    this.recentN = 0;
    this.latencyMs = NaN;
    this.closeReason = "";
    this.connect();
  }

  async connect() {
    this.setState(this.reconnects ? "reconnecting" : "connecting");
    let href;
    try {
      href = await streamUrl(this.id, this.hz);
    } catch (e) {
      // No ticket (the service or the network is away): try again later, as after a close.
      if (this.closedByUs) return this.setState("closed");
      this.reconnects += 1;
      const delay = Math.min(BACKOFF_MAX, BACKOFF_FIRST * 2 ** this.attempt);
      this.attempt += 1;
      this.setState("reconnecting");
      this.retry = setTimeout(() => this.connect(), delay * 1000);
      return;
    }
    if (this.closedByUs) return this.setState("closed");
    const ws = new WebSocket(href);
    this.ws = ws;
    ws.onopen = () => {
      const resumed = this.attempt > 0 || this.reconnects > 0;
      this.attempt = 0;
      this.setState("open");
      if (resumed && this.lastT !== undefined) this.onResume(this.lastT);
    };
    ws.onmessage = (ev) => this.message(ev.data);
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      for (const [, p] of this.pending) p.reject(new Error("stream closed"));
      this.pending.clear();
      this.closeReason = ev.reason || `code ${ev.code}`;
      if (this.closedByUs) return this.setState("closed");
      if (ev.code === 4000) return this.setState("deleted");
      this.reconnects += 1;
      const delay = Math.min(BACKOFF_MAX, BACKOFF_FIRST * 2 ** this.attempt);
      this.attempt += 1;
      this.setState("reconnecting");
      this.retry = setTimeout(() => this.connect(), delay * 1000);
    };
  }

  message(data) {
    let m;
    try {
      m = JSON.parse(data);
    } catch {
      return;
    }
    if (m.type === "state") {
      const now = performance.now();
      this.recent[this.recentN % this.recent.length] = now;
      this.recentN += 1;
      this.frames += 1;
      this.dropped += m.dropped;
      this.lastDropped = m.dropped;
      this.lastFrame = m;
      this.lastT = m.t;
      this.latencyMs = Date.now() - m.wall_time * 1000;
      this.onFrame(m);
    } else if (m.type === "ack" || m.type === "error") {
      const p = this.pending.get(m.id);
      if (!p) return;
      this.pending.delete(m.id);
      clearTimeout(p.timer);
      if (m.type === "ack") p.resolve(m);
      else p.reject(Object.assign(new Error(m.detail || m.title), { problem: m.problem }));
    }
  }

  setState(s) {
    this.state = s;
    this.onStatus(this.stats());
  }

  /** Frames received in the last second. */
  framesPerSecond() {
    const now = performance.now();
    const n = Math.min(this.recentN, this.recent.length);
    let count = 0;
    for (let k = 0; k < n; k++) if (now - this.recent[k] <= 1000) count += 1;
    return count;
  }

  stats() {
    return {
      state: this.state,
      frames: this.frames,
      framesPerSecond: this.framesPerSecond(),
      dropped: this.dropped,
      lag: this.lastFrame ? this.lastFrame.lag : NaN,
      latencyMs: this.latencyMs,
      reconnects: this.reconnects,
      closeReason: this.closeReason,
    };
  }

  /** Send a command ({type: "run", ...}); resolves with the ack, rejects with the error. */
  send(command) {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) {
      return Promise.reject(new Error(`stream is ${this.state}`));
    }
    const id = this.nextId++;
    return new Promise((resolve, reject) => {
      const timer = setTimeout(() => {
        this.pending.delete(id);
        reject(new Error("no answer from the server"));
      }, COMMAND_TIMEOUT_MS);
      this.pending.set(id, { resolve, reject, timer });
      this.ws.send(JSON.stringify({ ...command, id }));
    });
  }

  /** Drop the connection as if the network failed (the reconnect path; used by tests too). */
  interrupt() {
    if (this.ws) this.ws.close(4100, "interrupted by the viewer");
  }

  close() {
    this.closedByUs = true;
    clearTimeout(this.retry);
    if (this.ws) this.ws.close(1000, "viewer closed");
  }
}
