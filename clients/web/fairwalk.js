// The FairWalk client library for browsers (protocol v1, docs/protocol.md): seat over
// HTTP, then a WebSocket; gains, resets and the shared world. One ES module, no build step;
// types in fairwalk.d.ts. The service serves it at /client/fairwalk.js; /play and the
// dashboard use it.

export const PROTOCOL = 1;

// Poses beyond this rate are not sent (docs/protocol.md: up to 120 Hz; the service closes a
// socket past 240 messages a second, which a 240 Hz display's animation frames reach).
export const MAX_POSE_HZ = 120;

// key: an API key (Authorization: Bearer) where the service has keys configured.
export async function api(method, path, body, key = undefined) {
  const headers = body === undefined ? {} : { "Content-Type": "application/json" };
  if (key) headers.Authorization = `Bearer ${key}`;
  const res = await fetch(path, {
    method,
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = { detail: text }; }
  if (!res.ok) {
    const detail = data && data.detail ? (typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail)) : res.statusText;
    throw new Error(detail);
  }
  return data;
}

const finite = (v) => typeof v === "number" && Number.isFinite(v);

// The parts of a server message the client computes with, checked: a malformed one is
// dropped (and logged) rather than poisoning the poses sent from then on.
function usable(msg) {
  if (msg === null || typeof msg !== "object" || typeof msg.type !== "string") return false;
  if (msg.type === "gains") {
    return finite(msg.curvature) && finite(msg.translation) && msg.translation > 0 &&
      (msg.rotation === undefined || msg.rotation === null || (finite(msg.rotation) && msg.rotation > 0));
  }
  if (msg.type === "reset") return finite(msg.heading);
  if (msg.type === "world") return Array.isArray(msg.players);
  return true;
}

export class FairWalkClient {
  // key: an API key for the seat request, where the service has keys configured.
  constructor({ key = undefined } = {}) {
    this.key = key;
    this.nextPose = -Infinity; // when the next pose may go (performance.now(), ms)
    this.handlers = {};
    this.seq = 0;
    this.rtt = 0.1;
    this.clockOffset = 0;
    this.ws = null;
    this.welcome = null;
    this.props = { version: 0, values: {} };
    this.world = new WorldView();
  }

  on(type, fn) { (this.handlers[type] ||= []).push(fn); return this; }

  // Each handler on its own: one that throws does not keep the message from the others.
  emit(msg) {
    for (const fn of this.handlers[msg.type] || []) {
      try { fn(msg); } catch (err) { console.error(`FairWalk: a ${msg.type} handler threw`, err); }
    }
  }

  async join(roomId, name, spaceId) {
    const room = encodeURIComponent(roomId);
    const seat = await api("POST", `/v1/rooms/${room}/seats`, { name, space_id: spaceId }, this.key);
    // The seat names the socket of the process that holds the room (a cluster may send
    // the seat request elsewhere); the page's own origin when it does not.
    let href = seat.ws_url;
    if (!href) {
      const url = new URL(`/v1/rooms/${room}/ws`, location.href);
      url.protocol = location.protocol === "https:" ? "wss:" : "ws:";
      href = url.href;
    }
    return this.connect(href, { seat_token: seat.seat_token });
  }

  connect(url, credentials) {
    this.close(); // a reconnect replaces the old socket, its handlers and its ping timer
    return new Promise((resolve, reject) => {
      const ws = new WebSocket(url);
      let welcomed = false; // this connection's, not an earlier one's
      this.ws = ws;
      this.pending = reject; // a close() before the welcome settles this promise too
      ws.onopen = () => ws.send(JSON.stringify({ type: "hello", protocol: PROTOCOL, ...credentials }));
      ws.onmessage = (ev) => {
        let msg;
        try { msg = JSON.parse(ev.data); } catch { console.warn("FairWalk: a frame that is not JSON"); return; }
        if (!usable(msg)) { console.warn("FairWalk: a malformed server message, dropped", msg); return; }
        if (msg.type === "welcome") {
          welcomed = true; this.pending = null;
          this.welcome = msg;
          this.props = msg.props && typeof msg.props === "object" ? msg.props : { version: 0, values: {} };
          this.world.add(msg.server_time, msg.world);
          resolve(msg);
        }
        if (msg.type === "world") this.world.add(msg.server_time, msg.players);
        if (msg.type === "props") this.props = { version: msg.version, values: msg.values };
        if (msg.type === "error" && !welcomed) reject(new Error(`${msg.code}: ${msg.message}`));
        if (msg.type === "pong") {
          const rtt = performance.now() / 1000 - msg.t;
          this.rtt = 0.8 * this.rtt + 0.2 * rtt;
          this.clockOffset = msg.server_time + rtt / 2 - Date.now() / 1000;
        }
        this.emit(msg);
      };
      ws.onclose = (ev) => {
        clearInterval(this.pinger);
        this.emit({ type: "closed", code: ev.code });
        if (!welcomed) { this.pending = null; reject(new Error(`closed ${ev.code}`)); }
      };
      this.pinger = setInterval(() => this.send({ type: "ping", t: performance.now() / 1000, rtt: this.rtt }), 1000);
    });
  }

  send(msg) { if (this.ws && this.ws.readyState === WebSocket.OPEN) this.ws.send(JSON.stringify(msg)); }

  // head {position [x, y, z], orientation [x, y, z, w]} and hands are optional: they are
  // relayed to the other players for avatars, in the game's own 3D frame.
  // Gives whether the pose went out: at most MAX_POSE_HZ a second do, on average (a
  // schedule, not a gap: a 144 Hz display's frames are 6.9 ms apart and still send 120).
  pose(physical, virtual, head = undefined, hands = undefined) {
    const now = performance.now(), every = 1000 / MAX_POSE_HZ;
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN || now < this.nextPose) return false;
    this.nextPose = Math.max(this.nextPose, now - every / 2) + every; // no burst after a pause
    this.seq += 1;
    this.send({ type: "pose", seq: this.seq, t: now / 1000, physical, virtual, head, hands });
    return true;
  }

  // A game event to one player (to = player_id) or to everyone else.
  event(name, data = null, to = undefined) { this.send({ type: "event", name, data, to }); }

  // Change shared room properties; with expect (a version), only if nobody changed them since.
  setProps(props, expect = undefined) { this.send({ type: "set_props", props, expect }); }

  // The other players now, interpolated between world snapshots (server clock).
  others() { return this.world.at(Date.now() / 1000 + this.clockOffset); }

  close() {
    clearInterval(this.pinger);
    if (this.pending) { const reject = this.pending; this.pending = null; reject(new Error("closed before the welcome")); }
    if (this.ws) {
      this.ws.onmessage = this.ws.onclose = null; // nothing from the old socket after this
      this.ws.close();
      this.ws = null;
    }
  }
}

// The other players as world snapshots show them, drawn a little in the past (DELAY s) so
// there are two snapshots to interpolate between, as game netcode does (entity interpolation).
export class WorldView {
  static DELAY = 0.1;
  constructor() { this.players = new Map(); } // player_id -> [[server_time, entry], ...]

  // Entries without a player id or a finite virtual pose are left out.
  add(t, entries) {
    if (!finite(t) || !Array.isArray(entries)) return;
    const seen = new Set();
    for (const e of entries) {
      const v = e && e.virtual;
      if (typeof e?.player_id !== "string" || !v || !finite(v.x) || !finite(v.y) || !finite(v.heading)) continue;
      seen.add(e.player_id);
      const track = this.players.get(e.player_id) || [];
      track.push([t, e]);
      while (track.length > 8) track.shift();
      this.players.set(e.player_id, track);
    }
    for (const id of [...this.players.keys()]) if (!seen.has(id)) this.players.delete(id);
  }

  at(now) {
    const t = now - WorldView.DELAY, out = [];
    for (const track of this.players.values()) {
      let i = track.length - 1;
      while (i > 0 && track[i - 1][0] > t) i -= 1;
      const [t1, b] = track[i], [t0, a] = track[Math.max(0, i - 1)];
      const f = t1 > t0 ? Math.min(1, Math.max(0, (t - t0) / (t1 - t0))) : 1;
      const lerp = (u, v) => u + (v - u) * f;
      const heading = a.virtual.heading + angleDiff(b.virtual.heading, a.virtual.heading) * f;
      out.push({ ...b, virtual: { x: lerp(a.virtual.x, b.virtual.x), y: lerp(a.virtual.y, b.virtual.y), heading } });
    }
    return out;
  }
}

// A user's physical and virtual pose, and how redirection maps virtual walking onto the
// room: virtually straight, physically an arc of the given curvature, shortened by g_t.
export class Body {
  constructor(px, py, heading) {
    Object.assign(this, { px, py, ph: heading, vx: 0, vy: 0, vh: heading });
  }
  walk(distance, curvature, gain) {
    this.vx += distance * Math.cos(this.vh);
    this.vy += distance * Math.sin(this.vh);
    const s = distance / gain;
    if (Math.abs(curvature) < 1e-12) {
      this.px += s * Math.cos(this.ph); this.py += s * Math.sin(this.ph);
    } else {
      const h2 = this.ph + curvature * s;
      this.px += (Math.sin(h2) - Math.sin(this.ph)) / curvature;
      this.py -= (Math.cos(h2) - Math.cos(this.ph)) / curvature;
      this.ph = h2;
    }
  }
  // A physical turn; the virtual one is ``rotation`` (virtual / physical) times as far.
  turn(angle, rotation = 1) { this.ph += angle; this.vh += angle * rotation; }
  // Headings go out wrapped to [-pi, pi] (the server takes radians within a turn).
  physical() { return { x: this.px, y: this.py, heading: angleDiff(this.ph, 0) }; }
  virtual() { return { x: this.vx, y: this.vy, heading: angleDiff(this.vh, 0) }; }
}

export function angleDiff(a, b) {
  let d = (a - b) % (2 * Math.PI);
  if (d > Math.PI) d -= 2 * Math.PI;
  if (d < -Math.PI) d += 2 * Math.PI;
  return d;
}
