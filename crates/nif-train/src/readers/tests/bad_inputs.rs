//! The bad-input matrix (docs/RELIABILITY.md): every reader × {empty, truncated at several
//! offsets, wrong magic, NaN / Inf, wrong dims or dtype, declared sizes far beyond the file,
//! mismatched array lengths, open or non-manifold meshes, zero-volume cells, a constant field, a
//! single point}. Each case goes through the stages `nif compress` runs before training (read,
//! then `prepare`, then boundary extraction for cells or SDF sampling for a surface) and must
//! end in the outcome the table documents: a clear error that names the problem, or a
//! documented behaviour. Never a panic.

use std::path::Path;

use super::{Comp, Enc, Writer, f32_arr, i64_arr, image_fixture, mesh_fixture, npy, u8_arr};
use crate::boundary::extract_boundary;
use crate::preprocess::{PrepareOptions, prepare};
use crate::readers::{RawType, ReadOptions, read_bytes, read_obj_bytes};
use crate::sdf_sampling::{SdfSampleOptions, sample_sdf};

/// Runs the stages before training on a dataset file held in memory; returns a trail such as
/// `read ok; prepare error: …` that the cases match against.
fn dataset_trail(name: &str, bytes: &[u8], opts: &ReadOptions) -> String {
    let ds = match read_bytes(Path::new(name), bytes, opts) {
        Ok((ds, _)) => ds,
        Err(e) => return format!("read error: {e}"),
    };
    let mut trail = "read ok".to_owned();
    let prep = match prepare(&ds, &PrepareOptions::default()) {
        Ok(p) => p,
        Err(e) => {
            trail += &format!("; prepare error: {e}");
            // What `--drop-nonfinite` does with it.
            match prepare(
                &ds,
                &PrepareOptions {
                    drop_nonfinite: true,
                },
            ) {
                Ok(p) => {
                    trail += &format!("; dropped: {}", p.notes.join(" | "));
                    p
                }
                Err(e) => return trail + &format!("; dropped error: {e}"),
            }
        }
    };
    trail += "; prepare ok";
    if prep.lipschitz == 0.0 {
        trail += " (constant field)";
    }
    if let Some(cells) = prep.cells.as_ref().filter(|c| !c.is_empty()) {
        trail += &match extract_boundary(&prep.world_points(), cells) {
            Ok(m) => format!("; boundary ok: {} triangles", m.triangles.len()),
            Err(e) => format!("; boundary error: {e}"),
        };
    }
    trail
}

/// The stages a surface (`--domain FILE.obj`, or `nif compress FILE.obj`) goes through.
fn surface_trail(bytes: &[u8]) -> String {
    let mesh = match read_obj_bytes(Path::new("m.obj"), bytes) {
        Ok(m) => m,
        Err(e) => return format!("read error: {e}"),
    };
    let opts = SdfSampleOptions {
        count: 512,
        ..SdfSampleOptions::default()
    };
    match sample_sdf(&mesh, &opts) {
        Ok((_, report)) => format!(
            "read ok; sdf ok (closed: {}; {})",
            report.closed,
            report.warnings.join(" | ")
        ),
        Err(e) => format!("read ok; sdf error: {e}"),
    }
}

/// Checks one row of the matrix: `trail` contains every part of `want`.
#[track_caller]
fn expect(reader: &str, case: &str, trail: &str, want: &[&str]) {
    for w in want {
        assert!(
            trail.contains(w),
            "{reader} × {case}: expected {w:?} in\n  {trail}"
        );
    }
}

/// Cuts at a few offsets: the first bytes, inside the header, the middle, near the end.
fn cuts(len: usize) -> Vec<usize> {
    let mut v = vec![0, 1, 5, 12, 40, len / 3, len / 2, len - 30, len - 12];
    v.retain(|&c| c < len);
    v.dedup();
    v
}

/// `good` cut at each of [`cuts`] is refused, or (when the cut only loses closing tags or
/// trailing white space) read as exactly the dataset the whole file holds: never a silently
/// shorter or different one.
#[track_caller]
fn truncations(reader: &str, name: &str, good: &[u8], opts: &ReadOptions) {
    let (whole, _) = read_bytes(Path::new(name), good, opts).expect("the uncut file reads");
    for cut in cuts(good.len()) {
        if let Ok((ds, _)) = read_bytes(Path::new(name), &good[..cut], opts) {
            assert!(
                ds == whole,
                "{reader} × truncated at {cut} of {}: read as a different dataset",
                good.len()
            );
        }
    }
}

fn f32_le(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A 3×3×3 `<f4` volume with the value `f(i)`.
fn npy_volume(f: impl Fn(usize) -> f32) -> Vec<u8> {
    let v: Vec<f32> = (0..27).map(f).collect();
    npy("<f4", false, &[3, 3, 3], &f32_le(&v))
}

#[test]
fn npy_matrix() {
    let good = npy_volume(|i| i as f32);
    expect(
        "npy",
        "good",
        &dataset_trail("a.npy", &good, &ReadOptions::default()),
        &["prepare ok"],
    );
    expect(
        "npy",
        "empty",
        &dataset_trail("a.npy", b"", &ReadOptions::default()),
        &["read error", "no NumPy header"],
    );
    truncations("npy", "a.npy", &good, &ReadOptions::default());
    let mut magic = good.clone();
    magic[1..6].copy_from_slice(b"NUMPX");
    expect(
        "npy",
        "wrong magic",
        &dataset_trail("a.npy", &magic, &ReadOptions::default()),
        &["read error", "no NumPy header"],
    );
    let nan = npy_volume(|i| {
        if i == 4 {
            f32::NAN
        } else if i == 9 {
            f32::INFINITY
        } else {
            i as f32
        }
    });
    expect(
        "npy",
        "NaN/Inf",
        &dataset_trail("a.npy", &nan, &ReadOptions::default()),
        &[
            "prepare error",
            "2 of 27 samples are NaN or Inf",
            "dropped 2 of 27",
        ],
    );
    let flat = npy("<f4", false, &[27], &f32_le(&[1.0; 27]));
    expect(
        "npy",
        "1-D array",
        &dataset_trail("a.npy", &flat, &ReadOptions::default()),
        &["read error", "shape"],
    );
    let table5 = npy("<f4", false, &[3, 5], &f32_le(&[1.0; 15]));
    expect(
        "npy",
        "N×5 table",
        &dataset_trail("a.npy", &table5, &ReadOptions::default()),
        &["read error", "N×4"],
    );
    let four_d = npy("<f4", false, &[1, 3, 3, 3], &f32_le(&[1.0; 27]));
    expect(
        "npy",
        "4-D array",
        &dataset_trail("a.npy", &four_d, &ReadOptions::default()),
        &["read error", "shape"],
    );
    let complex = npy("<c8", false, &[3, 3, 3], &[0; 27 * 8]);
    expect(
        "npy",
        "complex dtype",
        &dataset_trail("a.npy", &complex, &ReadOptions::default()),
        &["read error", "not supported"],
    );
    let text = npy("<U4", false, &[3, 3, 3], &[0; 27 * 16]);
    expect(
        "npy",
        "string dtype",
        &dataset_trail("a.npy", &text, &ReadOptions::default()),
        &["read error"],
    );
    let huge = npy(
        "<f4",
        false,
        &[100_000, 100_000, 100_000],
        &f32_le(&[1.0; 27]),
    );
    expect(
        "npy",
        "declared size far beyond the file",
        &dataset_trail("a.npy", &huge, &ReadOptions::default()),
        &["read error", "only 108 bytes follow"],
    );
    let overflow = npy("<f8", false, &[1 << 30, 1 << 30, 1 << 30], &[]);
    expect(
        "npy",
        "declared size overflows",
        &dataset_trail("a.npy", &overflow, &ReadOptions::default()),
        &["read error"],
    );
    let constant = npy_volume(|_| 2.5);
    expect(
        "npy",
        "constant field",
        &dataset_trail("a.npy", &constant, &ReadOptions::default()),
        &["prepare ok (constant field)"],
    );
    let one = npy("<f4", false, &[1, 1, 1], &f32_le(&[3.0]));
    expect(
        "npy",
        "single point",
        &dataset_trail("a.npy", &one, &ReadOptions::default()),
        &["prepare error"],
    );
    let one_row = npy("<f4", false, &[1, 4], &f32_le(&[0.0, 0.0, 0.0, 3.0]));
    expect(
        "npy",
        "single-row table",
        &dataset_trail("a.npy", &one_row, &ReadOptions::default()),
        &["prepare error"],
    );
    let same_place = npy(
        "<f4",
        false,
        &[3, 4],
        &f32_le(&[1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0]),
    );
    expect(
        "npy",
        "coincident points",
        &dataset_trail("a.npy", &same_place, &ReadOptions::default()),
        &["prepare error"],
    );
}

#[test]
fn raw_matrix() {
    let opts = |dims: [usize; 3], t: RawType| ReadOptions {
        field: None,
        raw: Some((dims, t)),
    };
    let good: Vec<u8> = f32_le(&(0..27).map(|i| i as f32).collect::<Vec<_>>());
    let o = opts([3, 3, 3], RawType::F32);
    expect(
        "raw",
        "good",
        &dataset_trail("a.raw", &good, &o),
        &["prepare ok"],
    );
    expect(
        "raw",
        "empty",
        &dataset_trail("a.raw", b"", &o),
        &["read error", "expected 108 bytes"],
    );
    for cut in cuts(good.len()) {
        expect(
            "raw",
            &format!("truncated at {cut}"),
            &dataset_trail("a.raw", &good[..cut], &o),
            &["read error", "expected 108 bytes"],
        );
    }
    let mut long = good.clone();
    long.push(0);
    expect(
        "raw",
        "a byte too many",
        &dataset_trail("a.raw", &long, &o),
        &["read error", "expected 108 bytes"],
    );
    expect(
        "raw",
        "wrong dtype",
        &dataset_trail("a.raw", &good, &opts([3, 3, 3], RawType::F64)),
        &["read error", "expected 216 bytes"],
    );
    expect(
        "raw",
        "no --raw-dims",
        &dataset_trail("a.raw", &good, &ReadOptions::default()),
        &["read error", "give its dimensions and sample type"],
    );
    expect(
        "raw",
        "declared size far beyond the file",
        &dataset_trail("a.raw", &good, &opts([100_000; 3], RawType::F32)),
        &["read error", "expected 4000000000000000 bytes"],
    );
    expect(
        "raw",
        "declared size overflows",
        &dataset_trail("a.raw", &good, &opts([1 << 40; 3], RawType::F32)),
        &["read error"],
    );
    let nan = f32_le(
        &(0..27)
            .map(|i| if i == 0 { f32::NAN } else { i as f32 })
            .collect::<Vec<_>>(),
    );
    expect(
        "raw",
        "NaN",
        &dataset_trail("a.raw", &nan, &o),
        &[
            "prepare error",
            "1 of 27 samples are NaN or Inf",
            "dropped 1 of 27",
        ],
    );
    expect(
        "raw",
        "constant field",
        &dataset_trail("a.raw", &[7u8; 27], &opts([3, 3, 3], RawType::U8)),
        &["prepare ok (constant field)"],
    );
    expect(
        "raw",
        "single point",
        &dataset_trail("a.raw", &[7u8], &opts([1, 1, 1], RawType::U8)),
        &["prepare error"],
    );
}

/// A 3×3×3 ImageData, ascii, with values `v` (27 of them, or as many as a case gives).
fn vti(extent: &str, v: &[f32]) -> Vec<u8> {
    let mut w = Writer::new(Enc::Ascii, false, Comp::None);
    let a = w.array(&f32_arr("s", v, 1));
    w.file(
        "ImageData",
        &format!(
            "<ImageData WholeExtent=\"{extent}\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n\
             <Piece Extent=\"{extent}\">\n<PointData Scalars=\"s\">\n{a}</PointData>\n</Piece>\n\
             </ImageData>\n"
        ),
    )
}

#[test]
fn vti_matrix() {
    let ramp: Vec<f32> = (0..27).map(|i| i as f32).collect();
    let o = ReadOptions::default();
    expect(
        "vti",
        "good",
        &dataset_trail("a.vti", &vti("0 2 0 2 0 2", &ramp), &o),
        &["prepare ok"],
    );
    expect(
        "vti",
        "empty",
        &dataset_trail("a.vti", b"", &o),
        &["read error", "not a VTK XML file"],
    );
    for (enc, comp) in [
        (Enc::Ascii, Comp::None),
        (Enc::Binary, Comp::Partial),
        (Enc::AppendedRaw, Comp::Full),
        (Enc::AppendedBase64, Comp::None),
    ] {
        let good = image_fixture(enc, false, comp);
        expect(
            "vti",
            &format!("{enc:?} {comp:?} good"),
            &dataset_trail("a.vti", &good, &o),
            &["prepare ok"],
        );
        truncations("vti", "a.vti", &good, &o);
    }
    let wrong = String::from_utf8(vti("0 2 0 2 0 2", &ramp))
        .unwrap()
        .replace("<VTKFile", "<VTXFile")
        .replace("</VTKFile", "</VTXFile");
    expect(
        "vti",
        "wrong magic",
        &dataset_trail("a.vti", wrong.as_bytes(), &o),
        &["read error", "not a VTK XML file"],
    );
    let mut nan = ramp.clone();
    nan[13] = f32::NAN;
    expect(
        "vti",
        "NaN",
        &dataset_trail("a.vti", &vti("0 2 0 2 0 2", &nan), &o),
        &[
            "prepare error",
            "1 of 27 samples are NaN or Inf",
            "dropped 1 of 27",
        ],
    );
    expect(
        "vti",
        "too few values",
        &dataset_trail("a.vti", &vti("0 2 0 2 0 2", &ramp[..20]), &o),
        &["read error"],
    );
    expect(
        "vti",
        "too many values",
        &dataset_trail("a.vti", &vti("0 2 0 2 0 1", &ramp), &o),
        &["read error"],
    );
    expect(
        "vti",
        "declared extent far beyond the file",
        &dataset_trail("a.vti", &vti("0 99999 0 99999 0 99999", &ramp), &o),
        &["read error"],
    );
    expect(
        "vti",
        "inverted extent",
        &dataset_trail("a.vti", &vti("2 0 0 2 0 2", &ramp), &o),
        &["read error"],
    );
    expect(
        "vti",
        "constant field",
        &dataset_trail("a.vti", &vti("0 2 0 2 0 2", &[4.0; 27]), &o),
        &["prepare ok (constant field)"],
    );
    expect(
        "vti",
        "single point",
        &dataset_trail("a.vti", &vti("0 0 0 0 0 0", &[4.0]), &o),
        &["prepare error"],
    );
    expect(
        "vti",
        "unknown field",
        &dataset_trail(
            "a.vti",
            &vti("0 2 0 2 0 2", &ramp),
            &ReadOptions {
                field: Some("nope".into()),
                raw: None,
            },
        ),
        &["read error", "no point array named \"nope\""],
    );
}

/// An UnstructuredGrid, ascii: `points` (x y z each), one value per entry of `values`, cells of
/// VTK `types` with `conn` and `offsets`.
fn vtu(points: &[f32], values: &[f32], conn: &[i64], offsets: &[i64], types: &[u8]) -> Vec<u8> {
    let mut w = Writer::new(Enc::Ascii, false, Comp::None);
    let t = w.array(&f32_arr("T", values, 1));
    let p = w.array(&f32_arr("Points", points, 3));
    let (c, o, ty): (String, String, String) = (
        w.array(&i64_arr("connectivity", conn)),
        w.array(&i64_arr("offsets", offsets)),
        w.array(&u8_arr("types", types)),
    );
    w.file(
        "UnstructuredGrid",
        &format!(
            "<UnstructuredGrid>\n<Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">\n\
             <PointData>\n{t}</PointData>\n<Points>\n{p}</Points>\n<Cells>\n{c}{o}{ty}</Cells>\n\
             </Piece>\n</UnstructuredGrid>\n",
            points.len() / 3,
            types.len()
        ),
    )
}

/// Two unit tetrahedra sharing the face (1, 2, 3).
const TWO_TETS: [f32; 15] = [0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0., 1., 1., 1., 1.];

#[test]
fn vtu_matrix() {
    let o = ReadOptions::default();
    let vals = [0.0, 1.0, 2.0, 3.0, 4.0];
    let two = |pts: &[f32], v: &[f32]| vtu(pts, v, &[0, 1, 2, 3, 1, 2, 3, 4], &[4, 8], &[10, 10]);
    expect(
        "vtu",
        "good",
        &dataset_trail("a.vtu", &two(&TWO_TETS, &vals), &o),
        &["prepare ok", "boundary ok: 6 triangles"],
    );
    expect(
        "vtu",
        "empty",
        &dataset_trail("a.vtu", b"", &o),
        &["read error", "not a VTK XML file"],
    );
    for (enc, comp) in [
        (Enc::Ascii, Comp::None),
        (Enc::Binary, Comp::Partial),
        (Enc::AppendedRaw, Comp::Full),
    ] {
        let good = mesh_fixture(enc, comp, &[]);
        expect(
            "vtu",
            &format!("{enc:?} {comp:?} good"),
            &dataset_trail("a.vtu", &good, &o),
            &["prepare ok", "boundary ok"],
        );
        truncations("vtu", "a.vtu", &good, &o);
    }
    let wrong = String::from_utf8(two(&TWO_TETS, &vals))
        .unwrap()
        .replacen("<VTKFile", "<VTKFiel", 1);
    expect(
        "vtu",
        "wrong magic",
        &dataset_trail("a.vtu", wrong.as_bytes(), &o),
        &["read error", "not a VTK XML file"],
    );
    expect(
        "vtu",
        "NaN value",
        &dataset_trail(
            "a.vtu",
            &two(&TWO_TETS, &[0.0, f32::NAN, 2.0, 3.0, 4.0]),
            &o,
        ),
        &[
            "prepare error",
            "1 of 5 samples are NaN or Inf",
            "dropped 1 of 5",
            "cells touched a dropped sample",
        ],
    );
    let mut inf_point = TWO_TETS;
    inf_point[12] = f32::INFINITY;
    expect(
        "vtu",
        "Inf coordinate",
        &dataset_trail("a.vtu", &two(&inf_point, &vals), &o),
        &["prepare error", "dropped 1 of 5"],
    );
    expect(
        "vtu",
        "fewer values than points",
        &dataset_trail("a.vtu", &two(&TWO_TETS, &vals[..4]), &o),
        &["read error"],
    );
    expect(
        "vtu",
        "more values than points",
        &dataset_trail("a.vtu", &two(&TWO_TETS, &[1.0; 7]), &o),
        &["read error"],
    );
    expect(
        "vtu",
        "cell index out of range",
        &dataset_trail(
            "a.vtu",
            &vtu(&TWO_TETS, &vals, &[0, 1, 2, 9], &[4], &[10]),
            &o,
        ),
        &["error"],
    );
    expect(
        "vtu",
        "offsets beyond the connectivity",
        &dataset_trail(
            "a.vtu",
            &vtu(&TWO_TETS, &vals, &[0, 1, 2, 3], &[4, 40], &[10, 10]),
            &o,
        ),
        &["error"],
    );
    expect(
        "vtu",
        "declared NumberOfPoints far beyond the file",
        &dataset_trail(
            "a.vtu",
            &String::from_utf8(two(&TWO_TETS, &vals))
                .unwrap()
                .replace("NumberOfPoints=\"5\"", "NumberOfPoints=\"400000000\"")
                .into_bytes(),
            &o,
        ),
        &["read error"],
    );
    // Two tetrahedra that share only an edge: the boundary is two closed surfaces glued along it
    // (a non-manifold edge); extraction keeps both.
    let edge_pts = [
        0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0., 1., 0., -1., 0., 0., 0., -1.,
    ];
    expect(
        "vtu",
        "non-manifold (edge-sharing cells)",
        &dataset_trail(
            "a.vtu",
            &vtu(
                &edge_pts,
                &[0., 1., 2., 3., 4., 5.],
                &[0, 1, 2, 3, 0, 1, 4, 5],
                &[4, 8],
                &[10, 10],
            ),
            &o,
        ),
        &["boundary ok: 8 triangles"],
    );
    // A flat tetrahedron (four coplanar points) beside a good one.
    let flat_pts = [
        0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0., 1., 2., 0., 0., 3., 0., 0., 2., 1., 0., 3., 1.,
        0.,
    ];
    expect(
        "vtu",
        "zero-volume cell",
        &dataset_trail(
            "a.vtu",
            &vtu(
                &flat_pts,
                &[0., 1., 2., 3., 4., 5., 6., 7.],
                &[0, 1, 2, 3, 4, 5, 6, 7],
                &[4, 8],
                &[10, 10],
            ),
            &o,
        ),
        &["boundary"],
    );
    expect(
        "vtu",
        "all cells zero-volume",
        &dataset_trail(
            "a.vtu",
            &vtu(&[0.; 12], &[0., 1., 2., 3.], &[0, 1, 2, 3], &[4], &[10]),
            &o,
        ),
        &["prepare error"],
    );
    expect(
        "vtu",
        "constant field",
        &dataset_trail("a.vtu", &two(&TWO_TETS, &[1.0; 5]), &o),
        &["prepare ok (constant field)", "boundary ok"],
    );
    expect(
        "vtu",
        "single point, no cells",
        &dataset_trail("a.vtu", &vtu(&[1., 2., 3.], &[1.0], &[], &[], &[]), &o),
        &["prepare error"],
    );
    expect(
        "vtu",
        "only 2-D cells (a point cloud)",
        &dataset_trail("a.vtu", &vtu(&TWO_TETS, &vals, &[0, 1, 2], &[3], &[5]), &o),
        &["prepare ok"],
    );
}

/// A legacy STRUCTURED_POINTS file of `dims` with `values`.
fn legacy(dims: &str, n: usize, values: &[f32]) -> Vec<u8> {
    let v: Vec<String> = values.iter().map(|x| x.to_string()).collect();
    format!(
        "# vtk DataFile Version 3.0\ngrid\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS {dims}\n\
         ORIGIN 0 0 0\nSPACING 1 1 1\nPOINT_DATA {n}\nSCALARS s float 1\nLOOKUP_TABLE default\n{}\n",
        v.join(" ")
    )
    .into_bytes()
}

#[test]
fn vtk_legacy_matrix() {
    let o = ReadOptions::default();
    let ramp: Vec<f32> = (0..27).map(|i| i as f32).collect();
    let good = legacy("3 3 3", 27, &ramp);
    expect(
        "vtk",
        "good",
        &dataset_trail("a.vtk", &good, &o),
        &["prepare ok"],
    );
    expect(
        "vtk",
        "empty",
        &dataset_trail("a.vtk", b"", &o),
        &["read error"],
    );
    truncations("vtk", "a.vtk", &good, &o);
    let mut magic = good.clone();
    magic[2..5].copy_from_slice(b"vtx");
    expect(
        "vtk",
        "wrong magic",
        &dataset_trail("a.vtk", &magic, &o),
        &["read error"],
    );
    let mut nan = ramp.clone();
    nan[0] = f32::NAN;
    // ASCII legacy files cannot spell NaN (vtkio reads numbers only): a parse error.
    expect(
        "vtk",
        "NaN (ASCII)",
        &dataset_trail("a.vtk", &legacy("3 3 3", 27, &nan), &o),
        &["read error", "Parse error"],
    );
    // A binary legacy file can hold one.
    let mut bin = b"# vtk DataFile Version 3.0\ngrid\nBINARY\nDATASET STRUCTURED_POINTS\n\
        DIMENSIONS 3 3 3\nORIGIN 0 0 0\nSPACING 1 1 1\nPOINT_DATA 27\nSCALARS s float 1\n\
        LOOKUP_TABLE default\n"
        .to_vec();
    bin.extend(nan.iter().flat_map(|v| v.to_be_bytes()));
    bin.push(b'\n');
    expect(
        "vtk",
        "NaN (binary)",
        &dataset_trail("a.vtk", &bin, &o),
        &["prepare error", "1 of 27 samples are NaN or Inf"],
    );
    expect(
        "vtk",
        "too few values",
        &dataset_trail("a.vtk", &legacy("3 3 3", 27, &ramp[..20]), &o),
        &["read error"],
    );
    expect(
        "vtk",
        "POINT_DATA ≠ dims",
        &dataset_trail("a.vtk", &legacy("3 3 2", 27, &ramp), &o),
        &["read error"],
    );
    expect(
        "vtk",
        "declared dims far beyond the file",
        &dataset_trail("a.vtk", &legacy("99999 99999 99999", 27, &ramp), &o),
        &["read error"],
    );
    expect(
        "vtk",
        "constant field",
        &dataset_trail("a.vtk", &legacy("3 3 3", 27, &[5.0; 27]), &o),
        &["prepare ok (constant field)"],
    );
    expect(
        "vtk",
        "single point",
        &dataset_trail("a.vtk", &legacy("1 1 1", 1, &[5.0]), &o),
        &["prepare error"],
    );
}

fn cube_obj(extra: &str) -> Vec<u8> {
    format!(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
         f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n{extra}"
    )
    .into_bytes()
}

#[test]
fn obj_matrix() {
    expect(
        "obj",
        "good",
        &surface_trail(&cube_obj("")),
        &["sdf ok (closed: true"],
    );
    expect(
        "obj",
        "empty",
        &surface_trail(b""),
        &["read error", "no faces"],
    );
    let good = cube_obj("");
    for cut in cuts(good.len()) {
        // A cut may fall between faces (a valid, smaller file) or inside a line.
        let t = surface_trail(&good[..cut]);
        assert!(
            t.contains("error") || t.contains("closed: false"),
            "obj × truncated at {cut}: {t}"
        );
    }
    expect(
        "obj",
        "wrong magic (binary)",
        &surface_trail(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR"),
        &["read error"],
    );
    expect(
        "obj",
        "NaN vertex",
        &surface_trail(b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n"),
        &["error"],
    );
    expect(
        "obj",
        "index out of range",
        &surface_trail(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"),
        &["read error"],
    );
    expect(
        "obj",
        "open mesh",
        &surface_trail(
            &cube_obj("")
                .split(|&b| b == b'\n')
                .take(13)
                .flat_map(|l| [l, b"\n"].concat())
                .collect::<Vec<u8>>(),
        ),
        &["sdf ok (closed: false"],
    );
    expect(
        "obj",
        "non-manifold (a fin)",
        &surface_trail(&cube_obj("v 0.5 0.5 2\nf 6 7 9\n")),
        &["sdf ok (closed: false"],
    );
    expect(
        "obj",
        "all triangles zero-area",
        &surface_trail(b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"),
        &["sdf error"],
    );
    expect(
        "obj",
        "single point",
        &surface_trail(b"v 0 0 0\np 1\n"),
        &["read error", "no faces"],
    );
}

/// The inputs the fuzzer found that once crashed a target (`fuzz/regressions/`), by name.
fn regression(target: &str, file: &str) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/regressions")
        .join(target)
        .join(file);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn vti_with_elements_hidden_in_its_xml_declaration_is_refused() {
    // Fuzz run 5: a copy of the file's elements inside the `<?xml … ?>` declaration, with an
    // intact zlib header there and one declaring 2³⁹ bytes in the real appended data; the text
    // search checked the copy, vtkio read the real one and allocated 512 GiB.
    let bytes = regression("vti", "crash-a3d1a86536ac00a10d7a8b1fb7fa40ad1654a3cf");
    expect(
        "vti",
        "elements hidden in the XML declaration",
        &dataset_trail("x.vti", &bytes, &ReadOptions::default()),
        &["read error", "XML declaration"],
    );
    // Comments among the elements are refused too: the text search would not skip them.
    let commented =
        b"<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\"><!-- <AppendedData> -->\n</VTKFile>";
    expect(
        "vti",
        "a comment among the elements",
        &dataset_trail("x.vti", commented, &ReadOptions::default()),
        &["read error", "comments"],
    );
    for name in ["x.vtu", "x.vti"] {
        let e = read_bytes(Path::new(name), &bytes, &ReadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("XML declaration"), "{name}: {e}");
    }
}

#[test]
fn vti_zlib_header_declaring_far_more_than_the_extent_is_refused() {
    // Its inline zlib header declares a last block of 2⁶² bytes, which vtkio allocated.
    let bytes = regression("vti", "crash-88863cc0fd48a3f7f57ae38466134c95a5eb3e7e");
    expect(
        "vti",
        "zlib header declares 2⁶² bytes",
        &dataset_trail("x.vti", &bytes, &ReadOptions::default()),
        &[
            "read error",
            "array \"a\"",
            "4611686018427387904",
            "larger than the block size 64",
        ],
    );
}

#[test]
fn vtu_raw_zlib_header_declaring_far_more_than_the_points_is_refused() {
    // Its raw appended zlib header declares 755 MB for 164 Float32 values (656 bytes).
    let bytes = regression("vtu", "oom-793b452820cc6cf914722ad007f712adbc8c3719");
    expect(
        "vtu",
        "raw zlib header declares 755 MB",
        &dataset_trail("x.vtu", &bytes, &ReadOptions::default()),
        &["read error", "array \"Temp\"", "754975376"],
    );
}

#[test]
fn zlib_header_must_match_the_declared_array_length() {
    // A well-formed header whose size disagrees with the extent, and one whose compressed
    // sizes run past the data.
    let f32_header = |nu: u32, np: u32, nc: u32| -> String {
        use base64::Engine;
        base64::engine::general_purpose::STANDARD.encode(
            [1u32, nu, np, nc]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<u8>>(),
        )
    };
    let file = |header: String| {
        format!(
            r#"<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="UInt32" compressor="vtkZLibDataCompressor"><ImageData WholeExtent="0 1 0 1 0 1" Origin="0 0 0" Spacing="1 1 1"><Piece Extent="0 1 0 1 0 1"><PointData><DataArray type="Float32" Name="s" format="binary">{header}eAEBIADf/w==</DataArray></PointData></Piece></ImageData></VTKFile>"#
        )
        .into_bytes()
    };
    expect(
        "vti",
        "zlib size ≠ extent",
        &dataset_trail(
            "x.vti",
            &file(f32_header(64, 64, 8)),
            &ReadOptions::default(),
        ),
        &[
            "read error",
            "array \"s\"",
            "declares 64 bytes",
            "8 × 1 × 4 (Float32) makes 32",
        ],
    );
    expect(
        "vti",
        "compressed sizes past the data",
        &dataset_trail(
            "x.vti",
            &file(f32_header(32, 32, 1 << 30)),
            &ReadOptions::default(),
        ),
        &["read error", "array \"s\"", "1073741824 compressed bytes"],
    );
}

#[test]
fn npy_points_spanning_too_many_scales_for_f32_are_refused() {
    // Points 10⁻⁴¹ apart in a domain of radius 10³⁶: δ underflowed to 0 in f32.
    let bytes = regression("npy", "crash-f36dfce2b62f4b678c4b31b09ebea8c73831b81a");
    expect(
        "npy",
        "scales too wide for f32",
        &dataset_trail("x.npy", &bytes, &ReadOptions::default()),
        &["read ok", "prepare error", "too wide a range of scales"],
    );
}

#[test]
fn npy_headers_longer_than_the_file_are_refused_before_npyz_allocates_them() {
    // Version 3, a header length field of 662,372,470 bytes in a 180-byte file: npyz allocated
    // the declared length first (the fuzzer's malloc limit stopped it).
    let bytes = regression("npy", "oom-2a2f6374cc020890cde326309c074fac5bd4ce10");
    expect(
        "npy",
        "header longer than the file",
        &dataset_trail("x.npy", &bytes, &ReadOptions::default()),
        &["read error", "declares 662372470 header bytes", "holds 180"],
    );
}

#[test]
fn npy_headers_nested_too_deep_are_refused_before_npyz_parses_them() {
    // Fuzz run 4: a header of 120 unclosed `{` made npyz's backtracking grammar (py_literal) run
    // for minutes (over 2 minutes in a release build of `nif compress`).
    let bytes = regression("npy", "timeout-ec81d533b0a831b547c246835ce3730f555a671c");
    let started = std::time::Instant::now();
    expect(
        "npy",
        "nested too deep",
        &dataset_trail("x.npy", &bytes, &ReadOptions::default()),
        &["read error", "nests brackets", "deep"],
    );
    assert!(started.elapsed().as_secs() < 10, "{:?}", started.elapsed());
    // A header longer than NumPy allows (10,000 bytes) is refused too.
    let mut long = b"{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2, 2), }".to_vec();
    long.resize(20_000, b' ');
    long.push(b'\n');
    let mut file = b"\x93NUMPY\x02\x00".to_vec();
    file.extend_from_slice(&(long.len() as u32).to_le_bytes());
    file.extend_from_slice(&long);
    file.extend_from_slice(&[0u8; 32]);
    expect(
        "npy",
        "header too long",
        &dataset_trail("x.npy", &file, &ReadOptions::default()),
        &["read error", "at most 10000"],
    );
}
