// fmcw live page: draws the frames that arrive over the WebSocket /ws.
"use strict";
const COLORS = { r1: "#3399ff", r2: "#ff9900", skeleton: "#00ff00", joint: "#00ff00", truth: "#ffffff",
                 radar: "#ff00ff", fov: "rgba(255,0,255,0.35)", grid: "#2a2a2a", text: "#999", note: "#ccc" };
let setup = { bones: [], radars: [], extent_m: { x: [-2.5, 2.5], y: [0, 5], z: [-0.5, 2.5] } };
let last = null, frames = 0;
window.liveFrames = 0;   // for tests: frames drawn
window.liveText = {};    // for tests: the text drawn on each canvas, {canvas id: [{text, x, y, w, h}]}

// a canvas' plot area: margins for the tick numbers (left, bottom), the rest for the data
const MARGIN = { left: 34, bottom: 22, top: 6, right: 8 };

function view(canvas, hRange, vRange) {
  const w = canvas.width, h = canvas.height;
  const aw = w - MARGIN.left - MARGIN.right, ah = h - MARGIN.top - MARGIN.bottom;
  const s = Math.min(aw / (hRange[1] - hRange[0]), ah / (vRange[1] - vRange[0]));
  const x0 = MARGIN.left, y0 = MARGIN.top + ah;
  return { ctx: canvas.getContext("2d"), id: canvas.id, w, h, s, x0, y0,
           x1: x0 + (hRange[1] - hRange[0]) * s, y1: y0 - (vRange[1] - vRange[0]) * s,
           px: (a) => x0 + (a - hRange[0]) * s, py: (b) => y0 - (b - vRange[0]) * s };
}

// every text goes through here: drawn, and its box kept for the tests (window.liveText)
function label(c, id, text, x, y, align = "left", baseline = "alphabetic") {
  c.textAlign = align; c.textBaseline = baseline; c.fillText(text, x, y);
  const m = c.measureText(text), asc = m.actualBoundingBoxAscent, desc = m.actualBoundingBoxDescent;
  const left = align === "center" ? x - m.width / 2 : align === "right" ? x - m.width : x;
  const top = baseline === "top" ? y : baseline === "middle" ? y - (asc + desc) / 2 : y - asc;
  (window.liveText[id] = window.liveText[id] || []).push({ text, x: left, y: top, w: m.width, h: asc + desc });
  c.textAlign = "left"; c.textBaseline = "alphabetic";
}

function resetText(id) { window.liveText[id] = []; }

function clear(v, hRange, vRange, hName, vName) {
  const c = v.ctx;
  resetText(v.id);
  c.fillStyle = "#000"; c.fillRect(0, 0, v.w, v.h);
  c.strokeStyle = COLORS.grid; c.lineWidth = 1; c.font = "11px monospace"; c.fillStyle = COLORS.text;
  for (let a = Math.ceil(hRange[0]); a <= hRange[1]; a++) {
    c.beginPath(); c.moveTo(v.px(a), v.y1); c.lineTo(v.px(a), v.y0); c.stroke();
    label(c, v.id, `${a}`, v.px(a), v.y0 + 4, "center", "top");
  }
  for (let b = Math.ceil(vRange[0]); b <= vRange[1]; b++) {
    c.beginPath(); c.moveTo(v.x0, v.py(b)); c.lineTo(v.x1, v.py(b)); c.stroke();
    label(c, v.id, `${b}`, v.x0 - 4, v.py(b), "right", "middle");
  }
  label(c, v.id, `${hName} (m)`, v.x1, v.y0 - 4, "right");
  label(c, v.id, `${vName} (m)`, v.x0 + 4, v.y1 + 12);
  c.save(); c.beginPath(); c.rect(v.x0, v.y1, v.x1 - v.x0, v.y0 - v.y1); c.clip();   // data stays in the area
}

// axes: [i, j] picks world coordinates for horizontal and vertical; fov: which half-angle
function drawRadars(v, i, j, key) {
  const c = v.ctx;
  setup.radars.forEach((r, k) => {
    const p = r.position_m, b = r.boresight, half = r[key] * Math.PI / 180, reach = 6;
    const ang = Math.atan2(b[j], b[i]);
    c.fillStyle = COLORS.fov; c.beginPath(); c.moveTo(v.px(p[i]), v.py(p[j]));
    c.lineTo(v.px(p[i] + reach * Math.cos(ang - half)), v.py(p[j] + reach * Math.sin(ang - half)));
    c.lineTo(v.px(p[i] + reach * Math.cos(ang + half)), v.py(p[j] + reach * Math.sin(ang + half)));
    c.closePath(); c.globalAlpha = 0.25; c.fill(); c.globalAlpha = 1.0;
    const colour = r.name === "R-2" ? COLORS.r2 : COLORS.r1;
    c.fillStyle = colour; c.fillRect(v.px(p[i]) - 5, v.py(p[j]) - 5, 10, 10);
    // radars at one place (the paper's) get their names one below the other, not on top
    c.font = "12px monospace";
    label(c, v.id, r.name, v.px(p[i]) + 8, v.py(p[j]) - 8 + 15 * k, "left", "middle");
  });
}

function drawPoints(v, pts, i, j, color) {
  const c = v.ctx; c.fillStyle = color;
  for (const q of pts) c.fillRect(v.px(q[i]) - 3, v.py(q[j]) - 3, 6, 6);
}

function drawSkeleton(v, joints, i, j, colour, width) {
  const c = v.ctx; c.strokeStyle = colour; c.lineWidth = width;
  for (const [a, b] of setup.bones) {
    c.beginPath(); c.moveTo(v.px(joints[a][i]), v.py(joints[a][j])); c.lineTo(v.px(joints[b][i]), v.py(joints[b][j])); c.stroke();
  }
  c.fillStyle = colour;
  for (const q of joints) c.fillRect(v.px(q[i]) - 2, v.py(q[j]) - 2, 4, 4);
}

// a track's colour, the same for its ring, its id and its skeleton (by id: stable while the track lives)
const TRACK_COLOURS = ["#ffff00", "#ff4fd8", "#00e5ff", "#ff7043", "#b388ff", "#76ff03", "#ffd180", "#18ffff"];
function trackColour(id) { return TRACK_COLOURS[id % TRACK_COLOURS.length]; }

// tracks: [[id, x, y, z], ...] of fmcw live --tracks, a ring and the id at each person
function drawTracks(v, tracks, i, j) {
  if (!tracks) return;
  const c = v.ctx; c.lineWidth = 2;
  for (const t of tracks) {
    const h = v.px(t[1 + i]), w = v.py(t[1 + j]);
    c.strokeStyle = trackColour(t[0]); c.fillStyle = trackColour(t[0]);
    c.beginPath(); c.arc(h, w, 0.3 * v.s, 0, 2 * Math.PI); c.stroke();
    c.fillText(`#${t[0]}`, h + 0.3 * v.s + 3, w - 3);
  }
}

// people: [[id, joints], ...] of fmcw live --tracks, each track's own skeleton in its colour
window.trackColour = trackColour;   // for tests: which colour a track's ring and skeleton are drawn in
function drawPeople(v, people, i, j) {
  if (!people) return;
  for (const [id, joints] of people) drawSkeleton(v, joints, i, j, trackColour(id), 3);
}

// nice tick values over [lo, hi]: about n of them, at 1, 2 or 5 times a power of ten
function ticks(lo, hi, n) {
  const raw = (hi - lo) / n, p = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map((m) => m * p).find((st) => st >= raw);
  const out = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + 1e-9 * step; t += step) out.push(Math.round(t / step) * step);
  return { values: out, digits: Math.max(0, -Math.floor(Math.log10(step))) };
}

const RD = { left: 36, bottom: 34, top: 8, right: 62 };

function drawRd(msg) {
  const cv = document.getElementById("rd"), c = cv.getContext("2d");
  resetText("rd");
  c.fillStyle = "#000"; c.fillRect(0, 0, cv.width, cv.height);
  c.font = "11px monospace"; c.fillStyle = COLORS.text;
  if (!msg.rd) { label(c, "rd", "(point source: no ADC)", 10, 20); return; }
  const [nr, nd] = msg.rd.shape, bytes = atob(msg.rd.data);
  const img = c.createImageData(nd, nr);
  for (let r = 0; r < nr; r++) for (let d = 0; d < nd; d++) {
    const g = bytes.charCodeAt(r * nd + d), k = ((nr - 1 - r) * nd + d) * 4;   // range up
    img.data[k] = g; img.data[k + 1] = g; img.data[k + 2] = g; img.data[k + 3] = 255;
  }
  const tmp = document.createElement("canvas"); tmp.width = nd; tmp.height = nr;
  tmp.getContext("2d").putImageData(img, 0, 0);
  const x0 = RD.left, y0 = RD.top, w = cv.width - RD.left - RD.right, h = cv.height - RD.top - RD.bottom;
  c.imageSmoothingEnabled = false; c.drawImage(tmp, x0, y0, w, h);
  // axes: radial velocity across, range up, in the units the chain's bins give
  const [v0, v1] = msg.rd.velocity_mps, [r0, r1] = msg.rd.range_m;
  c.strokeStyle = COLORS.text; c.fillStyle = COLORS.text;
  const tv = ticks(v0, v1, 4);
  for (const t of tv.values) {
    const x = x0 + (t - v0) / (v1 - v0) * w;
    c.beginPath(); c.moveTo(x, y0 + h); c.lineTo(x, y0 + h + 3); c.stroke();
    label(c, "rd", t.toFixed(tv.digits), x, y0 + h + 5, "center", "top");
  }
  label(c, "rd", "radial velocity (m/s, + away)", x0 + w / 2, cv.height - 2, "center", "alphabetic");
  const tr = ticks(r0, r1, 5);
  for (const t of tr.values) {
    const y = y0 + h - (t - r0) / (r1 - r0) * h;
    c.beginPath(); c.moveTo(x0 - 3, y); c.lineTo(x0, y); c.stroke();
    label(c, "rd", t.toFixed(tr.digits), x0 - 5, y, "right", "middle");
  }
  c.save(); c.translate(10, y0 + h / 2); c.rotate(-Math.PI / 2);
  c.textAlign = "center"; c.fillText("range (m)", 0, 0); c.restore();
  (window.liveText.rd = window.liveText.rd || []).push({ text: "range (m)", x: 2, y: y0, w: 10, h: h });
  // the colour scale: grey 0..255 is the mean channel power from db[0] to db[1]
  const [d0, d1] = msg.rd.db, bx = x0 + w + 8, bw = 10;
  for (let y = 0; y < h; y++) {
    const g = Math.round(255 * (1 - y / (h - 1)));
    c.fillStyle = `rgb(${g},${g},${g})`; c.fillRect(bx, y0 + y, bw, 1);
  }
  c.fillStyle = COLORS.text; c.strokeStyle = COLORS.text; c.strokeRect(bx, y0, bw, h);
  const td = ticks(d0, d1, 4);
  for (const t of td.values) {
    const y = y0 + h - (t - d0) / (d1 - d0) * h;
    label(c, "rd", t.toFixed(td.digits), bx + bw + 3, y, "left", "middle");
  }
  label(c, "rd", "dB", bx, cv.height - 2, "left", "alphabetic");
}

function fmt(x) { return x === null || x === undefined ? "-" : x.toFixed(2); }

function drawStats(m) {
  if (!m) return;
  const f = m.flow;
  let s = `skeletons out ${m.skeletons} in ${m.elapsed_s.toFixed(1)} s\n`;
  s += `  ${fmt(m.mean_fps)} per s on average, ${fmt(m.fps)} per s lately\n`;
  if (f) {
    // the counts add up: what is not yet paired, dropped or out is still on its way through the stages
    for (const [r, c] of Object.entries(f.radars))
      s += `${r} in ${c.frames_in}: ${c.paired} paired, ${c.unmatched} unmatched,\n` +
           `      dropped ${c.dropped_in} at input, ${c.dropped_assoc} at association` +
           (c.pending + c.in_stages ? `, ${c.pending + c.in_stages} on the way` : "") + `\n`;
    s += `pairs ${f.pairs}: ${f.skeletons} skeletons, ${f.dropped_pose} dropped at pose` +
         (f.pose_in_stages ? `, ${f.pose_in_stages} on the way` : "") + `\n`;
  }
  s += `stage        median ms   p99 ms\n`;
  for (const [k, v] of Object.entries(m.stages)) s += `${k.padEnd(12)} ${fmt(v.median_ms).padStart(9)} ${fmt(v.p99_ms).padStart(8)}\n`;
  document.getElementById("stats").textContent = s;
}

function views() {
  const e = setup.extent_m;
  return [[view(document.getElementById("top"), e.x, e.y), e.x, e.y, 0, 1, "fov_azimuth_deg", "x", "y"],
          [view(document.getElementById("side"), e.y, e.z), e.y, e.z, 1, 2, "fov_elevation_deg", "y", "z"]];
}

// before the first frame: the grids, the radars and a note, not black canvases
function drawWaiting() {
  for (const [v, h, vr, i, j, key, hn, vn] of views()) {
    clear(v, h, vr, hn, vn); drawRadars(v, i, j, key); v.ctx.restore();
    v.ctx.fillStyle = COLORS.note; v.ctx.font = "14px monospace";
    label(v.ctx, v.id, "waiting for frames…", (v.x0 + v.x1) / 2, (v.y0 + v.y1) / 2, "center", "middle");
  }
  const rd = document.getElementById("rd"), c = rd.getContext("2d");
  resetText("rd"); c.fillStyle = "#000"; c.fillRect(0, 0, rd.width, rd.height);
  c.fillStyle = COLORS.note; c.font = "14px monospace";
  label(c, "rd", "waiting for frames…", rd.width / 2, rd.height / 2, "center", "middle");
  document.getElementById("note").textContent = "waiting for frames…";
}

function draw() {
  requestAnimationFrame(draw);
  if (!last) { if (frames === 0) drawWaiting(); return; }
  const msg = last; last = null;
  window.liveLast = msg;   // for tests: the message drawn last
  for (const [v, h, vr, i, j, key, hn, vn] of views()) {
    clear(v, h, vr, hn, vn); drawRadars(v, i, j, key);
    drawPoints(v, msg.r1, i, j, COLORS.r1); drawPoints(v, msg.r2, i, j, COLORS.r2);
    if (msg.truth) drawSkeleton(v, msg.truth, i, j, COLORS.truth, 2);
    if (msg.joints) drawSkeleton(v, msg.joints, i, j, COLORS.skeleton, 4);
    drawPeople(v, msg.people, i, j); drawTracks(v, msg.tracks, i, j);
    v.ctx.restore();
  }
  document.getElementById("truth").style.display = msg.truth ? "inline" : "none";
  document.getElementById("note").textContent = `frame ${msg.frame}`;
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
