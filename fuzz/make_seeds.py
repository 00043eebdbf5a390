"""Writes the committed seed corpora (fuzz/corpus/<target>/seed-*) from the repository's own
fixtures: small crops of the test maps, each target's input layout around them. Needs Pillow.
Run from the repository root: python3 fuzz/make_seeds.py"""
import base64
import io
import json
import os
import struct

from PIL import Image

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FIX = os.path.join(ROOT, "tests", "fixtures", "maps")
OUT = os.path.join(ROOT, "fuzz", "corpus")


def write(target, name, data):
    d = os.path.join(OUT, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "seed-" + name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def png(img, **kw):
    b = io.BytesIO()
    img.save(b, "PNG", optimize=True, **kw)
    return b.getvalue()


smoke = Image.open(os.path.join(FIX, "smoke_map.png"))
smoke_png = open(os.path.join(FIX, "smoke_map.png"), "rb").read()
room = open(os.path.join(FIX, "yujin_inno_room.pgm"), "rb").read()
room_img = Image.open(io.BytesIO(room)).convert("L")
room_crop = room_img.crop((60, 60, 92, 84))  # 32x24 of walls, free and unknown gray
w, h = room_crop.size
p5 = b"P5\n# crop of yujin_inno_room\n%d %d\n255\n" % (w, h) + room_crop.tobytes()
p2 = ("P2\n# ascii\n%d %d\n255\n" % (w, h) + " ".join(str(v) for v in room_crop.tobytes()) + "\n").encode()
p5_16 = b"P5 4 2 65535 " + b"".join(struct.pack(">H", v) for v in [0, 1000, 65535, 32768, 5, 6, 7, 8])
small_rgb = smoke.convert("RGB").resize((16, 16), Image.NEAREST)
rgba = small_rgb.convert("RGBA")
rgba.putpixel((3, 3), (0, 0, 0, 0))
rgba.putpixel((4, 3), (255, 0, 0, 128))

# (a) image decoding and modalities
write("image_decode", "smoke.png", smoke_png)
write("image_decode", "rgba16.png", png(rgba))
write("image_decode", "gray.png", png(room_crop))
write("image_decode", "palette.png", png(small_rgb.convert("P")))
write("image_decode", "gray16.png", png(room_crop.convert("I;16")))
write("image_decode", "room.pgm", p5)
write("image_decode", "room_ascii.pgm", p2[:400])

# (b) PGM
write("pgm", "room.pgm", p5)
write("pgm", "room_ascii.pgm", p2)
write("pgm", "sixteen_bit.pgm", p5_16)
write("pgm", "comments.pgm", b"P2\n#a\n2 #b\n2\n#c\n15\n0 15\n7 #d\n8\n")

# (c) map_server: u16 LE YAML length, YAML, image
yaml = open(os.path.join(FIX, "yujin_inno_room.yaml"), "rb").read()
def pair(y, img):
    return struct.pack("<H", len(y)) + y + img
write("map_server", "room_pgm", pair(yaml, p5))
write("map_server", "scale_png", pair(b"image: m.png\nmode: scale\nresolution: 0.1\norigin: [1.0, -2.0, 0.5]\nnegate: 1\n", png(rgba)))
write("map_server", "raw_nav2", pair(b"image: m.pgm\nmode: raw\nresolution: 0.05\norigin: [0, 0, 0]\nfree_thresh: 0.25\n", p5))

# (d) OccupancyGrid JSON: one selector byte (convention), then the JSON
def grid(wd, ht, data, **extra):
    g = {"header": {"frame_id": "map", "stamp": {"sec": 1, "nanosec": 2}},
         "info": {"resolution": 0.05, "width": wd, "height": ht,
                  "origin": {"position": {"x": -1.0, "y": 2.0, "z": 0.0},
                             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}},
         "data": data}
    g.update(extra)
    return g
cells = [(-1 if (i % 7 == 0) else (100 if i % 5 == 0 else 0)) for i in range(8 * 6)]
write("occupancy_json", "bare", b"\x00" + json.dumps(grid(8, 6, cells)).encode())
write("occupancy_json", "binary", b"\x02" + json.dumps(grid(3, 2, [0, 1, -1, 1, 0, 0])).encode())
write("occupancy_json", "request", b"\x01" + json.dumps({
    "occupancy_grid": grid(4, 3, [0, 50, 100, -1, 10, 90, 0, 0, 70, 30, -1, 100]),
    "thresholds": {"occupied": 0.6, "free": 0.2, "convention": "percent"},
    "mask": {"mode": "unknown_cells"}}).encode())

# (e) masks: selector byte (0 query, 1 grid string, 2 JSON, 3 pixel-mask image), threshold byte
rows = ["11111111111111"] * 3 + ["11100000000111"] * 8 + ["1111111##....."] * 3
for name, sel, text in [
    ("fov", 0, "fov_rings:2"), ("visible", 0, "visible:0,1,2,13,195"), ("masked", 0, "masked: 0, 14 ,15"),
    ("querygrid", 0, "grid:" + "/".join(rows)), ("unknown", 0, "unknown_cells"),
    ("gridtext", 1, "\n".join(rows) + "\n"),
    ("json_grid", 2, json.dumps({"mode": "grid", "grid": "/".join(rows)})),
    ("json_fov", 2, json.dumps({"mode": "fov", "rings": 3})),
    ("json_visible", 2, json.dumps({"mode": "visible", "patches": [5, 6, 7]})),
]:
    write("mask", name, bytes([sel, 255]) + text.encode())
mask224 = Image.new("L", (224, 224), 0)
mask224.paste(255, (0, 0, 150, 224))
write("mask", "pixel224", bytes([3, 128]) + png(mask224))
mask300 = Image.new("LA", (300, 100), (0, 255))
mask300.paste((255, 255), (0, 0, 40, 100))
write("mask", "pixel300", bytes([3, 255]) + png(mask300))

# (f) endpoints: endpoint byte, content-type byte, query length byte, query, body
def req(e, t, query, body):
    q = query.encode()
    return bytes([e, t, len(q)]) + q + (body if isinstance(body, bytes) else json.dumps(body).encode())
small = png(smoke.convert("RGB").resize((64, 48), Image.NEAREST))
b64 = base64.b64encode(small).decode()
write("endpoints", "inpaint_png", req(0, 1, "fov_rings=2&output=labels", small))
write("endpoints", "inpaint_pgm", req(0, 2, "modality=binary&mask=unknown", p5))
write("endpoints", "inpaint_json", req(0, 0, "", {"image": b64, "mask": {"mode": "visible", "patches": [0, 1]}, "threshold": 0.5}))
write("endpoints", "uncertainty", req(1, 0, "", {"image": b64, "n": 2, "sigma": 0.1, "seed": 3}))
write("endpoints", "occupancy", req(2, 0, "", grid(8, 6, cells)))
write("endpoints", "occupancy_ms", req(2, 0, "", {"map_server": {"yaml": yaml.decode(), "image": base64.b64encode(p5).decode()}}))
write("endpoints", "navigate", req(3, 0, "", {"map": {"image": b64}, "robot": {"x": 30, "y": 20}, "goal": {"x": 40, "y": 30},
    "prediction": True, "include_costmap": True, "max_step": 8,
    "unknown_policy": {"kind": "predicted_with_penalty", "threshold": 0.01, "penalty": 5.0}, "uncertainty": {"n": 2}}))
write("endpoints", "explore", req(4, 0, "", {"map": {"image": b64}, "robots": [{"x": 30, "y": 20}, {"x": 31, "y": 21}],
    "algorithm": "kmeans_u2", "footprint": 8, "prev_centres": [{"x": 3.5, "y": 4.0}], "phase": "explore"}))
write("endpoints", "explore_grid", req(4, 0, "", {"map": {"occupancy_grid": grid(8, 6, cells)}, "robots": [{"x": 1, "y": 1}],
    "coords": "grid", "algorithm": "lawnmower", "predict": False}))
write("endpoints", "info", req(6, 0, "", b""))

# (g) planner: arbitrary bytes, structure comes from the `arbitrary` derive
import random
rng = random.Random(7)
for i in range(6):
    write("planner", "random%d" % i, bytes(rng.randrange(256) for _ in range(96 + 64 * i)))
