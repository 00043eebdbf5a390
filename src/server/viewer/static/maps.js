// Maps in the page: reading the files a user gives into the request the API takes and a picture
// to show, and the three classes as the service colours them.

export const FREE = 0;
export const OCCUPIED = 1;
export const OUTSIDE = 2;
export const CLASS_RGB = [
  [0, 255, 0],
  [255, 0, 0],
  [0, 0, 255],
];

// The class of the nearest class colour, as the service labels pixels (ties to the lower id).
export function nearestClass(r, g, b) {
  let best = 0;
  let bestD = Infinity;
  for (let c = 0; c < 3; c++) {
    const [cr, cg, cb] = CLASS_RGB[c];
    const d = (r - cr) ** 2 + (g - cg) ** 2 + (b - cb) ** 2;
    if (d < bestD) {
      bestD = d;
      best = c;
    }
  }
  return best;
}

export function bytesToBase64(bytes) {
  let s = "";
  const chunk = 0x8000;
  for (let i = 0; i < bytes.length; i += chunk) {
    s += String.fromCharCode.apply(null, bytes.subarray(i, i + chunk));
  }
  return btoa(s);
}

// Decodes a PNG (or any image the browser reads) to ImageData; null when it cannot.
export async function decodeImage(bytes, type = "image/png") {
  try {
    // No colour management and no premultiplying: the pixels are class colours, not a photo.
    const bitmap = await createImageBitmap(new Blob([bytes], { type }), {
      colorSpaceConversion: "none",
      premultiplyAlpha: "none",
    });
    const c = new OffscreenCanvas(bitmap.width, bitmap.height);
    const ctx = c.getContext("2d");
    ctx.drawImage(bitmap, 0, 0);
    return ctx.getImageData(0, 0, bitmap.width, bitmap.height);
  } catch {
    return null;
  }
}

export async function decodeBase64Png(b64) {
  const bin = atob(b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return decodeImage(bytes);
}

// Binary (P5) or plain (P2) PGM as grey ImageData, for the preview only: the server reads the
// bytes itself. null for anything else.
export function decodePgm(bytes) {
  const text = (i) => String.fromCharCode(bytes[i]);
  if (bytes.length < 2 || text(0) !== "P" || (text(1) !== "5" && text(1) !== "2")) return null;
  const plain = text(1) === "2";
  let i = 2;
  const fields = [];
  const next = () => {
    while (i < bytes.length) {
      const ch = text(i);
      if (ch === "#") while (i < bytes.length && text(i) !== "\n") i++;
      else if (/\s/.test(ch)) i++;
      else break;
    }
    let s = "";
    while (i < bytes.length && !/\s/.test(text(i))) s += text(i++);
    return Number.parseInt(s, 10);
  };
  for (let k = 0; k < 3; k++) fields.push(next());
  const [w, h, max] = fields;
  if (!(w > 0 && h > 0 && max > 0 && max < 65536) || w * h > 64e6) return null;
  const img = new ImageData(w, h);
  const wide = max > 255;
  let p = i + 1;
  for (let k = 0; k < w * h; k++) {
    let v;
    if (plain) v = next();
    else if (wide) {
      v = (bytes[p] << 8) | bytes[p + 1];
      p += 2;
    } else v = bytes[p++];
    if (v === undefined || Number.isNaN(v)) return null;
    const g = Math.round((v * 255) / max);
    img.data.set([g, g, g, 255], k * 4);
  }
  return img;
}

// An OccupancyGrid drawn as the service reads it (map_server trinary thresholds), row 0 of the
// grid at the bottom of the picture.
export function drawOccupancyGrid(grid) {
  const w = grid?.info?.width;
  const h = grid?.info?.height;
  if (!(w > 0 && h > 0) || !Array.isArray(grid.data) || grid.data.length !== w * h) return null;
  const img = new ImageData(w, h);
  for (let gy = 0; gy < h; gy++) {
    for (let x = 0; x < w; x++) {
      const v = grid.data[gy * w + x];
      const c = v < 0 ? OUTSIDE : v >= 65 ? OCCUPIED : v <= 19 ? FREE : OUTSIDE;
      img.data.set([...CLASS_RGB[c], 255], ((h - 1 - gy) * w + x) * 4);
    }
  }
  return img;
}

function extension(name) {
  const m = /\.([a-z0-9]+)$/i.exec(name);
  return m ? m[1].toLowerCase() : "";
}

// The image a map_server YAML names (its `image:` line), without directories.
function yamlImage(text) {
  const m = /^\s*image\s*:\s*["']?([^"'\n#]+?)["']?\s*(#.*)?$/m.exec(text);
  return m ? m[1].split("/").pop() : null;
}

async function preview(name, bytes) {
  return extension(name) === "pgm" ? decodePgm(bytes) : decodeImage(bytes);
}

// Files chosen by the user to {title, request, picture}: `request` is the map part of an API
// request. Throws an Error with a message for the user when the files do not make a map; files
// that look right but do not decode are still sent, so that the server says what is wrong.
export async function fromFiles(files) {
  const list = [...files];
  const read = async (f) => new Uint8Array(await f.arrayBuffer());
  const yaml = list.find((f) => ["yaml", "yml"].includes(extension(f.name)));
  if (yaml) {
    const text = await yaml.text();
    const wanted = yamlImage(text);
    const image =
      list.find((f) => f !== yaml && f.name === wanted) ||
      list.find((f) => f !== yaml && ["png", "pgm"].includes(extension(f.name)));
    if (!image) {
      throw new Error(
        `a map_server YAML needs its image too: choose ${wanted || "the PGM/PNG"} together with ${yaml.name}`,
      );
    }
    const bytes = await read(image);
    return {
      title: `${yaml.name} + ${image.name}`,
      request: { map_server: { yaml: text, image: bytesToBase64(bytes) } },
      picture: await preview(image.name, bytes),
    };
  }
  if (list.length !== 1) throw new Error("choose one map file (or a YAML with its image)");
  const f = list[0];
  const ext = extension(f.name);
  if (ext === "json") {
    let grid;
    try {
      grid = JSON.parse(await f.text());
    } catch (e) {
      throw new Error(`${f.name} is not JSON: ${e.message}`);
    }
    return { title: f.name, request: { occupancy_grid: grid }, picture: drawOccupancyGrid(grid) };
  }
  const bytes = await read(f);
  return {
    title: f.name,
    request: { image: bytesToBase64(bytes), modality: "occupancy" },
    picture: await preview(f.name, bytes),
  };
}

// A bundled sample (see samples/index.json) as fromFiles gives it.
export async function fromSample(entry) {
  const get = async (name) => {
    const resp = await fetch(`/viewer/samples/${name}`);
    if (!resp.ok) throw new Error(`sample file ${name}: HTTP ${resp.status}`);
    return new Uint8Array(await resp.arrayBuffer());
  };
  const bytes = await get(entry.image);
  const picture = await preview(entry.image, bytes);
  if (entry.kind === "map_server") {
    const yaml = new TextDecoder().decode(await get(entry.yaml));
    return {
      title: entry.title,
      request: { map_server: { yaml, image: bytesToBase64(bytes) } },
      picture,
    };
  }
  return {
    title: entry.title,
    request: { image: bytesToBase64(bytes), modality: "occupancy" },
    picture,
  };
}

// Class ids (Uint8Array) of an RGB(A) picture by nearest class colour.
export function classesOf(img) {
  const out = new Uint8Array(img.width * img.height);
  for (let i = 0; i < out.length; i++) {
    out[i] = nearestClass(img.data[i * 4], img.data[i * 4 + 1], img.data[i * 4 + 2]);
  }
  return out;
}

const scratch = { canvas: null };

// What a robot knows as the API takes it: class colours where known, transparent elsewhere.
export function knownPngBase64(classes, known, w, h) {
  if (!scratch.canvas) scratch.canvas = document.createElement("canvas");
  const c = scratch.canvas;
  c.width = w;
  c.height = h;
  const img = new ImageData(w, h);
  for (let i = 0; i < w * h; i++) {
    if (!known[i]) continue;
    img.data.set([...CLASS_RGB[classes[i]], 255], i * 4);
  }
  c.getContext("2d").putImageData(img, 0, 0);
  return c.toDataURL("image/png").split(",")[1];
}
