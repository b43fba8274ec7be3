// fmcw live page: draws the frames that arrive over the WebSocket /ws.
"use strict";
const COLORS = { r1: "#3399ff", r2: "#ff9900", skeleton: "#00ff00", joint: "#00ff00", radar: "#ff00ff",
                 fov: "rgba(255,0,255,0.35)", grid: "#222" };
let setup = { bones: [], radars: [], extent_m: { x: [-2.5, 2.5], y: [0, 5], z: [-0.5, 2.5] } };
let last = null, frames = 0;
window.liveFrames = 0;   // for tests: frames drawn

function view(canvas, hRange, vRange) {
  const w = canvas.width, h = canvas.height;
  const sx = w / (hRange[1] - hRange[0]), sy = h / (vRange[1] - vRange[0]);
  const s = Math.min(sx, sy);
  return { ctx: canvas.getContext("2d"), w, h,
           px: (a) => (a - hRange[0]) * s, py: (b) => h - (b - vRange[0]) * s, s };
}

function clear(v, hRange, vRange) {
  const c = v.ctx;
  c.fillStyle = "#000"; c.fillRect(0, 0, v.w, v.h);
  c.strokeStyle = COLORS.grid; c.lineWidth = 1;
  for (let a = Math.ceil(hRange[0]); a <= hRange[1]; a++) { c.beginPath(); c.moveTo(v.px(a), 0); c.lineTo(v.px(a), v.h); c.stroke(); }
  for (let b = Math.ceil(vRange[0]); b <= vRange[1]; b++) { c.beginPath(); c.moveTo(0, v.py(b)); c.lineTo(v.w, v.py(b)); c.stroke(); }
}

// axes: [i, j] picks world coordinates for horizontal and vertical; fov: which half-angle
function drawRadars(v, i, j, key) {
  const c = v.ctx;
  for (const r of setup.radars) {
    const p = r.position_m, b = r.boresight, half = r[key] * Math.PI / 180, reach = 6;
    const ang = Math.atan2(b[j], b[i]);
    c.fillStyle = COLORS.fov; c.beginPath(); c.moveTo(v.px(p[i]), v.py(p[j]));
    c.lineTo(v.px(p[i] + reach * Math.cos(ang - half)), v.py(p[j] + reach * Math.sin(ang - half)));
    c.lineTo(v.px(p[i] + reach * Math.cos(ang + half)), v.py(p[j] + reach * Math.sin(ang + half)));
    c.closePath(); c.globalAlpha = 0.25; c.fill(); c.globalAlpha = 1.0;
    c.fillStyle = COLORS.radar; c.fillRect(v.px(p[i]) - 5, v.py(p[j]) - 5, 10, 10);
    c.fillText(r.name, v.px(p[i]) + 8, v.py(p[j]) - 6);
  }
}

function drawPoints(v, pts, i, j, color) {
  const c = v.ctx; c.fillStyle = color;
  for (const q of pts) c.fillRect(v.px(q[i]) - 3, v.py(q[j]) - 3, 6, 6);
}

function drawSkeleton(v, joints, i, j) {
  const c = v.ctx; c.strokeStyle = COLORS.skeleton; c.lineWidth = 4;
  for (const [a, b] of setup.bones) {
    c.beginPath(); c.moveTo(v.px(joints[a][i]), v.py(joints[a][j])); c.lineTo(v.px(joints[b][i]), v.py(joints[b][j])); c.stroke();
  }
  c.fillStyle = COLORS.joint;
  for (const q of joints) c.fillRect(v.px(q[i]) - 3, v.py(q[j]) - 3, 6, 6);
}

// tracks: [[id, x, y, z], ...] of fmcw live --tracks, a ring and the id at each person
function drawTracks(v, tracks, i, j) {
  if (!tracks) return;
  const c = v.ctx; c.strokeStyle = "#ffff00"; c.fillStyle = "#ffff00"; c.lineWidth = 2;
  for (const t of tracks) {
    const h = v.px(t[1 + i]), w = v.py(t[1 + j]);
    c.beginPath(); c.arc(h, w, 0.3 * v.s, 0, 2 * Math.PI); c.stroke();
    c.fillText(`#${t[0]}`, h + 0.3 * v.s + 3, w - 3);
  }
}

function drawRd(msg) {
  const cv = document.getElementById("rd"), c = cv.getContext("2d");
  if (!msg.rd) { c.fillStyle = "#000"; c.fillRect(0, 0, cv.width, cv.height); c.fillStyle = "#666";
                 c.fillText("(point source: no ADC)", 10, 20); return; }
  const [nr, nd] = msg.rd.shape, bytes = atob(msg.rd.data);
  const img = c.createImageData(nd, nr);
  for (let r = 0; r < nr; r++) for (let d = 0; d < nd; d++) {
    const v = bytes.charCodeAt(r * nd + d), k = ((nr - 1 - r) * nd + d) * 4;   // range up
    img.data[k] = v; img.data[k + 1] = v; img.data[k + 2] = v; img.data[k + 3] = 255;
  }
  const tmp = document.createElement("canvas"); tmp.width = nd; tmp.height = nr;
  tmp.getContext("2d").putImageData(img, 0, 0);
  c.imageSmoothingEnabled = false; c.drawImage(tmp, 0, 0, cv.width, cv.height);
}

function fmt(x) { return x === null || x === undefined ? "-" : x.toFixed(2); }

function drawStats(m) {
  if (!m) return;
  let s = `fps ${fmt(m.fps)}   skeletons ${m.skeletons}   pairs ${m.pairs}\n`;
  s += `stage        median ms   p99 ms\n`;
  for (const [k, v] of Object.entries(m.stages)) s += `${k.padEnd(12)} ${fmt(v.median_ms).padStart(9)} ${fmt(v.p99_ms).padStart(8)}\n`;
  s += `drops  ` + Object.entries(m.drops).map(([k, v]) => `${k} ${v}`).join("  ") + "\n";
  s += `unmatched  R-1 ${m.unmatched["R-1"]}  R-2 ${m.unmatched["R-2"]}`;
  document.getElementById("stats").textContent = s;
}

function draw() {
  requestAnimationFrame(draw);
  if (!last) return;
  const msg = last; last = null;
  const e = setup.extent_m;
  const top = view(document.getElementById("top"), e.x, e.y);
  clear(top, e.x, e.y); drawRadars(top, 0, 1, "fov_azimuth_deg");
  drawPoints(top, msg.r1, 0, 1, COLORS.r1); drawPoints(top, msg.r2, 0, 1, COLORS.r2);
  if (msg.joints) drawSkeleton(top, msg.joints, 0, 1);
  drawTracks(top, msg.tracks, 0, 1);
  const side = view(document.getElementById("side"), e.y, e.z);
  clear(side, e.y, e.z); drawRadars(side, 1, 2, "fov_elevation_deg");
  drawPoints(side, msg.r1, 1, 2, COLORS.r1); drawPoints(side, msg.r2, 1, 2, COLORS.r2);
  if (msg.joints) drawSkeleton(side, msg.joints, 1, 2);
  drawTracks(side, msg.tracks, 1, 2);
  drawRd(msg); drawStats(msg.metrics);
  window.liveFrames = ++frames;
}

function connect() {
  // the run's token came in the page's URL (fmcw live prints it); the WebSocket needs it
  const token = new URLSearchParams(location.search).get("token") || "";
  const ws = new WebSocket(`ws://${location.host}/ws?token=${encodeURIComponent(token)}`);
  ws.onopen = () => { document.getElementById("status").textContent = "(connected)"; };
  ws.onclose = () => { document.getElementById("status").textContent = "(disconnected)"; setTimeout(connect, 1000); };
  ws.onmessage = (ev) => {
    const msg = JSON.parse(ev.data);
    if (msg.type === "setup") setup = msg; else last = msg;
  };
}
connect();
requestAnimationFrame(draw);
