"""Helpers of bench/mesh_delta.sh (Step 8, mesh δ): rewrite a .nif's step δ, compare hit masks.

    python3 mesh_delta.py set-delta IN.nif OUT.nif DELTA   copy IN with metadata step_delta = DELTA
    python3 mesh_delta.py hits A.png B.png                  hit pixels of each and their agreement

A .nif is a safetensors file: an 8-byte little-endian header length, a JSON header whose
`__metadata__.nif` is the scene's JSON document, then the tensor bytes (offsets relative to the
end of the header, so the header may change length). The networks are untouched: only the
marching step changes, so two renders differ by δ alone.

A hit pixel is one whose red channel is not 255: the background is white and the surface colour
(`nif_render::march::SURFACE`, red 0.32 plus at most 0.3 of specular) never reaches 255.
"""
import json
import struct
import sys
import zlib


def set_delta(src, dst, delta):
    data = open(src, "rb").read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8:8 + n])
    scene = json.loads(header["__metadata__"]["nif"])
    scene["step_delta"] = float(delta)
    header["__metadata__"]["nif"] = json.dumps(scene)
    raw = json.dumps(header, separators=(",", ":")).encode()
    raw += b" " * (-len(raw) % 8)  # safetensors pads the header to 8 bytes
    with open(dst, "wb") as f:
        f.write(struct.pack("<Q", len(raw)) + raw + data[8 + n:])


def read_png(path):
    """8-bit RGB or RGBA, non-interlaced (what nif writes): (width, height, channels, rows)."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    pos, idat, w = 8, b"", 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour in (2, 6), (path, depth, colour)
            ch = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = w * ch
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for x in range(stride):
            a = line[x - ch] if x >= ch else 0
            b = prev[x]
            c = prev[x - ch] if x >= ch else 0
            if f == 1:
                line[x] = (line[x] + a) & 255
            elif f == 2:
                line[x] = (line[x] + b) & 255
            elif f == 3:
                line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[x] = (line[x] + pred) & 255
        rows.append(bytes(line))
        prev = line
    return w, h, ch, rows


def hit_mask(path):
    w, h, ch, rows = read_png(path)
    return [row[x * ch] != 255 for row in rows for x in range(w)]


def hits(a, b):
    ma, mb = hit_mask(a), hit_mask(b)
    assert len(ma) == len(mb)
    both = sum(x and y for x, y in zip(ma, mb))
    na, nb = sum(ma), sum(mb)
    differ = sum(x != y for x, y in zip(ma, mb))
    lost = nb - both  # reference hits that A misses
    print(json.dumps({"hits": na, "reference_hits": nb, "lost": lost,
                      "lost_pct": round(100.0 * lost / max(nb, 1), 3),
                      "extra": na - both, "mask_equal_pct": round(100.0 * (1 - differ / len(ma)), 3)}))


if __name__ == "__main__":
    if sys.argv[1] == "set-delta":
        set_delta(sys.argv[2], sys.argv[3], sys.argv[4])
    elif sys.argv[1] == "hits":
        hits(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)
