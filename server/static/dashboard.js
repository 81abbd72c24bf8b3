import { COLOURS, boundsOf, drawAgent, drawCross, drawRoom, drawTrail, makeView } from "/static/draw.js";
import { api } from "/client/fairwalk.js";

const params = new URLSearchParams(location.search);
// A read key in the page's address (?key=) where the service has API keys.
const key = params.get("key") || undefined;
const roomRows = document.getElementById("room-rows");
const spaces = new Map(); // space id -> layout with skeleton (fetched once)
const trails = new Map(); // player id -> recent physical positions
let latest = null;
// State for tests and tools, as /play mirrors its own on window.fairwalk.
const state = (window.dashboard = { snapshots: 0 });

async function refreshRooms() {
  try {
    // The newest hundred: a long-running service keeps every room it ever had.
    const rooms = await api("GET", "/v1/rooms?order=newest&limit=100", undefined, key);
    roomRows.replaceChildren(...rooms.map((r) => {
      const tr = document.createElement("tr");
      tr.dataset.roomId = r.id;
      for (const v of [r.id, r.method, r.player_count, r.common_resets ?? "-", r.state]) {
        const td = document.createElement("td"); td.textContent = v; tr.append(td);
      }
      tr.children[3].className = "resets";
      tr.onclick = () => { location.search = new URLSearchParams({ room: r.id, ...(key ? { key } : {}) }).toString(); };
      return tr;
    }));
    document.getElementById("rooms-status").textContent = rooms.length ? "" : "No rooms yet: create one with POST /v1/rooms.";
  } catch (err) {
    document.getElementById("rooms-status").textContent = `Could not list rooms: ${err.message}`;
  }
}

async function space(id) {
  if (!spaces.has(id)) spaces.set(id, api("GET", `/v1/spaces/${encodeURIComponent(id)}`, undefined, key));
  return spaces.get(id);
}

function panelFor(player, index) {
  let panel = document.getElementById(`panel-${player.player_id}`);
  if (!panel) {
    panel = document.createElement("div");
    panel.className = "panel";
    panel.id = `panel-${player.player_id}`;
    panel.innerHTML = `<h3></h3><canvas width="300" height="300"></canvas><div class="meta"></div>`;
    document.getElementById("player-panels").append(panel);
  }
  panel.querySelector("h3").textContent = `${player.name} (${player.phase}${player.connected ? "" : ", offline"})`;
  panel.querySelector("h3").style.color = COLOURS[index % COLOURS.length];
  return panel;
}

async function drawPlayers(snap) {
  const heat = document.getElementById("heat").value;
  for (const [i, p] of snap.players.entries()) {
    const panel = panelFor(p, i);
    const layout = await space(p.space_id);
    const canvas = panel.querySelector("canvas");
    const ctx = canvas.getContext("2d");
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const view = makeView(canvas, boundsOf(layout.boundary));
    drawRoom(ctx, view, layout, { buffer: snap.params.buffer, skeleton: layout.skeleton, score: heat, delta: snap.params.delta });
    const trail = trails.get(p.player_id) || [];
    trail.push([p.physical[0], p.physical[1]]);
    if (trail.length > 300) trail.shift();
    trails.set(p.player_id, trail);
    drawTrail(ctx, view, trail);
    if (p.destination) drawCross(ctx, view, p.destination[0], p.destination[1]);
    drawAgent(ctx, view, p.physical[0], p.physical[1], p.physical[2], COLOURS[i % COLOURS.length]);
    const radius = p.gains.curvature === 0 ? "straight" : `r ${(1 / p.gains.curvature).toFixed(1)} m`;
    panel.querySelector(".meta").textContent =
      `gains: ${radius}, g_t ${p.gains.translation.toFixed(2)} | walked ${p.virtual_distance.toFixed(1)} m | resets caused ${p.resets_triggered}`;
  }
}

function drawVirtual(snap) {
  const canvas = document.getElementById("virtual");
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const pts = snap.players.flatMap((p) => [[p.virtual[0], p.virtual[1]], ...(p.target ? [p.target] : [])]);
  const [minx, miny, maxx, maxy] = boundsOf(pts);
  const side = Math.max(maxx - minx, maxy - miny, 6);
  const cx = (minx + maxx) / 2, cy = (miny + maxy) / 2;
  const view = makeView(canvas, [cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2], 1);
  snap.players.forEach((p, i) => {
    if (p.target) drawCross(ctx, view, p.target[0], p.target[1], COLOURS[i % COLOURS.length]);
    drawAgent(ctx, view, p.virtual[0], p.virtual[1], p.virtual[2], COLOURS[i % COLOURS.length], p.name);
  });
}

function drawTimeline(snap) {
  const names = Object.fromEntries(snap.players.map((p) => [p.player_id, p.name]));
  document.getElementById("timeline").replaceChildren(...snap.timeline.slice().reverse().map((e) => {
    const tr = document.createElement("tr");
    const duration = e.resumed ? `${(e.resumed - e.started).toFixed(1)} s` : "open";
    for (const v of [e.reset_id, names[e.cause] || e.cause, duration, e.missing.map((m) => names[m] || m).join(", ")]) {
      const td = document.createElement("td"); td.textContent = v; tr.append(td);
    }
    return tr;
  }));
}

function spectate(url) {
  if (key) url.searchParams.set("key", key);
  const ws = new WebSocket(url);
  // Refused (a missing or wrong key, a full room) or dropped: say so rather than go quiet.
  ws.onclose = (ev) => {
    const open = document.getElementById("reset-open");
    if (!open.textContent) open.textContent = `(not watching: the stream closed, code ${ev.code})`;
  };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "closed") { document.getElementById("reset-open").textContent = "(room closed)"; return; }
    if (msg.type === "error") {
      // In a cluster another process may hold the room: its message ends with the URL of
      // that process's spectator socket, which is where to watch from.
      const elsewhere = msg.code === "room_elsewhere" && msg.message.match(/(wss?:\/\/\S+)$/);
      if (elsewhere) { spectate(new URL(elsewhere[1])); return; }
      document.getElementById("reset-open").textContent = `(${msg.message})`;
      return;
    }
    latest = msg; state.snapshots += 1;
    document.getElementById("reset-count").textContent = msg.common_resets;
    document.getElementById("reset-open").textContent = msg.reset_open ? `(reset ${msg.reset_open} open)` : "";
  };
}

function watch(roomId) {
  document.getElementById("room-view").hidden = false;
  document.getElementById("room-id").textContent = roomId;
  const url = new URL(`/v1/rooms/${encodeURIComponent(roomId)}/spectate`, location.href);
  url.protocol = location.protocol === "https:" ? "wss:" : "ws:";
  spectate(url);
  const frame = async () => {
    if (latest) {
      const snap = latest; latest = null;
      await drawPlayers(snap); drawVirtual(snap); drawTimeline(snap);
    }
    requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
}

refreshRooms();
setInterval(refreshRooms, 1000);
if (params.get("room")) watch(params.get("room"));
