// FairWalk protocol v1 (docs/protocol.md) for browsers: seat over HTTP, then a WebSocket.
// The desktop client and the WebXR client share this one implementation.

export const PROTOCOL = 1;

export async function api(method, path, body) {
  const res = await fetch(path, {
    method,
    headers: body === undefined ? {} : { "Content-Type": "application/json" },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const text = await res.text();
  const data = text ? JSON.parse(text) : null;
  if (!res.ok) {
    const detail = data && data.detail ? (typeof data.detail === "string" ? data.detail : JSON.stringify(data.detail)) : res.statusText;
    throw new Error(detail);
  }
  return data;
}

export class FairWalkClient {
  constructor() {
    this.handlers = {};
    this.seq = 0;
    this.rtt = 0.1;
    this.clockOffset = 0;
    this.ws = null;
    this.welcome = null;
  }

  on(type, fn) { (this.handlers[type] ||= []).push(fn); return this; }

  emit(msg) { for (const fn of this.handlers[msg.type] || []) fn(msg); }

  async join(roomId, name, spaceId) {
    const seat = await api("POST", `/v1/rooms/${roomId}/seats`, { name, space_id: spaceId });
    const url = new URL(`/v1/rooms/${roomId}/ws`, location.href);
    url.protocol = location.protocol === "https:" ? "wss:" : "ws:";
    return this.connect(url.href, { seat_token: seat.seat_token });
  }

  connect(url, credentials) {
    return new Promise((resolve, reject) => {
      const ws = new WebSocket(url);
      this.ws = ws;
      ws.onopen = () => ws.send(JSON.stringify({ type: "hello", protocol: PROTOCOL, ...credentials }));
      ws.onmessage = (ev) => {
        const msg = JSON.parse(ev.data);
        if (msg.type === "welcome") { this.welcome = msg; resolve(msg); }
        else if (msg.type === "error" && !this.welcome) reject(new Error(`${msg.code}: ${msg.message}`));
        if (msg.type === "pong") {
          const rtt = performance.now() / 1000 - msg.t;
          this.rtt = 0.8 * this.rtt + 0.2 * rtt;
          this.clockOffset = msg.server_time + rtt / 2 - Date.now() / 1000;
        }
        this.emit(msg);
      };
      ws.onclose = (ev) => { this.emit({ type: "closed", code: ev.code }); if (!this.welcome) reject(new Error(`closed ${ev.code}`)); };
      this.pinger = setInterval(() => this.send({ type: "ping", t: performance.now() / 1000, rtt: this.rtt }), 1000);
    });
  }

  send(msg) { if (this.ws && this.ws.readyState === WebSocket.OPEN) this.ws.send(JSON.stringify(msg)); }

  pose(physical, virtual) {
    this.seq += 1;
    this.send({ type: "pose", seq: this.seq, t: performance.now() / 1000, physical, virtual });
  }

  close() { clearInterval(this.pinger); if (this.ws) this.ws.close(); }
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
  turn(angle) { this.ph += angle; this.vh += angle; }
  physical() { return { x: this.px, y: this.py, heading: this.ph }; }
  virtual() { return { x: this.vx, y: this.vy, heading: this.vh }; }
}

export function angleDiff(a, b) {
  let d = (a - b) % (2 * Math.PI);
  if (d > Math.PI) d -= 2 * Math.PI;
  if (d < -Math.PI) d += 2 * Math.PI;
  return d;
}
