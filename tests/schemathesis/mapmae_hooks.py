"""Schemathesis hooks for the mapmae API (loaded through SCHEMATHESIS_HOOKS by tests/schemathesis.rs).

JSON Schema states every field's own limits, and the OpenAPI document does. What it cannot state
is what a field means relative to another one: that a base64 string decodes to a map image,
that a robot stands inside *that* map, that an occupancy grid's `data` holds `width * height`
cells, that a pixel mask has the map's size. The custom formats below generate real images and
map_server YAML, and `before_call` fits the positive (schema-valid) cases to the map they carry,
so that "a valid request is accepted" is checked on requests a client could really send.
Negative cases are sent untouched.
"""

import base64
import os
import struct
import zlib

import schemathesis
from hypothesis import strategies as st

# A colour every reading takes as free: nearest 3-class colour green, bright for `binary`,
# below map_server's free threshold as a grey level.
FREE = (200, 255, 200)
PLAN_PATHS = ("/v1/plan/navigate", "/v1/plan/explore")
# Set by tests/schemathesis.rs from the served model's config.json.
CLASS_MODEL = os.environ.get("MAPMAE_CLASS_MODEL") == "1"


def _chunk(kind, data):
    body = kind + data
    return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)


def png(width, height, rgba):
    """An RGBA PNG of one colour."""
    row = b"\x00" + bytes(rgba) * width
    raw = row * height
    header = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", header)
        + _chunk(b"IDAT", zlib.compress(raw))
        + _chunk(b"IEND", b"")
    )


def png_b64(width, height, rgba=(*FREE, 255)):
    return base64.b64encode(png(width, height, rgba)).decode()


def png_size(b64):
    """(width, height) of a base64 PNG, None when it is not one."""
    try:
        data = base64.b64decode(b64.split(",", 1)[-1], validate=False)
    except Exception:
        return None
    if len(data) < 24 or not data.startswith(b"\x89PNG"):
        return None
    return struct.unpack(">II", data[16:24])


SIDES = st.integers(min_value=4, max_value=48)
schemathesis.openapi.format("map-image", st.builds(png_b64, SIDES, SIDES))
schemathesis.openapi.format(
    "map-image-bytes", st.builds(lambda w, h: png(w, h, (*FREE, 255)), SIDES, SIDES)
)
schemathesis.openapi.format(
    "map-server-yaml",
    st.builds(
        lambda res, x, y: f"image: map.png\nresolution: {res}\norigin: [{x}, {y}, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
        st.sampled_from([0.05, 0.1, 0.5]),
        st.integers(-10, 10),
        st.integers(-10, 10),
    ),
)


def _int(v):
    """An integer as JSON Schema reads one (`2.0` is 2), else None."""
    if isinstance(v, bool):
        return None
    if isinstance(v, int):
        return v
    if isinstance(v, float) and v.is_integer():
        return int(v)
    return None


def _fit_grid(grid, plan):
    """Makes `data` hold width * height valid cells, with sides small enough to stay quick."""
    info = grid.get("info")
    if not isinstance(info, dict):
        return None
    w, h = _int(info.get("width")), _int(info.get("height"))
    if w is None or h is None:
        return None
    w, h = min(max(w, 1), 48), min(max(h, 1), 48)
    info["width"], info["height"] = w, h
    data = grid.get("data") if isinstance(grid.get("data"), list) else []
    if plan:
        # Observed free everywhere: a planning step then always has a route.
        data = [0] * (w * h)
    else:
        data = (data + [0] * (w * h))[: w * h]
    grid["data"] = data
    return w, h


def _fit_thresholds(t, grid):
    if not isinstance(t, dict):
        return
    occ, free = t.get("occupied", 0.65), t.get("free", 0.196)
    if isinstance(occ, (int, float)) and isinstance(free, (int, float)) and free > occ:
        t["occupied"], t["free"] = free, occ
    if t.get("convention") == "binary" and grid is not None:
        grid["data"] = [min(v, 1) if _int(v) is not None else v for v in grid["data"]]


def _fit_map(m, plan):
    """Fits a map request to itself; returns its (width, height) when known."""
    if not isinstance(m, dict):
        return None
    size = None
    if isinstance(m.get("image"), str):
        size = png_size(m["image"])
    grid = m.get("occupancy_grid")
    if isinstance(grid, dict):
        size = _fit_grid(grid, plan) or size
    ms = m.get("map_server")
    if isinstance(ms, dict) and isinstance(ms.get("image"), str):
        size = png_size(ms["image"]) or size
    _fit_thresholds(m.get("thresholds"), grid if isinstance(grid, dict) else None)
    if m.get("uncertainty_grid") is True and not isinstance(grid, dict) and not isinstance(ms, dict):
        # The uncertainty comes back in the map's own grid, which an image does not have.
        del m["uncertainty_grid"]
    mask = m.get("mask")
    if isinstance(mask, dict) and mask.get("mode") == "pixel_mask" and size:
        mask["png"] = png_b64(*size, rgba=(255, 255, 255, 255))
    return size


def _clamp_cell(c, size):
    if isinstance(c, dict):
        x, y = _int(c.get("x")), _int(c.get("y"))
        if x is not None and y is not None:
            c["x"], c["y"] = x % size[0], y % size[1]


def _is_positive(case):
    meta = getattr(case, "meta", None)
    try:
        return meta.generation.mode.is_positive
    except AttributeError:
        return False


# Options that only a class-probability model can answer (a documented 422 elsewhere). The
# server under test serves the default checkpoint, so a positive case asking for them is fitted
# to what that model offers, the way maps are fitted to their robots below.
CLASS_ONLY_QUERY = {"probabilities": (True, "true"), "method": ("entropy", "one_minus_max")}
CLASS_ONLY_OUTPUT = "probabilities"


def _fit_query(case, class_model):
    query = getattr(case, "query", None)
    if class_model or not isinstance(query, dict):
        return
    for name, values in CLASS_ONLY_QUERY.items():
        if query.get(name) in values:
            del query[name]
    if query.get("output") == CLASS_ONLY_OUTPUT:
        del query["output"]


@schemathesis.hook
def before_call(context, case, kwargs):
    if _is_positive(case):
        _fit_query(case, CLASS_MODEL)
    body = case.body
    if not _is_positive(case) or not isinstance(body, dict):
        return
    path = case.operation.path
    plan = path in PLAN_PATHS
    if path == "/v1/occupancy/predict" and "info" in body:
        size = _fit_grid(body, False)
        return
    size = _fit_map(body.get("map") if plan else body, plan)
    if not plan or not size:
        return
    if path == "/v1/plan/navigate":
        _clamp_cell(body.get("robot"), size)
        _clamp_cell(body.get("goal"), size)
        policy = body.get("unknown_policy")
        if body.get("prediction") is False and isinstance(policy, dict):
            if str(policy.get("kind", "")).startswith("predicted"):
                body["unknown_policy"] = {"kind": "free"}
    else:
        robots = body.get("robots")
        if isinstance(robots, list):
            # The lawnmower gives each robot its own column strip.
            del robots[size[0]:]
            for r in robots:
                _clamp_cell(r, size)
        footprint = _int(body.get("footprint"))
        if footprint is not None:
            body["footprint"] = max(1, min(footprint, min(size)))
