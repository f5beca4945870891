"""Helpers of bench/mesh_delta.sh (Step 8, mesh δ): rewrite a .nif's step δ, compare hit masks.

    python3 mesh_delta.py set-delta IN.nif OUT.nif DELTA   copy IN with metadata step_delta = DELTA
    python3 mesh_delta.py hits A.png REF.png                hit pixels of each and their agreement (JSON)
    python3 mesh_delta.py lost A.png REF.png                the same as a table cell: lost of REF's hits

A .nif is a safetensors file: an 8-byte little-endian header length, a JSON header whose
`__metadata__.nif` is the scene's JSON document, then the tensor bytes (offsets relative to the
end of the header, so the header may change length). The networks are untouched: only the
marching step changes, so two renders differ by δ alone. A file with a checksum (metadata key
`nif.crc32`: the CRC-32 of the document, then of each tensor in name order, its name and its
bytes; `nif_core::weights::CHECKSUM_KEY`) gets it recomputed, as nif refuses a file whose
checksum does not match.

A hit pixel is one whose red channel is not 255: the background is white and the surface colour
(`nif_render::march::SURFACE`, red 0.32 plus at most 0.3 of specular) never reaches 255.
"""
import json
import struct
import sys
import zlib

from nif_png import read_png


def set_delta(src, dst, delta):
    data = open(src, "rb").read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8:8 + n])
    scene = json.loads(header["__metadata__"]["nif"])
    scene["step_delta"] = float(delta)
    header["__metadata__"]["nif"] = json.dumps(scene)
    if "nif.crc32" in header["__metadata__"]:
        header["__metadata__"]["nif.crc32"] = checksum(header, data[8 + n:])
    raw = json.dumps(header, separators=(",", ":")).encode()
    raw += b" " * (-len(raw) % 8)  # safetensors pads the header to 8 bytes
    with open(dst, "wb") as f:
        f.write(struct.pack("<Q", len(raw)) + raw + data[8 + n:])


def checksum(header, tensor_bytes):
    """The file's `nif.crc32`: eight hex digits of the CRC-32 of the nif document, then of each
    tensor in name order, its name and its data."""
    crc = zlib.crc32(header["__metadata__"]["nif"].encode())
    for name in sorted(k for k in header if k != "__metadata__"):
        start, end = header[name]["data_offsets"]
        crc = zlib.crc32(name.encode(), crc)
        crc = zlib.crc32(tensor_bytes[start:end], crc)
    return f"{crc:08x}"


def hit_mask(path):
    return [bool(x) for x in (read_png(path)[:, :, 0] != 255).ravel()]


def hits(a, b):
    ma, mb = hit_mask(a), hit_mask(b)
    assert len(ma) == len(mb)
    both = sum(x and y for x, y in zip(ma, mb))
    na, nb = sum(ma), sum(mb)
    differ = sum(x != y for x, y in zip(ma, mb))
    lost = nb - both  # reference hits that A misses
    return {"hits": na, "reference_hits": nb, "lost": lost,
            "lost_pct": round(100.0 * lost / max(nb, 1), 3),
            "extra": na - both, "mask_equal_pct": round(100.0 * (1 - differ / len(ma)), 3)}


if __name__ == "__main__":
    if sys.argv[1] == "set-delta":
        set_delta(sys.argv[2], sys.argv[3], sys.argv[4])
    elif sys.argv[1] == "hits":
        print(json.dumps(hits(sys.argv[2], sys.argv[3])))
    elif sys.argv[1] == "lost":
        d = hits(sys.argv[2], sys.argv[3])
        extra = f", +{d['extra']}" if d["extra"] else ""
        print(f"{d['lost']} of {d['reference_hits']} ({d['lost_pct']} %){extra}")
    else:
        sys.exit(__doc__)
