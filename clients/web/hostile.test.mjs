// Node check of FairWalkClient against a broken or hostile server (tests/test_client_library.py
// runs it): malformed messages are dropped, not computed with; a welcome without a world
// still joins; close() before the welcome rejects; poses are capped at MAX_POSE_HZ.
import assert from "node:assert/strict";

import { sockets } from "./fake_socket.mjs";
globalThis.setInterval = () => ({});
globalThis.clearInterval = () => {};
console.warn = () => {}; // the drops are logged; quiet here
console.error = () => {};

const { FairWalkClient, MAX_POSE_HZ, WorldView } = await import("./fairwalk.js");
const tick = () => new Promise((r) => setTimeout(r, 0));

// A welcome with no world and no props joins.
const client = new FairWalkClient();
const joined = client.connect("ws://x/1", { seat_token: "t" });
await tick();
sockets[0].receive({ type: "welcome", player_id: "pl_a", server_time: 1 });
assert.equal((await joined).player_id, "pl_a");
assert.deepEqual(client.props, { version: 0, values: {} });

// Gains the client cannot compute with never reach the handlers; good ones do.
const gains = [];
client.on("gains", (m) => gains.push(m));
for (const bad of [{}, { curvature: 0.1 }, { curvature: 0.1, translation: 0 }, { curvature: "x", translation: 1 },
  { curvature: 0, translation: 1, rotation: -1 }]) sockets[0].receive({ type: "gains", ...bad });
sockets[0].receive({ type: "gains", curvature: 0.05, translation: 1.2 });
assert.deepEqual(gains.map((g) => g.translation), [1.2]);

// A handler that throws does not stop the next one, nor the socket's next message.
let after = 0;
client.on("props", () => { throw new Error("the game's bug"); });
client.on("props", () => { after += 1; });
sockets[0].receive({ type: "props", version: 1, values: { a: 1 }, changed: {}, by: null });
sockets[0].receive("not json");
sockets[0].receive({ type: "props", version: 2, values: { a: 2 }, changed: {}, by: null });
assert.equal(after, 2);
assert.equal(client.props.version, 2);

// World entries without a finite virtual pose are left out; the rest interpolate.
sockets[0].receive({ type: "world", server_time: 10, players: [
  { player_id: "pl_b", virtual: { x: 1, y: 2, heading: 0 } },
  { player_id: "pl_c" }, { player_id: "pl_d", virtual: null }, { player_id: "pl_e", virtual: { x: NaN, y: 0, heading: 0 } }, null,
] });
const others = client.world.at(10 + WorldView.DELAY);
assert.deepEqual(others.map((o) => o.player_id), ["pl_b"]);
sockets[0].receive({ type: "world", server_time: 11, players: "nonsense" });
assert.equal(client.world.at(11).length, 1);

// Poses: at most MAX_POSE_HZ a second go out, whatever the caller's frame rate.
const p = { x: 1, y: 1, heading: 0 };
let sent = 0;
const t0 = performance.now();
while (performance.now() - t0 < 250) { if (client.pose(p, p)) sent += 1; await new Promise((r) => setTimeout(r, 1)); }
assert.ok(sent <= MAX_POSE_HZ * 0.25 + 2 && sent >= 10, `${sent} poses in 0.25 s`);

// close() before a welcome settles the join: rejected, not pending for ever.
const again = client.connect("ws://x/2", { seat_token: "u" });
await tick();
client.close();
await assert.rejects(again, /closed before the welcome/);
console.log("ok");
