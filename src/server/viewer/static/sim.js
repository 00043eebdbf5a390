// The planners' step loops, driven through the stateless API the way the study clients drive
// them: the page holds the true map and what the robots know, senses, asks the server for
// each step, and moves the robots against the truth. Sensing and moving follow the service's
// simulation rules (a square footprint around the robot; no entering or squeezing diagonally
// past a blocked cell; without a prediction, no entering unobserved cells).

import { post, ApiFailure } from "./api.js";
import { FREE, OUTSIDE, knownPngBase64, decodeBase64Png, classesOf } from "./maps.js";

export const MAX_STEPS = 400;

// The footprint window: centred on the robot, clipped at the map's edges.
function footprintWindow(x, y, size, w, h) {
  const x0 = Math.max(0, x - Math.floor(size / 2));
  const y0 = Math.max(0, y - Math.floor(size / 2));
  return [x0, y0, Math.min(x0 + size, w), Math.min(y0 + size, h)];
}

export class World {
  // truth: class ids, row-major, w x h.
  constructor(truth, w, h) {
    this.truth = truth;
    this.w = w;
    this.h = h;
  }

  free(c) {
    return c.x >= 0 && c.y >= 0 && c.x < this.w && c.y < this.h && this.truth[c.y * this.w + c.x] === FREE;
  }

  sense(known, c, footprint) {
    const [x0, y0, x1, y1] = footprintWindow(c.x, c.y, footprint, this.w, this.h);
    let fresh = 0;
    for (let y = y0; y < y1; y++) {
      for (let x = x0; x < x1; x++) {
        const i = y * this.w + x;
        if (!known[i]) fresh++;
        known[i] = 1;
      }
    }
    return fresh;
  }

  // The cell that stops a move from `a` to its neighbour `b`, if any.
  blocker(a, b) {
    for (const c of [b, { x: b.x, y: a.y }, { x: a.x, y: b.y }]) if (!this.free(c)) return c;
    return null;
  }

  // Moves along `path` (which starts at the robot) for at most maxStep moves, then senses.
  advance(known, path, maxStep, footprint, trustPath) {
    let pos = path[0];
    let moved = 0;
    let blocked = null;
    for (const next of path.slice(1)) {
      if (moved === maxStep) break;
      if (!trustPath && !known[next.y * this.w + next.x]) break;
      blocked = this.blocker(pos, next);
      if (blocked) break;
      pos = next;
      moved++;
    }
    this.sense(known, pos, footprint);
    return { pos, moved, blocked };
  }

  // Free cells connected to `from` (4-neighbours), for picking pairs that can be joined.
  component(from) {
    const seen = new Uint8Array(this.w * this.h);
    const out = [];
    const queue = [from];
    seen[from.y * this.w + from.x] = 1;
    while (queue.length) {
      const c = queue.pop();
      out.push(c);
      for (const [dx, dy] of [[1, 0], [-1, 0], [0, 1], [0, -1]]) {
        const n = { x: c.x + dx, y: c.y + dy };
        if (!this.free(n)) continue;
        const i = n.y * this.w + n.x;
        if (seen[i]) continue;
        seen[i] = 1;
        queue.push(n);
      }
    }
    return out;
  }

  // Free cells at least `clearance` px from anything else, so a robot can leave its cell.
  roomy(clearance = 3) {
    const out = [];
    for (let y = clearance; y < this.h - clearance; y++) {
      for (let x = clearance; x < this.w - clearance; x++) {
        let ok = true;
        for (let dy = -clearance; ok && dy <= clearance; dy++) {
          for (let dx = -clearance; ok && dx <= clearance; dx++) {
            ok = this.free({ x: x + dx, y: y + dy });
          }
        }
        if (ok) out.push({ x, y });
      }
    }
    return out;
  }

  // Accuracy of observed + predicted classes against the truth, and the building's coverage.
  scores(known, predicted) {
    let right = 0;
    let inside = 0;
    let seenInside = 0;
    for (let i = 0; i < this.truth.length; i++) {
      const c = known[i] || !predicted ? this.truth[i] : predicted[i];
      if (c === this.truth[i]) right++;
      if (this.truth[i] !== OUTSIDE) {
        inside++;
        if (known[i]) seenInside++;
      }
    }
    return { accuracy: right / this.truth.length, coverage: inside ? seenInside / inside : 0 };
  }
}

// A small deterministic generator, so "random" placements repeat for the same seed.
export function rng(seed) {
  let s = seed >>> 0 || 1;
  return () => {
    s ^= s << 13;
    s ^= s >>> 17;
    s ^= s << 5;
    return (s >>> 0) / 4294967296;
  };
}

export function randomPair(world, seed) {
  const rand = rng(seed);
  const cells = world.roomy();
  if (!cells.length) return null;
  for (let tries = 0; tries < 20; tries++) {
    const start = cells[Math.floor(rand() * cells.length)];
    const reach = new Set(world.component(start).map((c) => c.y * world.w + c.x));
    const far = cells.filter((c) => reach.has(c.y * world.w + c.x) && Math.hypot(c.x - start.x, c.y - start.y) > world.w / 3);
    if (far.length) return { start, goal: far[Math.floor(rand() * far.length)] };
  }
  return null;
}

export function randomRobots(world, count, seed) {
  const rand = rng(seed);
  const cells = world.roomy();
  const out = [];
  for (let i = 0; i < count && cells.length; i++) out.push(cells.splice(Math.floor(rand() * cells.length), 1)[0]);
  return out;
}

const samePoint = (a, b) => a.x === b.x && a.y === b.y;

// One robot from start to goal; predictive runs trust the planned path into unobserved cells.
export class NavRun {
  constructor(world, start, goal, { predictive, maxStep, footprint }) {
    this.world = world;
    this.goal = goal;
    this.predictive = predictive;
    this.maxStep = maxStep;
    this.footprint = footprint;
    this.known = new Uint8Array(world.w * world.h);
    world.sense(this.known, start, footprint);
    this.pos = start;
    this.steps = 0;
    this.surprises = [];
    this.fallbacks = 0;
    this.route = [start];
    this.path = [];
    this.waypoint = null;
    this.prediction = null;
    this.end = samePoint(start, goal) ? "goal" : null;
  }

  async plan(prediction) {
    const body = {
      map: {
        image: knownPngBase64(this.world.truth, this.known, this.world.w, this.world.h),
        modality: "occupancy",
        mask: { mode: "unknown_cells" },
      },
      robot: this.pos,
      goal: this.goal,
      prediction,
      unknown_policy: { kind: prediction ? "predicted" : "free" },
      max_step: this.maxStep,
      include_prediction: prediction,
    };
    try {
      return (await post("/v1/plan/navigate", body)).body;
    } catch (e) {
      if (e instanceof ApiFailure && e.kind === "no_path") return null;
      throw e;
    }
  }

  async step() {
    if (this.end) return;
    let usesPrediction = this.predictive;
    let answer = await this.plan(usesPrediction);
    if (!answer && usesPrediction) {
      // The prediction left no route (a door predicted shut): plan this step optimistically
      // and trust only what was observed, as the service's own simulation does.
      this.fallbacks++;
      usesPrediction = false;
      answer = await this.plan(false);
    }
    if (!answer) {
      this.end = "no path";
      return;
    }
    if (answer.prediction_png) {
      const img = await decodeBase64Png(answer.prediction_png);
      this.prediction = img ? classesOf(img) : null;
    }
    this.path = answer.path;
    this.waypoint = answer.waypoint;
    const leg = answer.path.slice(0, answer.waypoint_index + 1);
    const out = this.world.advance(this.known, leg, this.maxStep, this.footprint, usesPrediction);
    if (out.blocked) this.surprises.push(out.blocked);
    this.route.push(...leg.slice(1, out.moved + 1));
    this.pos = out.pos;
    this.steps++;
    if (samePoint(this.pos, this.goal)) this.end = "goal";
    else if (this.steps >= MAX_STEPS) this.end = "step cap";
  }
}

// A team exploring: one /v1/plan/explore call per step for the targets, then each robot
// moves toward its target on what the team knows, unknown as free, observed cells only.
export class ExploreRun {
  constructor(world, robots, { algorithm, maxStep, footprint }) {
    this.world = world;
    this.robots = robots.map((r) => ({ ...r }));
    this.algorithm = algorithm;
    this.maxStep = maxStep;
    this.footprint = footprint;
    this.known = new Uint8Array(world.w * world.h);
    for (const r of robots) world.sense(this.known, r, footprint);
    this.prevCentres = [];
    this.phase = "explore";
    this.steps = 0;
    this.targets = [];
    this.centres = [];
    this.prediction = null;
    this.history = [{ step: 0, ...world.scores(this.known, null) }];
    this.end = null;
  }

  knownMap() {
    return {
      image: knownPngBase64(this.world.truth, this.known, this.world.w, this.world.h),
      modality: "occupancy",
      mask: { mode: "unknown_cells" },
    };
  }

  async step() {
    if (this.end) return;
    const map = this.knownMap();
    const { body: a } = await post("/v1/plan/explore", {
      map,
      robots: this.robots,
      algorithm: this.algorithm,
      prev_centres: this.prevCentres,
      phase: this.phase,
      footprint: Math.min(this.footprint, this.world.w, this.world.h),
      predict: true,
    });
    this.targets = a.targets;
    this.centres = a.centres;
    if (a.prediction_png) {
      const img = await decodeBase64Png(a.prediction_png);
      this.prediction = img ? classesOf(img) : null;
    }
    const scored = this.world.scores(this.known, this.prediction);
    this.history[this.history.length - 1].accuracy = scored.accuracy;
    if (a.done) {
      this.end = a.candidates === 0 ? "nothing left to explore" : "done";
      return;
    }
    for (let i = 0; i < this.robots.length; i++) {
      const t = a.targets[i];
      if (!t || samePoint(this.robots[i], t)) continue;
      let leg;
      try {
        const { body: nav } = await post("/v1/plan/navigate", {
          map,
          robot: this.robots[i],
          goal: t,
          prediction: false,
          unknown_policy: { kind: "free" },
          max_step: this.world.w * this.world.h,
        });
        leg = nav.path;
      } catch (e) {
        if (e instanceof ApiFailure && (e.kind === "no_path" || e.kind === "validation")) continue;
        throw e;
      }
      this.robots[i] = this.world.advance(this.known, leg, this.maxStep, this.footprint, false).pos;
    }
    this.prevCentres = a.centres;
    this.phase = a.phase;
    this.steps++;
    this.history.push({ step: this.steps, ...this.world.scores(this.known, this.prediction) });
    if (this.steps >= MAX_STEPS) this.end = "step cap";
  }
}
