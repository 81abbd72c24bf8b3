// Canvas drawing shared by the dashboard, the editor and the desktop client.
// World coordinates are metres, y up; the view flips y so the room reads as a floor plan.

export function makeView(canvas, bounds, margin = 0.6) {
  const [minx, miny, maxx, maxy] = bounds;
  const w = maxx - minx + 2 * margin;
  const h = maxy - miny + 2 * margin;
  const scale = Math.min(canvas.width / w, canvas.height / h);
  return {
    scale,
    x: (x) => (x - minx + margin) * scale,
    y: (y) => canvas.height - (y - miny + margin) * scale,
    toWorld: (px, py) => [px / scale + minx - margin, (canvas.height - py) / scale + miny - margin],
  };
}

export function boundsOf(points) {
  let minx = Infinity, miny = Infinity, maxx = -Infinity, maxy = -Infinity;
  for (const [x, y] of points) {
    minx = Math.min(minx, x); miny = Math.min(miny, y);
    maxx = Math.max(maxx, x); maxy = Math.max(maxy, y);
  }
  if (!isFinite(minx)) return [0, 0, 1, 1];
  return [minx, miny, maxx, maxy];
}

function ring(ctx, view, pts) {
  pts.forEach(([x, y], i) => (i ? ctx.lineTo(view.x(x), view.y(y)) : ctx.moveTo(view.x(x), view.y(y))));
  ctx.closePath();
}

function roomPath(ctx, view, space) {
  ctx.beginPath();
  ring(ctx, view, space.boundary);
  for (const o of space.obstacles || []) ring(ctx, view, o);
}

// Heat colours from pale to deep blue for values in [0, 1].
function heat(t) {
  const a = Math.max(0, Math.min(1, t));
  return `rgb(${Math.round(235 - 200 * a)}, ${Math.round(240 - 150 * a)}, ${Math.round(250 - 60 * a)})`;
}

export function drawRoom(ctx, view, space, { buffer = 0.4, skeleton = null, score = null, delta = 0.5 } = {}) {
  let legendTop = null;
  ctx.save();
  roomPath(ctx, view, space);
  ctx.fillStyle = "#eef2f7";
  ctx.fill("evenodd");
  ctx.clip("evenodd");
  if (skeleton && score && skeleton[score]) {
    const values = skeleton[score].map((v) => (v === null ? 0 : v));
    const top = Math.max(...values, 1e-9);
    const side = delta * view.scale;
    skeleton.positions.forEach(([x, y], i) => {
      ctx.fillStyle = heat(values[i] / top);
      ctx.fillRect(view.x(x) - side / 2, view.y(y) - side / 2, side, side);
    });
    legendTop = top;
  }
  // The reset buffer: a band along every wall and obstacle, inside the room.
  roomPath(ctx, view, space);
  ctx.lineWidth = 2 * buffer * view.scale;
  ctx.strokeStyle = "rgba(208, 138, 43, 0.28)";
  ctx.stroke();
  ctx.restore();
  for (const o of space.obstacles || []) {
    ctx.beginPath(); ring(ctx, view, o);
    ctx.fillStyle = "#9aa5b1"; ctx.fill();
  }
  roomPath(ctx, view, space);
  ctx.lineWidth = 2; ctx.strokeStyle = "#274b7a"; ctx.stroke();
  if (legendTop !== null) drawLegend(ctx, score, legendTop);
}

// What the heat colours mean: a bar from 0 to the largest value shown (seconds of walk).
function drawLegend(ctx, score, top) {
  const x = 10, y = ctx.canvas.height - 26, w = 120, h = 8;
  for (let i = 0; i < w; i++) { ctx.fillStyle = heat(i / (w - 1)); ctx.fillRect(x + i, y, 1, h); }
  ctx.strokeStyle = "#274b7a"; ctx.lineWidth = 1; ctx.strokeRect(x, y, w, h);
  ctx.fillStyle = "#274b7a"; ctx.font = "11px sans-serif";
  ctx.fillText("0", x, y + h + 12);
  ctx.fillText(`${top.toFixed(1)} s`, x + w - 24, y + h + 12);
  ctx.fillText(`${score} (walk time before a reset)`, x, y - 4);
}

export function drawAgent(ctx, view, x, y, heading, colour = "#c0392b", label = "") {
  const px = view.x(x), py = view.y(y);
  ctx.beginPath(); ctx.arc(px, py, 6, 0, 2 * Math.PI);
  ctx.fillStyle = colour; ctx.fill();
  ctx.beginPath(); ctx.moveTo(px, py);
  ctx.lineTo(px + 16 * Math.cos(heading), py - 16 * Math.sin(heading));
  ctx.lineWidth = 2; ctx.strokeStyle = colour; ctx.stroke();
  if (label) { ctx.fillStyle = "#1d2733"; ctx.font = "11px system-ui"; ctx.fillText(label, px + 8, py - 8); }
}

export function drawTrail(ctx, view, points, colour = "rgba(192, 57, 43, 0.45)") {
  if (points.length < 2) return;
  ctx.beginPath();
  points.forEach(([x, y], i) => (i ? ctx.lineTo(view.x(x), view.y(y)) : ctx.moveTo(view.x(x), view.y(y))));
  ctx.lineWidth = 1.5; ctx.strokeStyle = colour; ctx.stroke();
}

export function drawCross(ctx, view, x, y, colour = "#2d7a3a") {
  const px = view.x(x), py = view.y(y);
  ctx.beginPath();
  ctx.moveTo(px - 6, py - 6); ctx.lineTo(px + 6, py + 6);
  ctx.moveTo(px + 6, py - 6); ctx.lineTo(px - 6, py + 6);
  ctx.lineWidth = 2.5; ctx.strokeStyle = colour; ctx.stroke();
}

export const COLOURS = ["#c0392b", "#2471a3", "#229954", "#b9770e", "#7d3c98", "#17a589"];
