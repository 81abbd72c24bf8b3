// Node check of FairWalkClient's reconnects (tests/test_client_library.py runs it): a
// failed second connect rejects, and the first socket's timer and handlers are gone.
import assert from "node:assert/strict";

import { sockets } from "./fake_socket.mjs";
const timers = new Set();
globalThis.setInterval = (fn) => { const id = { fn }; timers.add(id); return id; };
globalThis.clearInterval = (id) => timers.delete(id);

const { FairWalkClient } = await import("./fairwalk.js");
const welcome = { type: "welcome", props: { version: 0, values: {} }, world: [], server_time: 1 };
const client = new FairWalkClient();
const first = client.connect("ws://x/1", { seat_token: "t" });
await new Promise((r) => setTimeout(r, 0));
sockets[0].receive(welcome);
await first;
assert.equal(timers.size, 1);
const second = client.connect("ws://x/2", { reconnect_token: "r" });
await new Promise((r) => setTimeout(r, 0));
assert.equal(timers.size, 1, "one ping timer after a reconnect");
let seen = 0;
client.on("gains", () => { seen += 1; });
sockets[0].receive({ type: "gains" }); // the old socket: ignored
assert.equal(seen, 0);
sockets[1].receive({ type: "error", code: "token_expired", message: "gone" });
await assert.rejects(second, /token_expired/);
client.close();
assert.equal(timers.size, 0);
console.log("ok");
