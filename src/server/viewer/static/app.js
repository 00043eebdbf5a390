// The page: wires the controls to the API calls and draws the answers.

import * as api from "./api.js";
import * as maps from "./maps.js";
import * as sim from "./sim.js";

// Errors the page hit, for people (the console) and for the browser tests (this list).
window.__viewerErrors = [];
window.addEventListener("error", (e) => window.__viewerErrors.push(String(e.message || e)));
window.addEventListener("unhandledrejection", (e) => window.__viewerErrors.push(String(e.reason)));
const consoleError = console.error.bind(console);
console.error = (...args) => {
  window.__viewerErrors.push(args.map(String).join(" "));
  consoleError(...args);
};

const $ = (id) => document.getElementById(id);
const GRID = 14;
const PATCH = 16;
const FRAME = 224;

const state = {
  openapi: null,
  samples: [],
  map: null, // {title, request, picture, width, height}
  visible: new Array(GRID * GRID).fill(true),
  framing: null,
  frames: null,
  truth: null, // {classes, w, h} for the planners
  nav: null,
  explore: null,
  robots: [],
  pickNext: "start",
};

// ---- status, errors, busy -------------------------------------------------------------

function showError(e) {
  const box = $("error");
  if (!e) {
    box.hidden = true;
    box.textContent = "";
    return;
  }
  box.hidden = false;
  box.textContent =
    e instanceof api.ApiFailure ? `${e.kind} (HTTP ${e.status}): ${e.message}` : String(e.message || e);
}

function status(text) {
  $("status").textContent = text;
}

let busy = 0;
async function task(label, fn) {
  busy++;
  document.body.dataset.busy = "1";
  status(`${label}\u2026`);
  try {
    const out = await fn();
    showError(null);
    status(`${label}: done`);
    return out;
  } catch (e) {
    showError(e);
    status(`${label}: failed`);
    return undefined;
  } finally {
    busy--;
    if (!busy) document.body.dataset.busy = "0";
  }
}

// ---- the API key ----------------------------------------------------------------------

function askForKey(reason) {
  const prompt = $("key-prompt");
  const input = $("key-prompt-input");
  $("key-prompt-reason").textContent = reason;
  prompt.hidden = false;
  input.value = "";
  input.focus();
  return new Promise((resolve) => {
    const done = (value) => {
      prompt.hidden = true;
      $("key-prompt-form").removeEventListener("submit", submit);
      $("key-prompt-cancel").removeEventListener("click", cancel);
      resolve(value);
    };
    const submit = (e) => {
      e.preventDefault();
      $("api-key").value = input.value;
      done(input.value);
    };
    const cancel = () => done(null);
    $("key-prompt-form").addEventListener("submit", submit);
    $("key-prompt-cancel").addEventListener("click", cancel);
  });
}

api.onKeyNeeded(askForKey);
$("api-key").value = api.storedKey();
$("key-form").addEventListener("submit", (e) => {
  e.preventDefault();
  api.storeKey($("api-key").value.trim());
  status("key kept for this tab");
});
$("key-forget").addEventListener("click", () => {
  api.storeKey("");
  $("api-key").value = "";
  status("key forgotten");
});
document.addEventListener("keydown", (e) => {
  if (e.key === "Escape" && !$("key-prompt").hidden) $("key-prompt-cancel").click();
});

// ---- drawing --------------------------------------------------------------------------

function sized(canvas, w, h) {
  if (canvas.width !== w) canvas.width = w;
  if (canvas.height !== h) canvas.height = h;
  return canvas.getContext("2d");
}

function putPicture(canvas, img) {
  const ctx = sized(canvas, img.width, img.height);
  ctx.putImageData(img, 0, 0);
}

function clearCanvas(canvas) {
  canvas.getContext("2d").clearRect(0, 0, canvas.width, canvas.height);
}

// Corners of the 224 px frames over the map: the reported tiling when there is one.
function frameCorners() {
  if (state.framing && state.framing.tiles?.length) return state.framing.tiles;
  return [{ x: 0, y: 0 }];
}

// Hidden patches of each frame, hatched, and the frame borders.
function drawPatchMask(canvas, visibleOf, withTiles) {
  const ctx = sized(canvas, state.map.width, state.map.height);
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.lineWidth = 1;
  frameCorners().forEach((corner, f) => {
    const visible = visibleOf(f);
    if (!visible) return;
    for (let p = 0; p < GRID * GRID; p++) {
      const x = corner.x + (p % GRID) * PATCH;
      const y = corner.y + Math.floor(p / GRID) * PATCH;
      if (visible[p]) continue;
      ctx.fillStyle = "rgba(20, 20, 20, 0.18)";
      ctx.fillRect(x, y, PATCH, PATCH);
      ctx.strokeStyle = "rgba(255, 255, 255, 0.7)";
      ctx.beginPath();
      ctx.moveTo(x, y + PATCH);
      ctx.lineTo(x + PATCH, y);
      ctx.stroke();
    }
    if (withTiles) {
      ctx.strokeStyle = "#ffd400";
      ctx.lineWidth = 2;
      ctx.strokeRect(corner.x + 1, corner.y + 1, FRAME - 2, FRAME - 2);
      ctx.lineWidth = 1;
    }
  });
}

// The mask as requested, drawn on the input (the 14x14 grid of the first frame for patches).
function drawRequestedMask() {
  if (!state.map) return;
  const mode = maskMode();
  const canvas = $("input-overlay");
  if (mode === "unknown_cells") {
    sized(canvas, state.map.width, state.map.height);
    clearCanvas(canvas);
    return;
  }
  const visible = mode === "grid" ? state.visible : fovVisible(Number($("rings").value));
  drawPatchMask(canvas, () => visible, false);
  if (mode === "grid") {
    const ctx = canvas.getContext("2d");
    ctx.strokeStyle = "rgba(255, 255, 255, 0.35)";
    for (let i = 0; i <= GRID; i++) {
      ctx.beginPath();
      ctx.moveTo(i * PATCH + 0.5, 0);
      ctx.lineTo(i * PATCH + 0.5, FRAME);
      ctx.moveTo(0, i * PATCH + 0.5);
      ctx.lineTo(FRAME, i * PATCH + 0.5);
      ctx.stroke();
    }
  }
}

function drawEffectiveMask() {
  const canvas = $("composite-overlay");
  if (!state.map || !state.frames || !$("show-mask").checked) {
    clearCanvas(canvas);
    return;
  }
  const tiles = (state.framing?.tiles?.length || 1) > 1;
  drawPatchMask(
    canvas,
    (f) => {
      const frame = state.frames[f];
      if (!frame) return null;
      const v = new Array(GRID * GRID).fill(false);
      for (const p of frame.visible) v[p] = true;
      return v;
    },
    tiles,
  );
}

async function showPng(canvas, b64) {
  const img = await maps.decodeBase64Png(b64);
  if (img) putPicture(canvas, img);
  return img;
}

function applyLayout() {
  const overlay = document.querySelector('input[name="layout"]:checked').value === "overlay";
  const views = $("views");
  views.classList.toggle("overlay", overlay);
  views.classList.toggle("side", !overlay);
  const layer = $("overlay-layer").value;
  const opacity = Number($("opacity").value) / 100;
  $("opacity-out").textContent = `${$("opacity").value} %`;
  for (const fig of views.querySelectorAll("figure[data-layer]")) {
    const on = fig.dataset.layer === layer;
    fig.classList.toggle("chosen", on);
    fig.style.setProperty("--layer-opacity", overlay && on ? String(opacity) : "1");
  }
}

for (const el of document.querySelectorAll('input[name="layout"]')) el.addEventListener("change", applyLayout);
$("overlay-layer").addEventListener("change", applyLayout);
$("opacity").addEventListener("input", applyLayout);
$("show-mask").addEventListener("change", drawEffectiveMask);

// ---- masks ----------------------------------------------------------------------------

function maskMode() {
  return document.querySelector('input[name="mask-mode"]:checked').value;
}

function fovVisible(rings) {
  const v = new Array(GRID * GRID).fill(false);
  for (let r = rings; r < GRID - rings; r++) for (let c = rings; c < GRID - rings; c++) v[r * GRID + c] = true;
  return v;
}

function gridString(visible) {
  const rows = [];
  for (let r = 0; r < GRID; r++) rows.push(visible.slice(r * GRID, (r + 1) * GRID).map((v) => (v ? "1" : "0")).join(""));
  return rows.join("\n");
}

function syncGridText() {
  $("grid-text").value = gridString(state.visible);
}

function setMode(mode) {
  const radio = document.querySelector(`input[name="mask-mode"][value="${mode}"]`);
  if (radio.disabled) {
    showError(new Error("patch masks address one 224 px frame; this map is tiled"));
    return;
  }
  radio.checked = true;
  drawRequestedMask();
}

function maskSpec() {
  switch (maskMode()) {
    case "fov_rings":
      return { mode: "fov_rings", rings: Number($("rings").value) };
    case "grid":
      return { mode: "grid", grid: gridString(state.visible).split("\n").join("/") };
    default:
      return { mode: "unknown_cells" };
  }
}

$("rings").addEventListener("input", () => {
  $("rings-out").textContent = $("rings").value;
  setMode("fov_rings");
});
for (const el of document.querySelectorAll('input[name="mask-mode"]')) el.addEventListener("change", drawRequestedMask);
$("random-mask").addEventListener("click", () => {
  const ratio = Math.min(0.95, Math.max(0.05, Number($("ratio").value) || 0.75));
  const order = [...Array(GRID * GRID).keys()];
  for (let i = order.length - 1; i > 0; i--) {
    const j = Math.floor(Math.random() * (i + 1));
    [order[i], order[j]] = [order[j], order[i]];
  }
  state.visible.fill(true);
  for (const p of order.slice(0, Math.round(ratio * order.length))) state.visible[p] = false;
  syncGridText();
  setMode("grid");
});
$("clear-mask").addEventListener("click", () => {
  state.visible.fill(true);
  syncGridText();
  setMode("grid");
});
$("grid-text").addEventListener("change", () => {
  const rows = $("grid-text").value.split(/[\n/]/).map((r) => r.trim()).filter(Boolean);
  if (rows.length !== GRID || rows.some((r) => !/^[01#.]{14}$/.test(r))) {
    showError(new Error("the patch grid needs 14 rows of 14 characters, 1 or # seen, 0 or . hidden"));
    return;
  }
  state.visible = rows.join("").split("").map((ch) => ch === "1" || ch === "#");
  showError(null);
  setMode("grid");
});

// Click or drag over the input: every patch passed over takes the state opposite to the
// first one's.
function canvasCell(canvas, event) {
  const r = canvas.getBoundingClientRect();
  return {
    x: Math.floor(((event.clientX - r.left) / r.width) * canvas.width),
    y: Math.floor(((event.clientY - r.top) / r.height) * canvas.height),
  };
}

let painting = null;
function patchAt(event) {
  const c = canvasCell($("input-overlay"), event);
  if (c.x < 0 || c.y < 0 || c.x >= FRAME || c.y >= FRAME) return -1;
  return Math.floor(c.y / PATCH) * GRID + Math.floor(c.x / PATCH);
}
$("input-overlay").addEventListener("pointerdown", (e) => {
  const p = patchAt(e);
  if (p < 0 || !state.map) return;
  if (maskMode() !== "grid") {
    state.visible = fovVisible(Number($("rings").value));
    if (maskMode() === "unknown_cells") state.visible.fill(true);
  }
  painting = !state.visible[p];
  state.visible[p] = painting;
  $("input-overlay").setPointerCapture(e.pointerId);
  syncGridText();
  setMode("grid");
});
$("input-overlay").addEventListener("pointermove", (e) => {
  if (painting === null) return;
  const p = patchAt(e);
  if (p < 0 || state.visible[p] === painting) return;
  state.visible[p] = painting;
  syncGridText();
  drawRequestedMask();
});
$("input-overlay").addEventListener("pointerup", () => {
  painting = null;
});

// ---- maps -----------------------------------------------------------------------------

function resetPlanners() {
  state.truth = null;
  state.nav = null;
  state.explore = null;
  state.robots = [];
  drawNav();
  drawExplore();
}

async function useMap(map) {
  state.map = { ...map, width: map.picture?.width || FRAME, height: map.picture?.height || FRAME };
  state.framing = null;
  state.frames = null;
  resetPlanners();
  for (const id of ["composite-canvas", "labels-canvas", "heatmap-canvas", "composite-overlay"]) {
    const c = $(id);
    sized(c, state.map.width, state.map.height);
    clearCanvas(c);
  }
  $("extra-views").replaceChildren();
  $("heatmap-caption").textContent = "Uncertainty (press Uncertainty)";
  if (map.picture) putPicture($("input-canvas"), map.picture);
  else {
    sized($("input-canvas"), FRAME, FRAME);
    clearCanvas($("input-canvas"));
  }
  $("map-info").textContent = map.picture
    ? `${map.title}: ${map.picture.width} x ${map.picture.height} px`
    : `${map.title}: no preview (the server reads it)`;
  // Patch masks address one 224 px frame; the server tiles a larger map and takes only
  // pixel-level masks for it, so the page predicts its unknown cells instead.
  const tiled = state.map.width > FRAME || state.map.height > FRAME;
  for (const el of document.querySelectorAll('input[name="mask-mode"]')) {
    el.disabled = tiled && el.value !== "unknown_cells";
  }
  $("mask-note").hidden = !tiled;
  if (tiled && maskMode() !== "unknown_cells") {
    state.modeBeforeTiles = maskMode();
    setMode("unknown_cells");
  } else if (!tiled && state.modeBeforeTiles) {
    setMode(state.modeBeforeTiles);
    state.modeBeforeTiles = null;
  }
  drawRequestedMask();
  await inpaint();
}

async function loadSample(id) {
  const entry = state.samples.find((s) => s.id === id);
  if (!entry) return;
  const map = await task("loading the sample", () => maps.fromSample(entry));
  if (map) await useMap(map);
}

$("sample").addEventListener("change", () => loadSample($("sample").value));
$("upload").addEventListener("change", async () => {
  const files = $("upload").files;
  if (!files.length) return;
  const map = await task("reading the upload", () => maps.fromFiles(files));
  if (map) {
    $("sample").value = "";
    await useMap(map);
  }
});

function mapRequest(extra = {}) {
  return { ...state.map.request, mask: maskSpec(), ...extra };
}

function showTimings(timings, label) {
  const parts = Object.entries(timings).map(([k, v]) => `${k.replace(/^x-/, "")} ${v}`);
  $("timings").textContent = `${label}: ${parts.join(", ") || "no timing headers"}`;
}

// Sizes come from the answer, which knows them even when the page could not preview the map.
function adoptAnswer(body) {
  state.map.width = body.width;
  state.map.height = body.height;
  state.framing = body.mask.framing;
  state.frames = body.mask.frames;
  const f = body.mask.framing;
  const tiles = f.tiles.length;
  $("map-info").textContent =
    `${state.map.title}: ${body.width} x ${body.height} px, ${f.mode} in ${tiles} frame${tiles > 1 ? "s" : ""}` +
    `, ${body.mask.known_pixels} observed px, hidden ratio ${body.mask.frames.map((m) => m.mask_ratio.toFixed(2)).join(" / ")}`;
}

// Any further picture an answer carries (class probabilities, say) is shown as well.
async function showExtras(body, shownElsewhere) {
  const extras = $("extra-views");
  extras.replaceChildren();
  for (const [k, v] of Object.entries(body)) {
    if (!k.endsWith("_png") || shownElsewhere.includes(k) || typeof v !== "string") continue;
    const fig = document.createElement("figure");
    const canvas = document.createElement("canvas");
    canvas.setAttribute("aria-label", k);
    const cap = document.createElement("figcaption");
    cap.textContent = k.replace(/_png$/, "").replaceAll("_", " ");
    fig.append(canvas, cap);
    extras.append(fig);
    await showPng(canvas, v);
  }
}

async function inpaint() {
  if (!state.map) return;
  await task("inpainting", async () => {
    const path = $("probabilities").checked ? "/v1/inpaint?probabilities=true" : "/v1/inpaint";
    const { body, timings } = await api.post(path, mapRequest());
    adoptAnswer(body);
    await showExtras(body, ["composite_png", "prediction_png", "labels_png"]);
    await showPng($("composite-canvas"), body.composite_png);
    if (body.labels_png) await showPng($("labels-canvas"), body.labels_png);
    else clearCanvas($("labels-canvas"));
    drawEffectiveMask();
    showTimings(timings, "inpaint");
    document.body.dataset.inpainted = String(Number(document.body.dataset.inpainted || 0) + 1);
  });
}

async function uncertainty() {
  if (!state.map) return;
  await task("computing the uncertainty", async () => {
    const extra = {
      n: Number($("unc-n").value),
      sigma: Number($("unc-sigma").value),
      seed: Number($("unc-seed").value),
    };
    // The method goes where the served document declares it: the body, or the query.
    const method = $("method").value;
    let path = "/v1/uncertainty";
    if (method && state.methodInBody) extra.method = method;
    else if (method) path += `?method=${encodeURIComponent(method)}`;
    const { body, timings } = await api.post(path, mapRequest(extra));
    adoptAnswer(body);
    await showPng($("heatmap-canvas"), body.heatmap_png);
    $("heatmap-caption").textContent =
      `Uncertainty (n ${body.n}, sigma ${body.sigma}): max ${body.variance_max.toFixed(4)}, mean ${body.variance_mean.toFixed(4)}`;
    await showExtras(body, ["heatmap_png", "mean_png"]);
    drawEffectiveMask();
    showTimings(timings, "uncertainty");
  });
}

$("run-inpaint").addEventListener("click", inpaint);
$("run-uncertainty").addEventListener("click", uncertainty);

// ---- the planners' truth ----------------------------------------------------------------

// The map's classes as the service labels them, the map's own unknown cells predicted: what
// the simulated robots move in.
async function truth() {
  if (state.truth) return state.truth;
  if (!state.map) throw new Error("load a map first");
  const { body } = await api.post("/v1/inpaint", { ...state.map.request, mask: { mode: "unknown_cells" } });
  if (!body.labels_png) throw new Error("the planners need an occupancy map (this one has no class labels)");
  const img = await maps.decodeBase64Png(body.labels_png);
  state.truth = { classes: maps.classesOf(img), w: img.width, h: img.height, world: null };
  state.truth.world = new sim.World(state.truth.classes, img.width, img.height);
  return state.truth;
}

function drawKnowledge(canvas, world, known, prediction) {
  const ctx = sized(canvas, world.w, world.h);
  const img = new ImageData(world.w, world.h);
  for (let i = 0; i < world.w * world.h; i++) {
    let rgb;
    if (known && !known[i]) {
      const p = prediction ? maps.CLASS_RGB[prediction[i]] : [90, 90, 90];
      rgb = prediction ? p.map((v) => Math.round(v * 0.35 + 40)) : p;
    } else rgb = maps.CLASS_RGB[world.truth[i]];
    img.data.set([...rgb, 255], i * 4);
  }
  ctx.putImageData(img, 0, 0);
  return ctx;
}

function dot(ctx, c, r, fill, stroke = "#000") {
  ctx.beginPath();
  ctx.arc(c.x + 0.5, c.y + 0.5, r, 0, 2 * Math.PI);
  ctx.fillStyle = fill;
  ctx.fill();
  ctx.strokeStyle = stroke;
  ctx.lineWidth = 1;
  ctx.stroke();
}

function cross(ctx, c, r, colour) {
  ctx.strokeStyle = colour;
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.moveTo(c.x - r, c.y - r);
  ctx.lineTo(c.x + r, c.y + r);
  ctx.moveTo(c.x + r, c.y - r);
  ctx.lineTo(c.x - r, c.y + r);
  ctx.stroke();
}

function polyline(ctx, cells, colour, width) {
  if (cells.length < 2) return;
  ctx.strokeStyle = colour;
  ctx.lineWidth = width;
  ctx.beginPath();
  ctx.moveTo(cells[0].x + 0.5, cells[0].y + 0.5);
  for (const c of cells.slice(1)) ctx.lineTo(c.x + 0.5, c.y + 0.5);
  ctx.stroke();
}

// ---- navigation -----------------------------------------------------------------------

function parseCell(text) {
  const m = /^\s*(\d+)\s*[, ]\s*(\d+)\s*$/.exec(text || "");
  return m ? { x: Number(m[1]), y: Number(m[2]) } : null;
}

function navStats(run) {
  if (!run) return "not started";
  const end = run.end ? `, ${run.end === "goal" ? "reached the goal" : run.end}` : "";
  return `${run.steps} steps, ${run.surprises.length} surprises, ${run.fallbacks} fallbacks${end}`;
}

function drawNavRun(canvas, run, world) {
  const start = parseCell($("nav-start").value);
  const goal = parseCell($("nav-goal").value);
  if (!world) {
    if (state.map?.picture) putPicture(canvas, state.map.picture);
    return;
  }
  const ctx = drawKnowledge(canvas, world, run?.known, run?.prediction);
  if (run) {
    polyline(ctx, run.route, "#000", 1.5);
    polyline(ctx, run.path, "#ffffff", 1.5);
    for (const s of run.surprises) cross(ctx, s, 3, "#ff8c00");
    if (run.waypoint) dot(ctx, run.waypoint, 3, "#ffd400");
  }
  if (goal) dot(ctx, goal, 4, "#ff00ff", "#fff");
  const robot = run ? run.pos : start;
  if (robot) dot(ctx, robot, 4, "#111", "#fff");
}

function drawNav() {
  const world = state.truth?.world;
  drawNavRun($("nav-pred-canvas"), state.nav?.pred, world);
  drawNavRun($("nav-plain-canvas"), state.nav?.plain, world);
  $("nav-pred-stats").textContent = navStats(state.nav?.pred);
  $("nav-plain-stats").textContent = navStats(state.nav?.plain);
  const done = state.nav && state.nav.pred.end && state.nav.plain.end;
  document.body.dataset.navDone = done ? "1" : "0";
}

async function navRuns() {
  if (state.nav) return state.nav;
  const t = await truth();
  const start = parseCell($("nav-start").value);
  const goal = parseCell($("nav-goal").value);
  if (!start || !goal) throw new Error("give a start and a goal (x,y), or press Random pair");
  for (const [what, c] of [["start", start], ["goal", goal]]) {
    if (!t.world.free(c)) throw new Error(`the ${what} (${c.x}, ${c.y}) is not a free cell of the map`);
  }
  const opts = {
    maxStep: Number($("nav-max-step").value) || 16,
    footprint: Math.min(Number($("nav-footprint").value) || 48, t.w, t.h),
  };
  state.nav = {
    pred: new sim.NavRun(t.world, start, goal, { ...opts, predictive: true }),
    plain: new sim.NavRun(t.world, start, goal, { ...opts, predictive: false }),
  };
  return state.nav;
}

async function navStep() {
  const runs = await navRuns();
  await Promise.all([runs.pred.step(), runs.plain.step()]);
  drawNav();
  return runs.pred.end && runs.plain.end;
}

let navPlaying = false;
function setPlaying(button, on) {
  button.setAttribute("aria-pressed", on ? "true" : "false");
  button.textContent = on ? "Pause" : "Play";
}

$("nav-step").addEventListener("click", () => task("navigation step", navStep).then(drawNav));
$("nav-play").addEventListener("click", async () => {
  if (navPlaying) {
    navPlaying = false;
    return;
  }
  navPlaying = true;
  setPlaying($("nav-play"), true);
  await task("navigating", async () => {
    while (navPlaying && !(await navStep())) await new Promise((r) => setTimeout(r, 30));
  });
  navPlaying = false;
  setPlaying($("nav-play"), false);
  drawNav();
});
$("nav-reset").addEventListener("click", () => {
  navPlaying = false;
  state.nav = null;
  drawNav();
});
$("nav-random").addEventListener("click", () =>
  task("choosing a pair", async () => {
    const t = await truth();
    const seed = Number(document.body.dataset.navSeed || 7);
    document.body.dataset.navSeed = String(seed + 1);
    const pair = sim.randomPair(t.world, seed);
    if (!pair) throw new Error("this map has no two free cells that connect");
    $("nav-start").value = `${pair.start.x},${pair.start.y}`;
    $("nav-goal").value = `${pair.goal.x},${pair.goal.y}`;
    state.nav = null;
    drawNav();
  }),
);
for (const id of ["nav-start", "nav-goal", "nav-max-step", "nav-footprint"]) {
  $(id).addEventListener("change", () => {
    state.nav = null;
    drawNav();
  });
}
for (const id of ["nav-pred-canvas", "nav-plain-canvas"]) {
  $(id).addEventListener("click", (e) =>
    task("placing", async () => {
      await truth();
      const c = canvasCell($(id), e);
      $(state.pickNext === "start" ? "nav-start" : "nav-goal").value = `${c.x},${c.y}`;
      state.pickNext = state.pickNext === "start" ? "goal" : "start";
      state.nav = null;
      drawNav();
    }),
  );
}

// ---- exploration ----------------------------------------------------------------------

const ROBOT_COLOURS = ["#ffffff", "#ffd400", "#ff00ff", "#00ffff", "#ff8c00", "#000000", "#a0a0ff", "#ffa0a0"];

function drawChart() {
  const canvas = $("exp-chart");
  const ctx = canvas.getContext("2d");
  const { width: W, height: H } = canvas;
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, W, H);
  const pad = 28;
  ctx.strokeStyle = "#444";
  ctx.lineWidth = 1;
  ctx.strokeRect(pad, 6, W - pad - 6, H - pad - 6);
  ctx.fillStyle = "#222";
  ctx.font = "11px sans-serif";
  ctx.fillText("1", 12, 14);
  ctx.fillText("0", 12, H - pad);
  ctx.fillText("steps", W / 2 - 12, H - 8);
  const hist = state.explore?.history || [];
  if (!hist.length) return;
  const maxStep = Math.max(1, hist[hist.length - 1].step);
  const px = (s) => pad + (s / maxStep) * (W - pad - 6);
  const py = (v) => 6 + (1 - v) * (H - pad - 6);
  for (const [key, colour] of [["coverage", "#0063b1"], ["accuracy", "#c2185b"]]) {
    const pts = hist.filter((h) => typeof h[key] === "number");
    ctx.strokeStyle = colour;
    ctx.lineWidth = 2;
    ctx.beginPath();
    pts.forEach((h, i) => (i ? ctx.lineTo(px(h.step), py(h[key])) : ctx.moveTo(px(h.step), py(h[key]))));
    ctx.stroke();
  }
  ctx.fillStyle = "#222";
  ctx.fillText(String(maxStep), W - 22, H - pad + 12);
}

function drawExplore() {
  const canvas = $("exp-canvas");
  const world = state.truth?.world;
  const run = state.explore;
  if (!world) {
    if (state.map?.picture) putPicture(canvas, state.map.picture);
    drawChart();
    return;
  }
  const ctx = drawKnowledge(canvas, world, run ? run.known : null, run?.prediction);
  const robots = run ? run.robots : state.robots;
  if (run) {
    for (const c of run.centres) {
      ctx.fillStyle = "#ffffff";
      ctx.strokeStyle = "#000";
      ctx.beginPath();
      ctx.moveTo(c.x, c.y - 4);
      ctx.lineTo(c.x + 4, c.y);
      ctx.lineTo(c.x, c.y + 4);
      ctx.lineTo(c.x - 4, c.y);
      ctx.closePath();
      ctx.fill();
      ctx.stroke();
    }
    run.targets.forEach((t, i) => {
      const colour = ROBOT_COLOURS[i % ROBOT_COLOURS.length];
      polyline(ctx, [robots[i], t], colour, 1);
      cross(ctx, t, 3, colour);
    });
  }
  robots.forEach((r, i) => dot(ctx, r, 4, ROBOT_COLOURS[i % ROBOT_COLOURS.length]));
  const last = run?.history[run.history.length - 1];
  $("exp-stats").textContent = run
    ? `Step ${run.steps}, coverage ${(last.coverage * 100).toFixed(1)} %` +
      (typeof last.accuracy === "number" ? `, accuracy ${(last.accuracy * 100).toFixed(1)} %` : "") +
      `, phase ${run.phase}${run.end ? `, ${run.end}` : ""}`
    : `${robots.length} robot(s) placed`;
  document.body.dataset.exploreSteps = String(run ? run.steps : 0);
  drawChart();
}

async function exploreRun() {
  if (state.explore) return state.explore;
  const t = await truth();
  if (!state.robots.length) state.robots = sim.randomRobots(t.world, Number($("exp-count").value) || 3, 11);
  state.explore = new sim.ExploreRun(t.world, state.robots, {
    algorithm: $("exp-algorithm").value,
    maxStep: Number($("exp-max-step").value) || 16,
    footprint: 48,
  });
  return state.explore;
}

async function exploreStep() {
  const run = await exploreRun();
  await run.step();
  drawExplore();
  return Boolean(run.end);
}

let explorePlaying = false;
$("exp-step").addEventListener("click", () => task("exploration step", exploreStep));
$("exp-play").addEventListener("click", async () => {
  if (explorePlaying) {
    explorePlaying = false;
    return;
  }
  explorePlaying = true;
  setPlaying($("exp-play"), true);
  await task("exploring", async () => {
    while (explorePlaying && !(await exploreStep())) await new Promise((r) => setTimeout(r, 30));
  });
  explorePlaying = false;
  setPlaying($("exp-play"), false);
});
$("exp-reset").addEventListener("click", () => {
  explorePlaying = false;
  state.explore = null;
  drawExplore();
});
$("exp-random").addEventListener("click", () =>
  task("placing robots", async () => {
    const t = await truth();
    const seed = Number(document.body.dataset.robotSeed || 11);
    document.body.dataset.robotSeed = String(seed + 1);
    state.robots = sim.randomRobots(t.world, Number($("exp-count").value) || 3, seed);
    state.explore = null;
    drawExplore();
  }),
);
$("exp-clear").addEventListener("click", () => {
  state.robots = [];
  state.explore = null;
  drawExplore();
});
$("exp-algorithm").addEventListener("change", () => {
  state.explore = null;
  drawExplore();
});
$("exp-canvas").addEventListener("click", (e) =>
  task("placing a robot", async () => {
    const t = await truth();
    const c = canvasCell($("exp-canvas"), e);
    if (!t.world.free(c)) throw new Error(`(${c.x}, ${c.y}) is not a free cell`);
    if (state.robots.length >= 8) throw new Error("at most 8 robots here");
    state.robots.push(c);
    state.explore = null;
    drawExplore();
  }),
);

// ---- tabs -----------------------------------------------------------------------------

const tabs = ["predict", "navigate", "explore"];
function selectTab(name, focus = false) {
  for (const t of tabs) {
    const on = t === name;
    const tab = $(`tab-${t}`);
    tab.setAttribute("aria-selected", String(on));
    tab.tabIndex = on ? 0 : -1;
    $(`panel-${t}`).hidden = !on;
    if (on && focus) tab.focus();
  }
  if (name !== "predict" && state.map) {
    task("preparing the planners", async () => {
      await truth();
      if (name === "navigate") drawNav();
      else drawExplore();
    });
  }
}
tabs.forEach((t, i) => {
  const tab = $(`tab-${t}`);
  tab.addEventListener("click", () => selectTab(t));
  tab.addEventListener("keydown", (e) => {
    const step = { ArrowRight: 1, ArrowLeft: -1 }[e.key];
    if (step) selectTab(tabs[(i + step + tabs.length) % tabs.length], true);
  });
});

// ---- start ----------------------------------------------------------------------------

function fillSelect(select, values, labels = {}) {
  select.replaceChildren(
    ...values.map((v) => {
      const o = document.createElement("option");
      o.value = v;
      o.textContent = labels[v] || v;
      return o;
    }),
  );
}

async function start() {
  syncGridText();
  applyLayout();
  drawChart();
  try {
    const info = await api.getJson("/info");
    const m = info.model;
    $("model-info").textContent =
      `model ${m.id}${m.untrained ? " (UNTRAINED: predictions are noise)" : ""}, ${m.licence}` +
      (info.api_key_required ? "; this server needs an API key" : "");
  } catch (e) {
    showError(e);
  }
  try {
    state.openapi = await api.getJson("/openapi.json");
  } catch {
    state.openapi = null;
  }
  // The methods and options the running server declares, so that a newer server's show up.
  const inBody = api.propertyChoices(state.openapi, "MapRequest", "method");
  state.methodInBody = inBody.length > 0;
  const methods = [...new Set([...inBody, ...api.parameterChoices(state.openapi, "/v1/uncertainty", "method")])];
  fillSelect($("method"), ["", ...methods], { "": "server default" });
  $("probabilities-row").hidden = !api.hasParameter(state.openapi, "/v1/inpaint", "probabilities");
  const algorithms = api.schemaChoices(state.openapi, "ExploreAlgorithm");
  fillSelect($("exp-algorithm"), algorithms.length ? algorithms : ["kmeans_u", "kmeans_r", "kmeans_u2", "lawnmower"]);
  state.samples = await api.getJson("/viewer/samples/index.json");
  fillSelect($("sample"), ["", ...state.samples.map((s) => s.id)], {
    "": "choose a sample map",
    ...Object.fromEntries(state.samples.map((s) => [s.id, s.title])),
  });
  document.body.dataset.ready = "1";
  if (state.samples.length) {
    $("sample").value = state.samples[0].id;
    await loadSample(state.samples[0].id);
  }
}

start();
