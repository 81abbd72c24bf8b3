// The WebSocket the Node checks of fairwalk.js (reconnect.test.mjs, hostile.test.mjs) put
// in the browser's place: it records what the client sends, and the check feeds it frames.
export const sockets = [];

export class FakeSocket {
  static OPEN = 1;
  constructor(url) { this.url = url; this.readyState = 1; this.sent = []; sockets.push(this); queueMicrotask(() => this.onopen && this.onopen()); }
  send(text) { this.sent.push(JSON.parse(text)); }
  close() { this.readyState = 3; }
  receive(msg) { this.onmessage && this.onmessage({ data: typeof msg === "string" ? msg : JSON.stringify(msg) }); }
}

globalThis.WebSocket = FakeSocket;
