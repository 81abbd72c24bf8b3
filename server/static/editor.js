import { drawRoom, makeView } from "/static/draw.js";
import { api } from "/client/fairwalk.js";

const canvas = document.getElementById("canvas");
const ctx = canvas.getContext("2d");
const text = document.getElementById("layout");
const errorBox = document.getElementById("error");
const statusBox = document.getElementById("status");
// The drawn area: the layout's bounds with a margin, at least 10 m across, so a room
// anywhere (centred on the origin, as WebXR and Unity give them) is in view.
function extent() {
  const pts = layout.boundary.length ? layout.boundary : [[0, 0], [10, 10]];
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  const cx = (Math.min(...xs) + Math.max(...xs)) / 2, cy = (Math.min(...ys) + Math.max(...ys)) / 2;
  const side = Math.max(10, Math.max(...xs) - Math.min(...xs) + 2, Math.max(...ys) - Math.min(...ys) + 2);
  const half = Math.ceil(side / 2);
  return [Math.floor(cx) - half, Math.floor(cy) - half, Math.floor(cx) + half, Math.floor(cy) + half];
}
const state = (window.editor = { extent: null });
let layout = { boundary: [[0, 0], [6, 0], [6, 4], [0, 4]], obstacles: [] };
let preview = null;

function syncText() { text.value = JSON.stringify(layout, null, 1); }

function readText() {
  try {
    const parsed = JSON.parse(text.value);
    // A pasted WebXR (or Unity) floor outline, {x, z} points, in FairWalk's frame.
    const floor = parsed.bounds_geometry
      ? parsed.bounds_geometry.map((p) => [p.x, parsed.frame === "unity" ? p.z : -p.z])
      : null;
    layout = { boundary: floor || parsed.boundary || [], obstacles: parsed.obstacles || [] };
    if (parsed.name && !document.getElementById("name").value) document.getElementById("name").value = parsed.name;
    return true;
  } catch (err) {
    errorBox.textContent = `The layout is not valid JSON: ${err.message}`;
    return false;
  }
}

function draw() {
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const box = (state.extent = extent());
  const view = makeView(canvas, box, 0.3);
  const [x0, y0, x1, y1] = box;
  ctx.strokeStyle = "#e1e6ec"; ctx.lineWidth = 1;
  for (let m = x0; m <= x1; m++) { ctx.beginPath(); ctx.moveTo(view.x(m), view.y(y0)); ctx.lineTo(view.x(m), view.y(y1)); ctx.stroke(); }
  for (let m = y0; m <= y1; m++) { ctx.beginPath(); ctx.moveTo(view.x(x0), view.y(m)); ctx.lineTo(view.x(x1), view.y(m)); ctx.stroke(); }
  if (layout.boundary.length >= 2) {
    const shown = preview ? { boundary: preview.boundary, obstacles: preview.obstacles } : layout;
    drawRoom(ctx, view, shown, { skeleton: preview && preview.skeleton, score: document.getElementById("heat").value });
  }
  for (const [x, y] of layout.boundary) { ctx.fillStyle = "#274b7a"; ctx.fillRect(view.x(x) - 3, view.y(y) - 3, 6, 6); }
}

canvas.addEventListener("click", (ev) => {
  const rect = canvas.getBoundingClientRect();
  const view = makeView(canvas, state.extent || extent(), 0.3);
  const [x, y] = view.toWorld(ev.clientX - rect.left, ev.clientY - rect.top).map((v) => Math.round(v * 10) / 10);
  const mode = document.querySelector("input[name=mode]:checked").value;
  if (mode === "boundary") layout.boundary.push([x, y]);
  else {
    if (!layout._drawing) { layout.obstacles.push([]); layout._drawing = true; }
    layout.obstacles[layout.obstacles.length - 1].push([x, y]);
  }
  preview = null; syncText(); draw();
});
document.querySelectorAll("input[name=mode]").forEach((el) => el.addEventListener("change", () => { delete layout._drawing; }));
document.getElementById("clear").onclick = () => { layout = { boundary: [], obstacles: [] }; preview = null; syncText(); draw(); };
document.getElementById("heat").onchange = draw;
text.addEventListener("input", () => { preview = null; if (readText()) { errorBox.textContent = ""; draw(); } });

function body() {
  const { boundary, obstacles } = layout;
  return { name: document.getElementById("name").value, boundary, obstacles };
}

// A server key in the page's address (?key=) where the service has API keys.
const key = new URLSearchParams(location.search).get("key") || undefined;

// Every answer the server refuses (a 422 naming a malformed point, a 429, a 503) shows in
// the error box, as the validation's own verdict does.
document.getElementById("validate").onclick = async () => {
  statusBox.textContent = ""; errorBox.textContent = "";
  if (!readText()) return;
  try {
    const res = await api("POST", "/v1/spaces/validate", body(), key);
    if (!res.valid) { errorBox.textContent = res.error; preview = null; }
    else {
      preview = res;
      const cells = res.skeleton ? `${res.skeleton.positions.length} skeleton cells` : "too large to preview the skeleton";
      statusBox.textContent = `Valid: ${res.area.toFixed(2)} m² walkable, ${cells}.`;
    }
  } catch (err) {
    errorBox.textContent = err.message; preview = null;
  }
  draw();
};

document.getElementById("save").onclick = async () => {
  statusBox.textContent = ""; errorBox.textContent = "";
  if (!readText()) return;
  try {
    // Ask the server first, so a broken layout shows its message without a failed upload.
    const check = await api("POST", "/v1/spaces/validate", body(), key);
    if (!check.valid) { errorBox.textContent = check.error; return; }
    const saved = await api("POST", "/v1/spaces", body(), key);
    statusBox.textContent = `Saved as ${saved.id} (${saved.area.toFixed(2)} m², table built in ${saved.table.build_ms} ms).`;
    statusBox.dataset.spaceId = saved.id;
  } catch (err) {
    errorBox.textContent = err.message;
  }
};

syncText();
draw();
