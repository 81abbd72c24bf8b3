// The browser client: desktop mode (keyboard, top-down view) and WebXR mode share the
// client library (clients/web/fairwalk.js). State for tests and tools is mirrored on window.fairwalk.
import { COLOURS, boundsOf, drawAgent, drawRoom, drawTrail, makeView } from "/static/draw.js";
import { Body, FairWalkClient, angleDiff, api } from "/client/fairwalk.js";

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
for (const key of ["room", "name", "space"]) if (params.get(key)) $(key).value = params.get(key);

const state = (window.fairwalk = { phase: "idle", resets: 0, resumes: 0, player_id: null, errors: [] });
const keys = new Set();
const WALK = 1.0; // virtual m/s
const TURN = Math.PI / 2; // rad/s
// A key in the page's address (?key=) where the service has API keys: it seats the player.
const key = params.get("key") || undefined;
const client = new FairWalkClient({ key });
let body = null, space = null, reset = null, gains = { curvature: 0, translation: 1 }, trail = [];
let target = null;

addEventListener("keydown", (ev) => { keys.add(ev.key.toLowerCase()); if (ev.key.startsWith("Arrow")) ev.preventDefault(); });
addEventListener("keyup", (ev) => keys.delete(ev.key.toLowerCase()));
const held = (...names) => names.some((n) => keys.has(n));

client.on("gains", (m) => { gains = m; state.segment = m.segment; $("gains").textContent = `gains: segment ${m.segment}, curvature ${m.curvature.toFixed(4)} /m, g_t ${m.translation.toFixed(2)}`; });
client.on("reset", (m) => {
  reset = m; state.phase = "resetting"; state.resets += 1; state.reset_heading = m.heading;
  $("reset-text").textContent = "Reset: stop and turn toward the arrow";
  $("reset-prompt").classList.add("visible");
});
// The turn toward the target is folded into the reset: after the resume the player faces
// it virtually (the view turns once, to the heading the reset message gave).
let faceAfterReset = null;
client.on("resume", (m) => { if (m.missed && m.virtual_heading != null) faceAfterReset = m.virtual_heading; if (reset && m.reset_id !== reset.reset_id) return; if (reset) faceAfterReset = reset.virtual_heading; reset = null; state.phase = "walking"; state.resumes += 1; $("reset-prompt").classList.remove("visible"); });
client.on("target", (m) => { target = [m.x, m.y]; });
client.on("error", (m) => { state.errors.push(m.code); $("error").textContent = `${m.code}: ${m.message}`; });
client.on("closed", (m) => { $("status").textContent = `Disconnected (${m.code}).`; state.phase = "closed"; });

async function spaceId() {
  if ($("space").value) return $("space").value;
  const w = Number($("width").value), d = Number($("depth").value);
  const created = await api("POST", "/v1/spaces", { name: `${w} x ${d} m (browser)`, boundary: [[0, 0], [w, 0], [w, d], [0, d]] }, key);
  return created.id;
}

async function join(xrSpaceId = null) {
  $("error").textContent = "";
  try {
    const sid = xrSpaceId || (await spaceId());
    const welcome = await client.join($("room").value, $("name").value, sid);
    space = welcome.space;
    const [minx, miny, maxx, maxy] = boundsOf(space.boundary);
    body = new Body((minx + maxx) / 2, (miny + maxy) / 2, 0);
    state.player_id = welcome.player_id; state.phase = "walking";
    $("status").textContent = `Joined room ${welcome.room_id} as ${welcome.player_id}.`;
    return welcome;
  } catch (err) {
    $("error").textContent = err.message;
    throw err;
  }
}

$("join").onclick = async () => {
  try { await join(); } catch { return; } // join() has shown the error on the page
  desktopLoop();
};

function drawArrow(heading) {
  const c = $("arrow"), ctx = c.getContext("2d");
  ctx.clearRect(0, 0, 60, 60);
  const rel = angleDiff(reset.heading, heading); // where to turn, relative to facing (up)
  ctx.save(); ctx.translate(30, 30); ctx.rotate(-rel);
  ctx.beginPath(); ctx.moveTo(0, -24); ctx.lineTo(10, -6); ctx.lineTo(-10, -6); ctx.closePath();
  ctx.fillStyle = "#fff"; ctx.fill(); ctx.fillRect(-3, -6, 6, 26);
  ctx.restore();
}

let last = performance.now();
// The next frame is asked for whatever this one meets: an exception in one frame (a
// message the page did not expect) must not stop the player's poses for good.
function desktopLoop() {
  try { desktopFrame(); } catch (err) { console.error("FairWalk /play: a frame failed", err); }
  if (state.phase !== "closed") requestAnimationFrame(desktopLoop);
}

function desktopFrame() {
  const now = performance.now();
  const dt = Math.min((now - last) / 1000, 0.1);
  last = now;
  const turn = (held("arrowleft", "a") ? 1 : 0) - (held("arrowright", "d") ? 1 : 0);
  if (faceAfterReset !== null) { body.vh = faceAfterReset; faceAfterReset = null; }
  if (reset) {
    // Frozen in the game world: only the body turns, toward the reset heading.
    body.ph += turn * TURN * dt;
    if (Math.abs(angleDiff(reset.heading, body.ph)) < (5 * Math.PI) / 180 && state.phase === "resetting") {
      client.send({ type: "reset_done", reset_id: reset.reset_id });
      state.phase = "waiting";
      $("reset-text").textContent = "Done: waiting for the other players";
    }
    drawArrow(body.ph);
  } else {
    body.turn(turn * TURN * dt, gains.rotation ?? 1);
    if (held("arrowup", "w")) {
      aimAhead();
      body.walk(WALK * dt, gains.curvature, gains.translation);
    }
  }
  client.pose(body.physical(), body.virtual());
  state.physical = body.physical();
  trail.push([body.px, body.py]); if (trail.length > 400) trail.shift();
  const canvas = $("room-view"), ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const view = makeView(canvas, boundsOf(space.boundary));
  drawRoom(ctx, view, space, { buffer: client.welcome.params.buffer });
  drawTrail(ctx, view, trail);
  drawAgent(ctx, view, body.px, body.py, body.ph);
  drawWorld();
}

// A walk segment (and its gains) starts when the player walks toward a target: in a room
// where clients set targets, walking aims at a point 6 m ahead, renewed when the player
// turns more than 10 degrees away from it or reaches it.
function aimAhead() {
  if (!client.welcome || client.welcome.target_mode !== "client") return;
  const off = target ? Math.abs(angleDiff(Math.atan2(target[1] - body.vy, target[0] - body.vx), body.vh)) : Infinity;
  const near = target ? Math.hypot(target[0] - body.vx, target[1] - body.vy) < 0.5 : true;
  if (off > (10 * Math.PI) / 180 || near) {
    target = [body.vx + 6 * Math.cos(body.vh), body.vy + 6 * Math.sin(body.vh)];
    client.send({ type: "target", x: target[0], y: target[1] });
  }
}

// The shared world, centred on you: the others' virtual poses, interpolated (never their rooms).
function drawWorld() {
  const others = client.others();
  state.others = others.map((o) => ({ player_id: o.player_id, name: o.name, x: o.virtual.x, y: o.virtual.y }));
  const canvas = $("world-view"), ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const side = 12;
  const view = makeView(canvas, [body.vx - side / 2, body.vy - side / 2, body.vx + side / 2, body.vy + side / 2], 0.5);
  drawAgent(ctx, view, body.vx, body.vy, body.vh, COLOURS[0], "you");
  others.forEach((o, i) => drawAgent(ctx, view, o.virtual.x, o.virtual.y, o.virtual.heading, COLOURS[(i + 1) % COLOURS.length], o.name));
  $("others").textContent = others.length ? `others: ${others.map((o) => `${o.name} (${o.phase})`).join(", ")}` : "others: nobody yet";
}

// -- WebXR (immersive-vr with a bounded floor). Not exercised by the tests: it needs a headset.
if (navigator.xr && navigator.xr.isSessionSupported) {
  navigator.xr.isSessionSupported("immersive-vr").then((ok) => { $("enter-vr").hidden = !ok; }).catch(() => {});
}

function yaw(q) {
  // Heading in our frame (counter-clockwise from +x, floor (x, -z)) of a WebXR orientation.
  const { x, y, z, w } = q;
  const fx = -2 * (x * z + w * y), fz = -(1 - 2 * (x * x + y * y)); // the view's -z axis
  return Math.atan2(-fz, fx);
}

$("enter-vr").onclick = async () => {
  const session = await navigator.xr.requestSession("immersive-vr", { requiredFeatures: ["bounded-floor"] });
  const glCanvas = document.createElement("canvas");
  const gl = glCanvas.getContext("webgl", { xrCompatible: true });
  session.updateRenderState({ baseLayer: new XRWebGLLayer(session, gl) });
  const floor = await session.requestReferenceSpace("bounded-floor");
  // The runtime's floor outline becomes the player's space; a runtime that has none (some
  // emulators) falls back to the layout chosen on the page.
  const bounds = floor.boundsGeometry || [];
  let sid = null;
  if (bounds.length >= 3) {
    const created = await api("POST", "/v1/spaces", { name: `${$("name").value} (WebXR)`, bounds_geometry: bounds.map((p) => ({ x: p.x, z: p.z })) }, key);
    sid = created.id;
  }
  await join(sid);
  state.xr = true;
  // Redirection as a rig offset: virtual = offset applied to the tracked pose. Each frame
  // the walked distance is scaled by g_t and the world turns by curvature x distance.
  let offset = { x: 0, y: 0, angle: 0 }, prev = null;
  const onFrame = (t, frame) => {
    session.requestAnimationFrame(onFrame);
    const pose = frame.getViewerPose(floor);
    if (!pose) return;
    const p = pose.transform.position;
    const phys = { x: p.x, y: -p.z, heading: yaw(pose.transform.orientation) };
    state.physical = phys; state.frames = (state.frames || 0) + 1;
    if (faceAfterReset !== null) { offset.angle = faceAfterReset - phys.heading; faceAfterReset = null; }
    if (prev && !reset) {
      const dx = phys.x - prev.x, dy = phys.y - prev.y, dist = Math.hypot(dx, dy);
      offset.angle -= gains.curvature * dist;
      // A rotation gain (fairwalk rooms, while turning to a target) scales the yaw change.
      offset.angle += ((gains.rotation ?? 1) - 1) * angleDiff(phys.heading, prev.heading);
      const c = Math.cos(offset.angle), s = Math.sin(offset.angle), g = gains.translation;
      offset.x += (c * dx - s * dy) * g; offset.y += (s * dx + c * dy) * g;
    }
    prev = phys;
    const virt = { x: offset.x, y: offset.y, heading: phys.heading + offset.angle };
    client.pose(phys, virt);
    const layer = session.renderState.baseLayer;
    gl.bindFramebuffer(gl.FRAMEBUFFER, layer.framebuffer);
    if (reset) gl.clearColor(0.7, 0.3, 0.1, 1); else gl.clearColor(0.1, 0.15, 0.25, 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
    if (reset && state.phase === "resetting" && Math.abs(angleDiff(reset.heading, phys.heading)) < 0.09) {
      client.send({ type: "reset_done", reset_id: reset.reset_id }); state.phase = "waiting";
    }
  };
  session.requestAnimationFrame(onFrame);
};
