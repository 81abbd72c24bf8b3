// The README's example, type-checked against fairwalk.d.ts by tests/test_client_library.py.
import { FairWalkClient, type Pose2D } from "./fairwalk.js";

declare const seat: { ws_url: string; seat_token: string }; // from the game's backend
declare function trackedPoses(): { physical: Pose2D; virtual: Pose2D };
declare function showTurnArrow(heading: number | null): void;

const client = new FairWalkClient();
let gains = { curvature: 0, translation: 1 };
client.on("gains", (m) => { gains = { curvature: m.curvature, translation: m.translation }; });
client.on("reset", (m) => showTurnArrow(m.heading)); // stop, turn to m.heading, then:
client.on("resume", () => showTurnArrow(null));
client.on("event", (m) => console.log(`${m.sender}: ${m.name}`, m.data));
await client.connect(seat.ws_url, { seat_token: seat.seat_token });
setInterval(() => {
  const { physical, virtual } = trackedPoses(); // apply gains to get virtual from physical
  client.pose(physical, virtual);
  for (const other of client.others()) console.log(other.name, other.virtual.x, other.virtual.y);
}, 1000 / 60);
client.setProps({ door: "open" }, client.props.version); // compare-and-set
client.event("wave", { hand: "left" });
void gains;
