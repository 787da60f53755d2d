// The sketch pad: draw typed boxes (or strokes, or upload a photo), build on the server, show the answer.
// Coordinates are the canvas's own pixels (y down), which is what the server's vector sketch gets.
"use strict";

const SNAP_PX = 5;        // an edge within this many pixels of another box's edge, centre or the table snaps to it
const MIN_BOX_PX = 4;     // a smaller drag is a click, not a box
const HANDLE_PX = 7;      // corner handles of the selected box
const POLL_MS = 250;

const $ = (id) => document.getElementById(id);
const canvas = $("canvas");
const ctx = canvas.getContext("2d");
const pad = {
  library: null, type: null, tool: "box",
  boxes: [], strokes: [], background: null, selected: -1, drag: null,
  job: null, build: null, builtDrawing: null,
  settled: 0,  // how many Build or Execute presses have come to an end (a result, a refusal or an error)
};

// --- small helpers ---------------------------------------------------------------------------------------
const sleep = (ms) => new Promise((done) => setTimeout(done, ms));
const cm = (m) => +(m * 100).toFixed(1);
const round1 = (v) => Math.round(v * 10) / 10;

function say(text, kind = "info") {
  const m = $("message");
  m.textContent = text;
  m.className = kind;
}

async function api(url, options = {}) {
  let response;
  try {
    response = await fetch(url, options);
  } catch (e) {
    throw new Error("the server does not answer (is `stackitup serve` still running?)");
  }
  let data;
  try {
    data = await response.json();
  } catch (e) {
    throw new Error(`the server answered ${response.status} without a message`);
  }
  if (!response.ok) throw new Error(data.error || `error ${response.status}`);
  return data;
}

function typeInfo(name) {
  return pad.library ? pad.library.types.find((t) => t.name === name) : undefined;
}
const colourOf = (name) => (typeInfo(name) ? typeInfo(name).color : "#222222");
const drawing = () => JSON.stringify(pad.boxes.map((b) => [b.x0, b.y0, b.x1, b.y1, b.type]));

// --- the library and its palette -------------------------------------------------------------------------
function showLibrary(view) {
  pad.library = view;
  $("library-name").textContent = view.name;
  $("library-name").title = view.source;
  if (pad.type === null || !typeInfo(pad.type)) pad.type = view.types.length ? view.types[0].name : null;
  let retyped = 0;
  for (const b of pad.boxes) if (b.type !== null && !typeInfo(b.type)) { b.type = null; retyped++; }
  if (retyped) say(`${retyped} box(es) had a type this library lacks; they are now "auto"`, "info");
  renderPalette();
  draw();
}

function renderPalette() {
  const el = $("palette");
  el.innerHTML = "";
  const entries = [{ name: null, label: "auto", color: "#222222", size: null },
    ...pad.library.types.map((t) => ({ name: t.name, label: t.name, color: t.color, size: t.size }))];
  for (const e of entries) {
    const b = document.createElement("button");
    b.className = "swatch" + (e.name === pad.type ? " active" : "");
    b.dataset.type = e.name === null ? "" : e.name;
    const swatch = document.createElement("i");
    swatch.style.background = e.color;
    b.append(swatch, e.label);
    if (e.size) {
      const small = document.createElement("small");
      small.textContent = `${cm(e.size[0])}×${cm(e.size[2])} cm`;
      b.append(" ", small);
      b.title = `${e.name}: ${e.size.map(cm).join(" × ")} cm (width × depth × height)`;
    } else {
      b.title = "the type is read from the box's proportions";
    }
    b.onclick = () => pickType(e.name);
    el.appendChild(b);
  }
}

function pickType(name) {  // the type of the next box; with Select, also the selected box's
  pad.type = name;
  if (pad.tool === "select" && pad.selected >= 0) {
    pad.boxes[pad.selected].type = name;
    markStale();
  }
  renderPalette();
  draw();
}

// --- drawing the canvas -----------------------------------------------------------------------------------
function tableY() {
  return pad.boxes.length ? Math.max(...pad.boxes.map((b) => Math.max(b.y0, b.y1))) : null;
}

function draw() {
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  if (pad.background) ctx.drawImage(pad.background, 0, 0, canvas.width, canvas.height);
  const table = tableY();
  if (table !== null) {
    ctx.save();
    ctx.setLineDash([6, 6]);
    ctx.strokeStyle = "#9aa0a6";
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(0, table + 0.5);
    ctx.lineTo(canvas.width, table + 0.5);
    ctx.stroke();
    ctx.restore();
  }
  for (const s of pad.strokes) drawStroke(ctx, s);
  pad.boxes.forEach((b, i) => drawBox(b, i === pad.selected));
  const d = pad.drag;
  if (d && d.kind === "new") drawBox({ ...normalised(d.box), type: pad.type }, false, true);
  if (d && d.kind === "pen") drawStroke(ctx, d.stroke);
}

function drawStroke(c, s) {
  if (s.points.length < 2) return;
  c.save();
  c.strokeStyle = s.color;
  c.lineWidth = 3;
  c.lineCap = c.lineJoin = "round";
  c.beginPath();
  c.moveTo(s.points[0].x, s.points[0].y);
  for (const p of s.points.slice(1)) c.lineTo(p.x, p.y);
  c.stroke();
  c.restore();
}

function drawBox(b, selected, preview = false) {
  const colour = colourOf(b.type);
  const [x, y, w, h] = [b.x0, b.y0, b.x1 - b.x0, b.y1 - b.y0];
  ctx.save();
  ctx.globalAlpha = 0.16;
  ctx.fillStyle = colour;
  ctx.fillRect(x, y, w, h);
  ctx.globalAlpha = 1;
  ctx.strokeStyle = colour;
  ctx.lineWidth = 3;
  if (preview || b.type === null) ctx.setLineDash([7, 4]);
  ctx.strokeRect(x, y, w, h);
  ctx.setLineDash([]);
  ctx.fillStyle = "#333";
  ctx.font = "12px system-ui, sans-serif";
  if (w > 24 && h > 14) ctx.fillText(b.type === null ? "auto" : b.type, x + 4, y + 13, w - 8);
  if (selected) {
    ctx.strokeStyle = "#1f6feb";
    ctx.lineWidth = 1.5;
    ctx.setLineDash([4, 3]);
    ctx.strokeRect(x - 4, y - 4, w + 8, h + 8);
    ctx.setLineDash([]);
    ctx.fillStyle = "#1f6feb";
    for (const [cx, cy] of corners(b)) ctx.fillRect(cx - HANDLE_PX / 2, cy - HANDLE_PX / 2, HANDLE_PX, HANDLE_PX);
  }
  ctx.restore();
}

const corners = (b) => [[b.x0, b.y0], [b.x1, b.y0], [b.x0, b.y1], [b.x1, b.y1]];

function normalised(b) {
  return { x0: Math.min(b.x0, b.x1), y0: Math.min(b.y0, b.y1), x1: Math.max(b.x0, b.x1), y1: Math.max(b.y0, b.y1),
    type: b.type };
}

// --- snapping: an edge near another box's edge or centre line, or near the table, lands on it ---------------
function snapLines(except) {
  const xs = [], ys = [];
  pad.boxes.forEach((b, i) => {
    if (i === except) return;
    xs.push(b.x0, b.x1, (b.x0 + b.x1) / 2);
    ys.push(b.y0, b.y1);
  });
  return { xs, ys };
}

function snap(value, lines) {
  if (!$("snap").checked) return value;
  let best = value, gap = SNAP_PX;
  for (const v of lines) if (Math.abs(v - value) <= gap) { best = v; gap = Math.abs(v - value); }
  return best;
}

// The shift that snaps one of the given edges (the best one) of a moved box.
function snapShift(edges, lines) {
  if (!$("snap").checked) return 0;
  let shift = 0, gap = SNAP_PX + 1;
  for (const e of edges) for (const v of lines) if (Math.abs(v - e) < gap) { shift = v - e; gap = Math.abs(v - e); }
  return gap <= SNAP_PX ? shift : 0;
}

// --- pointer input ----------------------------------------------------------------------------------------
function at(event) {  // the canvas pixel under the pointer
  const r = canvas.getBoundingClientRect();
  return { x: Math.round((event.clientX - r.left) * canvas.width / r.width),
    y: Math.round((event.clientY - r.top) * canvas.height / r.height) };
}

function hit(p) {
  if (pad.selected >= 0) {
    const b = pad.boxes[pad.selected];
    const k = corners(b).findIndex(([cx, cy]) => Math.abs(cx - p.x) <= HANDLE_PX && Math.abs(cy - p.y) <= HANDLE_PX);
    if (k >= 0) return { index: pad.selected, corner: [k % 2 ? "x1" : "x0", k < 2 ? "y0" : "y1"] };
  }
  for (let i = pad.boxes.length - 1; i >= 0; i--) {
    const b = pad.boxes[i];
    if (p.x >= b.x0 && p.x <= b.x1 && p.y >= b.y0 && p.y <= b.y1) return { index: i, corner: null };
  }
  return null;
}

canvas.addEventListener("pointerdown", (event) => {
  if (event.button !== 0) return;
  canvas.setPointerCapture(event.pointerId);
  const p = at(event);
  if (pad.tool === "pen") {
    pad.drag = { kind: "pen", stroke: { color: colourOf(pad.type), points: [p] } };
  } else if (pad.tool === "box") {
    const lines = snapLines(-1);
    const x = snap(p.x, lines.xs), y = snap(p.y, lines.ys);
    pad.drag = { kind: "new", box: { x0: x, y0: y, x1: x, y1: y } };
  } else {
    const h = hit(p);
    pad.selected = h ? h.index : -1;
    if (h && h.corner) pad.drag = { kind: "resize", index: h.index, corner: h.corner };
    else if (h) {
      const b = pad.boxes[h.index];
      pad.drag = { kind: "move", index: h.index, dx: p.x - b.x0, dy: p.y - b.y0, w: b.x1 - b.x0, h: b.y1 - b.y0 };
    }
    if (pad.selected >= 0 && pad.boxes[pad.selected].type !== pad.type) {
      pad.type = pad.boxes[pad.selected].type;
      renderPalette();
    }
  }
  draw();
});

canvas.addEventListener("pointermove", (event) => {
  const d = pad.drag;
  if (!d) return;
  const p = at(event);
  if (d.kind === "pen") {
    d.stroke.points.push(p);
  } else if (d.kind === "new") {
    const lines = snapLines(-1);
    d.box.x1 = snap(p.x, lines.xs);
    d.box.y1 = snap(p.y, lines.ys);
  } else if (d.kind === "resize") {
    const b = pad.boxes[d.index], lines = snapLines(d.index);
    b[d.corner[0]] = snap(p.x, lines.xs);
    b[d.corner[1]] = snap(p.y, lines.ys);
  } else if (d.kind === "move") {
    const b = pad.boxes[d.index], lines = snapLines(d.index);
    let x0 = p.x - d.dx, y0 = p.y - d.dy;
    x0 += snapShift([x0, x0 + d.w, x0 + d.w / 2], lines.xs);
    y0 += snapShift([y0, y0 + d.h], lines.ys);
    Object.assign(b, { x0, y0, x1: x0 + d.w, y1: y0 + d.h });
  }
  draw();
});

function endDrag() {
  const d = pad.drag;
  pad.drag = null;
  if (!d) return;
  if (d.kind === "pen") {
    if (d.stroke.points.length > 1) pad.strokes.push(d.stroke);
  } else if (d.kind === "new") {
    const b = normalised({ ...d.box, type: pad.type });
    if (b.x1 - b.x0 >= MIN_BOX_PX && b.y1 - b.y0 >= MIN_BOX_PX) pad.boxes.push(b);
  } else if (d.kind === "resize") {
    pad.boxes[d.index] = normalised(pad.boxes[d.index]);
  }
  markStale();
  draw();
}
canvas.addEventListener("pointerup", endDrag);
canvas.addEventListener("pointercancel", endDrag);

function setTool(tool) {
  pad.tool = tool;
  if (tool !== "select") pad.selected = -1;
  draw();
  for (const t of ["box", "select", "pen"]) $(`tool-${t}`).classList.toggle("active", t === tool);
  canvas.style.cursor = tool === "select" ? "default" : "crosshair";
}
$("tool-box").onclick = () => setTool("box");
$("tool-select").onclick = () => setTool("select");
$("tool-pen").onclick = () => setTool("pen");

function deleteSelected() {
  if (pad.selected < 0) return;
  pad.boxes.splice(pad.selected, 1);
  pad.selected = -1;
  markStale();
  draw();
}
$("delete").onclick = deleteSelected;
$("clear").onclick = () => {
  Object.assign(pad, { boxes: [], strokes: [], background: null, selected: -1 });
  setCanvasSize(960, 640);
  markStale();
  say("");
  draw();
};
document.addEventListener("keydown", (event) => {
  if (event.target instanceof HTMLInputElement) return;
  if (event.key === "Delete" || event.key === "Backspace") { deleteSelected(); event.preventDefault(); }
  else if (event.key === "b") setTool("box");
  else if (event.key === "s") setTool("select");
  else if (event.key === "p") setTool("pen");
});

const VIEW_W = 960, VIEW_H = 720;  // the canvas is shown scaled to fit this (an uploaded photo may be 4000 px wide)

function setCanvasSize(width, height) {  // width x height canvas pixels: the sketch's own
  canvas.width = width;
  canvas.height = height;
  const scale = Math.min(VIEW_W / width, VIEW_H / height);
  canvas.style.width = `${Math.round(width * scale)}px`;
  canvas.style.height = `${Math.round(height * scale)}px`;
}

// --- the sketch reader: an uploaded photo or scan, or the pad's own strokes ---------------------------------
async function readSketch(blob, filename) {
  const form = new FormData();
  form.append("sketch", blob, filename);
  return api("/api/read", { method: "POST", body: form });
}

function addDetections(read, scale = 1, offset = { x: 0, y: 0 }) {
  for (const d of read.boxes) {
    const [x0, y0, x1, y1] = d.box;
    pad.boxes.push({ x0: x0 * scale + offset.x, y0: y0 * scale + offset.y, x1: x1 * scale + offset.x,
      y1: y1 * scale + offset.y, type: typeInfo(d.type) ? d.type : null });
  }
  const low = read.boxes.filter((d) => d.confidence < 0.5).length;
  const notes = [...read.warnings, ...(low ? [`${low} box(es) read with low confidence: check their types`] : [])];
  say(`read ${read.boxes.length} block(s); correct them with Select, then Build` +
      (notes.length ? ` — ${notes.join("; ")}` : ""), notes.length ? "error" : "info");
  markStale();
  draw();
}

$("upload-sketch").addEventListener("change", async (event) => {
  const file = event.target.files[0];
  event.target.value = "";
  if (!file) return;
  say(`reading ${file.name} …`);
  try {
    const read = await readSketch(file, file.name);
    pad.boxes = [];
    pad.strokes = [];
    pad.selected = -1;
    if (read.image) {
      const img = new Image();
      await new Promise((done, fail) => { img.onload = done; img.onerror = fail; img.src = read.image; });
      pad.background = img;
      setCanvasSize(read.width, read.height);
      addDetections(read);
    } else {  // a vector sketch: fit its boxes into the canvas
      pad.background = null;
      setCanvasSize(960, 640);
      const bs = read.boxes.map((d) => d.box);
      const x0 = Math.min(...bs.map((b) => b[0])), y0 = Math.min(...bs.map((b) => b[1]));
      const x1 = Math.max(...bs.map((b) => b[2])), y1 = Math.max(...bs.map((b) => b[3]));
      const scale = Math.min(1, 0.9 * canvas.width / (x1 - x0), 0.9 * canvas.height / (y1 - y0));
      addDetections(read, scale, { x: (canvas.width - (x1 - x0) * scale) / 2 - x0 * scale,
        y: 0.95 * canvas.height - y1 * scale });
    }
  } catch (e) {
    say(`${file.name}: ${e.message}`, "error");
  }
});

$("read-strokes").onclick = async () => {
  if (!pad.strokes.length) return say("no strokes to read: draw with the Pen first", "error");
  const off = document.createElement("canvas");
  off.width = canvas.width;
  off.height = canvas.height;
  const c = off.getContext("2d");
  c.fillStyle = "#ffffff";
  c.fillRect(0, 0, off.width, off.height);
  for (const s of pad.strokes) drawStroke(c, s);
  const blob = await new Promise((done) => off.toBlob(done, "image/png"));
  say("reading the strokes …");
  try {
    const read = await readSketch(blob, "strokes.png");
    pad.strokes = [];
    addDetections(read);
  } catch (e) {
    say(`the strokes: ${e.message}`, "error");
  }
};

$("upload-library").addEventListener("change", async (event) => {
  const file = event.target.files[0];
  event.target.value = "";
  if (!file) return;
  const form = new FormData();
  form.append("library", file, file.name);
  try {
    showLibrary(await api("/api/library", { method: "POST", body: form }));
    say(`library ${pad.library.name} loaded: ${pad.library.types.length} types`);
  } catch (e) {
    say(e.message, "error");
  }
});

// --- build, execute, cancel -------------------------------------------------------------------------------
function setVerdict(state, html) {
  const v = $("verdict");
  v.dataset.state = state;
  v.innerHTML = html;
}

function markStale() {
  if (pad.build && pad.builtDrawing !== drawing() && !$("verdict").querySelector(".stale")) {
    $("verdict").insertAdjacentHTML("beforeend", ' <span class="stale">(the drawing has changed since)</span>');
  }
}

function addProgress(line) {
  const li = document.createElement("li");
  li.textContent = line;
  $("progress").appendChild(li);
  li.scrollIntoView({ block: "nearest" });
}

function running(job) {
  pad.job = job;
  $("build").disabled = job !== null;
  $("cancel").hidden = job === null;
  $("execute").disabled = job !== null || !(pad.build && pad.build.result.order);
}

async function follow(jobId) {
  let since = 0;
  for (;;) {
    const view = await api(`/api/jobs/${jobId}?since=${since}`);
    view.messages.forEach(addProgress);
    since = view.next;
    if (view.state === "done" || view.state === "failed" || view.state === "cancelled") return view;
    await sleep(POLL_MS);
  }
}

function seed() {
  const text = $("seed").value.trim();
  if (!/^\d+$/.test(text)) throw new Error(`the seed must be a whole number >= 0, not "${text}"`);
  return Number(text);
}

const bust = (url) => `${url}${url.includes("?") ? "&" : "?"}t=${Date.now()}`;

async function buildOnce() {
  if (!pad.boxes.length) return say("nothing to build: draw at least one box", "error");
  let body;
  try {
    body = { seed: seed(), hidden_supports: $("hidden-supports").checked,
      boxes: pad.boxes.map((b) => ({ box: [round1(b.x0), round1(b.y0), round1(b.x1), round1(b.y1)],
        ...(b.type === null ? {} : { type: b.type }) })) };
  } catch (e) {
    return say(e.message, "error");
  }
  const submitted = drawing();
  $("progress").innerHTML = "";
  $("robot").hidden = true;
  say("");
  let view, started = false;
  try {
    const { job } = await api("/api/build", { method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body) });
    running(job);
    started = true;
    setVerdict("running", `building ${body.boxes.length} blocks …`);
    view = await follow(job);
  } catch (e) {  // refused (another job runs, bad boxes): the last result stays; lost: say so
    running(null);
    if (started) setVerdict("failed", "the build's state is unknown");
    return say(e.message, "error");
  }
  running(null);
  if (view.state !== "done") {
    setVerdict("failed", view.state === "cancelled" ? "cancelled" : "the build failed");
    return say(view.state === "cancelled" ? "the build was cancelled; the drawing is kept" : view.error, "error");
  }
  pad.build = view;
  pad.builtDrawing = submitted;
  showBuild(view);
  markStale();
}

function showBuild(view) {
  const r = view.result;
  const verdict = r.stable ? "stable" : "NOT stable";
  setVerdict(r.stable ? "stable" : "unstable",
    `<b>${verdict}</b>: <span id="block-count">${r.blocks}</span> blocks (${r.hidden} hidden), ` +
    `${Math.round(r.stability * 100)} % stay in the strict Drake check; ${r.stop_reason}; ` +
    `${view.seconds.toFixed(1)} s`);
  $("verdict").dataset.blocks = r.blocks;
  $("verdict").dataset.hidden = r.hidden;
  $("result").hidden = false;
  const files = r.files;
  $("front-view").src = files["front_view.png"] ? bust(files["front_view.png"]) : "";
  $("view3d").src = files["view3d.html"] || "about:blank";
  $("graph").src = files["graph.svg"] ? bust(files["graph.svg"]) : "";
  $("download-structure").href = files["structure.json"];
  $("download-zip").href = r.zip;
  if (r.warnings.length) say(r.warnings.join("; "), "error");
  $("execute").disabled = !r.order;
  $("execute").title = r.order ? "plan and simulate the FR3 building it (takes a few minutes)"
    : `the robot cannot build it: ${r.order_problem}`;
}

async function executeOnce() {
  if (!pad.build) return;
  $("progress").innerHTML = "";
  let view;
  try {
    const { job } = await api(`/api/jobs/${pad.build.id}/execute`, { method: "POST" });
    running(job);
    $("robot").hidden = false;
    $("robot-verdict").textContent = "the FR3 is building it …";
    view = await follow(job);
  } catch (e) {
    running(null);
    return say(e.message, "error");
  }
  running(null);
  if (view.state !== "done") {
    $("robot-verdict").textContent = view.state === "cancelled" ? "cancelled" : "the robot run failed";
    return say(view.state === "cancelled" ? "the robot run was cancelled" : view.error, "error");
  }
  const r = view.result;
  $("robot-verdict").textContent = `${r.success ? "built" : "FAILED to build"} ${r.blocks} blocks in order ` +
    `${r.order.join(", ")}: worst error ${r.worst_error_mm} mm, ${Math.round(r.standing * 100)} % standing, ` +
    `${r.collisions} collisions; ${r.sim_seconds} s of robot time in ${r.wall_seconds} s`;
  $("robot-verdict").dataset.state = r.success ? "built" : "failed";
  if (r.files["replay.html"]) $("replay").src = r.files["replay.html"];
}

const settling = (press) => async () => {
  try { await press(); } finally { pad.settled++; }
};
$("build").onclick = settling(buildOnce);
$("execute").onclick = settling(executeOnce);
$("cancel").onclick = async () => {
  if (!pad.job) return;
  say("cancelling at the next step …");
  try { await api(`/api/jobs/${pad.job}/cancel`, { method: "POST" }); } catch (e) { say(e.message, "error"); }
};

// --- start ------------------------------------------------------------------------------------------------
setCanvasSize(960, 640);
setTool("box");
draw();
api("/api/library").then(showLibrary).catch((e) => say(e.message, "error"));
