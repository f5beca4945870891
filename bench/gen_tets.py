"""A seeded tetrahedral mesh for memory benchmarks, written as VTK XML UnstructuredGrid (.vtu).

An n×n×n lattice is bent into a C-shaped thick cylinder shell (radius 0.5..1, angle 0..1.6π,
height 0..1), its points jittered, and each lattice cube split into six tetrahedra around its main
diagonal (the Kuhn split, conforming across cubes): n³ points and 6(n−1)³ cells, the ~6 cells per
point of a typical unstructured tetrahedral mesh. The domain is not a box, so `nif compress`
extracts its boundary and trains a neural SDF. Point array "f": a smooth field with a few bumps.
Layout as VTK writes it by default: appended raw data, Float32 points, Int64 connectivity and
offsets, UInt8 types, UInt64 headers; `--zlib` compresses each array in 32 KiB blocks like
vtkZLibDataCompressor.

    python3 gen_tets.py N OUT.vtu [--zlib] [--grade G]     (N = 100 gives 10⁶ points)

`--grade G` (default 1: uniform) maps the radial lattice coordinate u to u^G after the jitter, so
the cells' radial size grows from about (1/(N−1))^G / 2 at the inner wall to G/(2(N−1)) at the
outer one, each radial line of points straight (one angular and axial jitter): a graded,
boundary-layer-like mesh (bench/mesh_delta.sh uses it for the mesh step δ).
"""
import sys, zlib
import numpy as np

n = int(sys.argv[1]) if len(sys.argv) > 1 else 100
out = sys.argv[2] if len(sys.argv) > 2 else f"tets{n}.vtu"
use_zlib = "--zlib" in sys.argv[3:]
grade = float(sys.argv[sys.argv.index("--grade") + 1]) if "--grade" in sys.argv else 1.0
rng = np.random.default_rng(11)

u = np.linspace(0.0, 1.0, n)
U, V, W = np.meshgrid(u, u, u, indexing="ij")  # index i + n (j + n k) after the transpose below
U, V, W = (a.transpose(2, 1, 0).ravel() for a in (U, V, W))
h = 1.0 / (n - 1)
U = U + rng.uniform(-0.15, 0.15, U.size) * h * ((U > 0) & (U < 1))
jv = rng.uniform(-0.15, 0.15, V.size) * h * ((V > 0) & (V < 1))
jw = rng.uniform(-0.15, 0.15, W.size) * h * ((W > 0) & (W < 1))
if grade != 1.0:
    # A boundary layer: each radial line of points keeps one angular and axial jitter (that of
    # its point at the inner wall), so the thin cells stay thin instead of slanting.
    jv, jw = (np.broadcast_to(a.reshape(n, n, n)[:, :, :1], (n, n, n)).ravel() for a in (jv, jw))
    U = np.clip(U, 0.0, 1.0) ** grade
V = V + jv
W = W + jw
r = 0.5 + 0.5 * U
theta = 1.6 * np.pi * V
pts = np.stack([r * np.cos(theta), r * np.sin(theta), W], axis=1).astype(np.float32)
f = (np.sin(4 * pts[:, 0]) * np.cos(3 * pts[:, 1]) + pts[:, 2]
     + sum(np.exp(-((pts - c) ** 2).sum(1) / 0.02) for c in rng.uniform(-0.8, 0.8, (6, 3))))
f = f.astype(np.float32)

i, j, k = np.meshgrid(np.arange(n - 1), np.arange(n - 1), np.arange(n - 1), indexing="ij")
base = (i + n * (j + n * k)).ravel().astype(np.int64)
off = np.array([0, 1, n, n + 1, n * n, n * n + 1, n * n + n, n * n + n + 1], dtype=np.int64)
c = base[:, None] + off[None, :]  # the cube's 8 corners, bit b of the corner number = axis b
# Six tetrahedra 0-a-b-7 along the paths from corner 0 to corner 7, one axis at a time.
paths = [(1, 3), (1, 5), (2, 3), (2, 6), (4, 5), (4, 6)]
tets = np.concatenate([np.stack([c[:, 0], c[:, a], c[:, b], c[:, 7]], 1) for a, b in paths])
cells = tets.shape[0]
conn = tets.astype(np.int64).ravel()
offsets = (4 * np.arange(1, cells + 1)).astype(np.int64)
types = np.full(cells, 10, dtype=np.uint8)

def block(a: np.ndarray) -> bytes:
    raw = a.tobytes()
    if not use_zlib:
        return np.uint64(len(raw)).tobytes() + raw
    bs = 32768
    chunks = [zlib.compress(raw[s:s + bs], 6) for s in range(0, len(raw), bs)] or [b""]
    last = len(raw) - bs * (len(chunks) - 1)
    head = np.array([len(chunks), bs, last if last != bs else 0] + [len(x) for x in chunks],
                    dtype=np.uint64).tobytes()
    return head + b"".join(chunks)

arrays = [("Points", "Float32", 3, pts), ("f", "Float32", 1, f), ("connectivity", "Int64", 1, conn),
          ("offsets", "Int64", 1, offsets), ("types", "UInt8", 1, types)]
blobs, offs, pos = [], {}, 0
for name, _, _, a in arrays:
    b = block(a)
    offs[name] = pos
    blobs.append(b)
    pos += len(b)

def da(name, t, comps):
    return (f'<DataArray type="{t}" Name="{name}" NumberOfComponents="{comps}" '
            f'format="appended" offset="{offs[name]}"/>')

comp = ' compressor="vtkZLibDataCompressor"' if use_zlib else ""
xml = f"""<?xml version="1.0"?>
<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64"{comp}>
<UnstructuredGrid>
<Piece NumberOfPoints="{n ** 3}" NumberOfCells="{cells}">
<PointData Scalars="f">{da("f", "Float32", 1)}</PointData>
<Points>{da("Points", "Float32", 3)}</Points>
<Cells>{da("connectivity", "Int64", 1)}{da("offsets", "Int64", 1)}{da("types", "UInt8", 1)}</Cells>
</Piece>
</UnstructuredGrid>
<AppendedData encoding="raw">
_"""
with open(out, "wb") as fh:
    fh.write(xml.encode())
    for b in blobs:
        fh.write(b)
    fh.write(b"\n</AppendedData>\n</VTKFile>\n")
print(f"{out}: {n ** 3} points, {cells} tetrahedra")
