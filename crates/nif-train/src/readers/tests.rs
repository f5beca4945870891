//! Reader tests: the real files in `../shared/data`, and small fixtures written here in every
//! encoding (VTK XML ascii / binary / appended base64 / appended raw, UInt32 / UInt64 headers,
//! zlib with a partial or a full last block; legacy VTK; `.npy` in both layouts and orders; raw;
//! OBJ), plus the error cases.

use std::path::{Path, PathBuf};

use base64::Engine;
use base64::engine::general_purpose::STANDARD as B64;

use super::*;
use crate::dataset::{CellKind, Cells};

mod bad_inputs;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/");

/// A dataset of `../shared/data`; a missing one fails with the layout the tests expect.
fn data(name: &str) -> PathBuf {
    let path = PathBuf::from(DATA).join(name);
    assert!(
        path.is_file(),
        "the test dataset {} is missing: the tests read `../shared/data` beside the \
         repository's checkout (clone the repository next to the `shared` folder)",
        path.display()
    );
    path
}

fn field(name: &str) -> ReadOptions {
    ReadOptions {
        field: Some(name.into()),
        raw: None,
    }
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn range(v: &[f32]) -> (f32, f32) {
    v.iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        })
}

// ------------------------------------------------------------------------------ real data

#[test]
fn hydrogen_is_a_64_cubed_float_grid_in_0_1() {
    let (ds, rep) = read_with_report(&data("hydrogen.vti"), &ReadOptions::default()).unwrap();
    let g = ds.grid.unwrap();
    assert_eq!(g.dims, [64, 64, 64]);
    assert_eq!(g.origin, [0.0; 3]);
    assert_eq!(g.spacing, [1.0; 3]);
    assert_eq!(ds.points.len(), 64 * 64 * 64);
    assert_eq!(ds.values.len(), ds.points.len());
    assert!(ds.cells.is_none());
    assert_eq!(ds.field, "probability_density");
    assert!(rep.field_was_default);
    assert!(rep.messages()[0].contains("probability_density"));
    // x fastest, then y, then z.
    assert_eq!(ds.points[1], [1.0, 0.0, 0.0]);
    assert_eq!(ds.points[64], [0.0, 1.0, 0.0]);
    assert_eq!(ds.points[64 * 64], [0.0, 0.0, 1.0]);
    assert_eq!(*ds.points.last().unwrap(), [63.0, 63.0, 63.0]);
    let (lo, hi) = range(&ds.values);
    assert!(lo >= 0.0 && hi <= 1.0 && hi > 0.5, "range {lo}..{hi}");
    // The orbital is symmetric under x → 63 − x (the file's own structure, not our code).
    let at = |i: usize, j: usize, k: usize| ds.values[i + 64 * (j + 64 * k)];
    assert!((at(10, 30, 20) - at(53, 30, 20)).abs() < 1e-4);
}

#[test]
fn neghip_is_a_66_cubed_zlib_u8_grid() {
    let ds = read(&data("neghip.vti"), &field("SLCImage")).unwrap();
    assert_eq!(ds.grid.unwrap().dims, [66, 66, 66]);
    assert_eq!(ds.points.len(), 66 * 66 * 66);
    assert!(
        ds.values
            .iter()
            .all(|v| v.fract() == 0.0 && (0.0..=255.0).contains(v))
    );
    let (lo, hi) = range(&ds.values);
    assert!(lo < 10.0 && hi > 200.0, "range {lo}..{hi}");
}

#[test]
fn disk_out_ref_is_8499_points_7472_hexahedra() {
    let (ds, rep) = read_with_report(&data("disk_out_ref.vtu"), &ReadOptions::default()).unwrap();
    assert_eq!(ds.points.len(), 8499);
    let cells = ds.cells.as_ref().unwrap();
    assert_eq!(cells.len(), 7472);
    assert!(cells.kinds().all(|k| k == CellKind::Hexahedron));
    assert!(cells.is_uniform());
    assert!(cells.connectivity.iter().all(|&v| (v as usize) < 8499));
    assert!(ds.grid.is_none());
    assert_eq!(ds.field, "Temp");
    assert!(rep.field_was_default);
    let (lo, hi) = range(&ds.values);
    // RangeMin / RangeMax written by VTK in the file's header.
    assert!(
        (lo - 293.15).abs() < 0.01 && (hi - 913.15).abs() < 0.01,
        "{lo}..{hi}"
    );
    for name in ["Temp", "Pres", "V", "AsH3", "GaMe3", "CH4", "H2"] {
        assert!(
            rep.point_arrays.iter().any(|a| a.starts_with(name)),
            "{name} not in {:?}",
            rep.point_arrays
        );
    }
}

#[test]
fn disk_out_ref_fields_match_the_ranges_vtk_wrote() {
    let p = data("disk_out_ref.vtu");
    for (name, lo, hi) in [
        ("Pres", 0.006_785_521_7f32, 0.028_818_512f32),
        ("AsH3", 0.080_476_82, 0.184_839_47),
        ("GaMe3", 0.000_222_844_36, 0.007_213_926),
        ("CH4", 0.0, 0.001_170_239_2),
        ("H2", 0.807_613_1, 0.917_687_9),
        ("V:mag", 0.0, 22.418_82),
    ] {
        let ds = read(&p, &field(name)).unwrap();
        let (a, b) = range(&ds.values);
        let tol = 1e-5 * hi.max(1e-3);
        assert!(
            (a - lo).abs() <= tol && (b - hi).abs() <= tol,
            "{name}: {a}..{b}"
        );
        assert_eq!(ds.field, name);
    }
}

#[test]
fn vector_components_and_magnitude() {
    let p = data("disk_out_ref.vtu");
    let mag = read(&p, &field("V:mag")).unwrap().values;
    let comps: Vec<Vec<f32>> = (0..3)
        .map(|i| read(&p, &field(&format!("V:{i}"))).unwrap().values)
        .collect();
    assert!(mag.iter().all(|&m| m >= 0.0));
    assert!(mag.iter().zip(&comps[0]).any(|(m, c)| (m - c).abs() > 1e-3));
    for i in 0..mag.len() {
        let m = (comps[0][i].powi(2) + comps[1][i].powi(2) + comps[2][i].powi(2)).sqrt();
        assert!((m - mag[i]).abs() <= 1e-4 * mag[i].max(1.0), "point {i}");
    }
    // x/y/z spell the same components; a bare vector name means its magnitude, with a warning.
    assert_eq!(read(&p, &field("V:y")).unwrap().values, comps[1]);
    let (v, rep) = read_with_report(&p, &field("V")).unwrap();
    assert_eq!(v.field, "V:mag");
    assert_eq!(v.values, mag);
    assert!(rep.warnings.iter().any(|w| w.contains("magnitude")));
}

#[test]
fn missing_and_out_of_range_fields_say_what_exists() {
    let p = data("disk_out_ref.vtu");
    match read(&p, &field("Density")) {
        Err(Error::MissingField {
            field, available, ..
        }) => {
            assert_eq!(field, "Density");
            assert!(available.contains(&"Temp".to_string()), "{available:?}");
            assert!(
                available.iter().any(|a| a.contains("V:mag")),
                "{available:?}"
            );
        }
        other => panic!("expected MissingField, got {other:?}"),
    }
    let e = read(&p, &field("V:3")).unwrap_err().to_string();
    assert!(e.contains("component 3") && e.contains("V:mag"), "{e}");
    assert!(matches!(read(&p, &field("Temp:mag")), Ok(ds) if ds.field == "Temp:mag"));
}

#[test]
fn obj_surfaces_have_the_published_counts() {
    let bunny = read_obj(&data("bunny.obj")).unwrap();
    assert_eq!((bunny.vertices.len(), bunny.triangles.len()), (1839, 3674));
    let cow = read_obj(&data("cow.obj")).unwrap();
    assert_eq!((cow.vertices.len(), cow.triangles.len()), (2903, 5804));
    for m in [&bunny, &cow] {
        let n = m.vertices.len() as u32;
        assert!(m.triangles.iter().flatten().all(|&i| i < n));
        // Closed surfaces: every edge is shared by exactly two triangles.
        let mut edges = std::collections::HashMap::new();
        for t in &m.triangles {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        assert!(edges.values().all(|&c| c == 2));
    }
}

#[test]
fn damaged_vtk_files_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["hydrogen.vti", "neghip.vti", "disk_out_ref.vtu"] {
        let bytes = std::fs::read(data(name)).unwrap();
        for cut in [600, bytes.len() / 2, bytes.len() - 40] {
            let p = write(dir.path(), name, &bytes[..cut]);
            assert!(
                matches!(read(&p, &ReadOptions::default()), Err(Error::Parse { .. })),
                "{name} cut at {cut}"
            );
        }
    }
}

// ------------------------------------------------------------------------------ format errors

#[test]
fn unknown_extension_lists_the_supported_formats() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "volume.xyz", b"1 2 3");
    match read(&p, &ReadOptions::default()) {
        Err(Error::UnknownFormat { hint, .. }) => {
            for ext in [".vti", ".vtu", ".npy", ".raw"] {
                assert!(hint.contains(ext), "{hint}");
            }
        }
        other => panic!("expected UnknownFormat, got {other:?}"),
    }
    let p = write(dir.path(), "noext", b"1 2 3");
    assert!(matches!(
        read(&p, &ReadOptions::default()),
        Err(Error::UnknownFormat { .. })
    ));
}

#[test]
fn a_non_vtk_file_named_vti_is_a_parse_error() {
    let dir = tempfile::tempdir().unwrap();
    for body in [
        &b"hello, world\n"[..],
        b"<?xml version=\"1.0\"?><html></html>",
        b"\0\xff\x10",
    ] {
        let p = write(dir.path(), "fake.vti", body);
        let e = read(&p, &ReadOptions::default()).unwrap_err();
        assert!(matches!(e, Error::Parse { .. }), "{e:?}");
    }
    let p = write(
        dir.path(),
        "bad.vti",
        br#"<VTKFile type="ImageData"><ImageData"#,
    );
    assert!(matches!(
        read(&p, &ReadOptions::default()),
        Err(Error::Parse { .. })
    ));
    let missing = dir.path().join("missing.vti");
    assert!(matches!(
        read(&missing, &ReadOptions::default()),
        Err(Error::Io { .. })
    ));
}

// ------------------------------------------------------------------------------ VTK XML fixtures

/// How a fixture stores its arrays.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Enc {
    Ascii,
    Binary,
    AppendedBase64,
    AppendedRaw,
}

/// Compression of a fixture.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Comp {
    None,
    /// One zlib block smaller than the block size (np = its size).
    Partial,
    /// One zlib block exactly the block size (np = 0, as VTK writes it).
    Full,
}

/// A zlib stream made of stored (uncompressed) deflate blocks: valid zlib, no compressor needed.
fn zlib_stored(data: &[u8]) -> Vec<u8> {
    let mut out = vec![0x78, 0x01];
    let chunks: Vec<&[u8]> = if data.is_empty() {
        vec![&[][..]]
    } else {
        data.chunks(65535).collect()
    };
    for (i, c) in chunks.iter().enumerate() {
        out.push(u8::from(i + 1 == chunks.len()));
        let len = c.len() as u16;
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(&(!len).to_le_bytes());
        out.extend_from_slice(c);
    }
    let (mut a, mut b) = (1u32, 0u32);
    for &x in data {
        a = (a + u32::from(x)) % 65521;
        b = (b + a) % 65521;
    }
    out.extend_from_slice(&((b << 16) | a).to_be_bytes());
    out
}

fn header_int(v: usize, h64: bool) -> Vec<u8> {
    if h64 {
        (v as u64).to_le_bytes().to_vec()
    } else {
        (v as u32).to_le_bytes().to_vec()
    }
}

/// (header, body) of one array's binary block.
fn block(bytes: &[u8], h64: bool, comp: Comp) -> (Vec<u8>, Vec<u8>) {
    match comp {
        Comp::None => (header_int(bytes.len(), h64), bytes.to_vec()),
        Comp::Partial | Comp::Full => {
            let body = zlib_stored(bytes);
            let (nu, np) = if comp == Comp::Full {
                (bytes.len(), 0)
            } else {
                (32768, bytes.len())
            };
            let head = [1, nu, np, body.len()]
                .iter()
                .flat_map(|&v| header_int(v, h64))
                .collect();
            (head, body)
        }
    }
}

/// One array of a fixture.
struct Arr {
    name: &'static str,
    vtk_type: &'static str,
    comps: usize,
    bytes: Vec<u8>,
    ascii: String,
}

/// An array of `comps`-component tuples of the VTK type `vtk_type`: its little-endian bytes and
/// its ASCII text.
fn arr<T: num_traits::ToBytes + ToString>(
    name: &'static str,
    vtk_type: &'static str,
    v: &[T],
    comps: usize,
) -> Arr {
    let mut bytes = Vec::new();
    for x in v {
        bytes.extend_from_slice(x.to_le_bytes().as_ref());
    }
    Arr {
        name,
        vtk_type,
        comps,
        bytes,
        ascii: v
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" "),
    }
}

fn f32_arr(name: &'static str, v: &[f32], comps: usize) -> Arr {
    arr(name, "Float32", v, comps)
}

fn i16_arr(name: &'static str, v: &[i16], comps: usize) -> Arr {
    arr(name, "Int16", v, comps)
}

fn i64_arr(name: &'static str, v: &[i64]) -> Arr {
    arr(name, "Int64", v, 1)
}

fn u8_arr(name: &'static str, v: &[u8]) -> Arr {
    arr(name, "UInt8", v, 1)
}

/// Writes a VTK XML file: `body(arrays_xml)` places the `<DataArray>` elements of each group.
struct Writer {
    enc: Enc,
    h64: bool,
    comp: Comp,
    appended: Vec<u8>,
}

impl Writer {
    fn new(enc: Enc, h64: bool, comp: Comp) -> Self {
        Self {
            enc,
            h64,
            comp,
            appended: Vec::new(),
        }
    }

    fn array(&mut self, a: &Arr) -> String {
        let head = format!(
            r#"<DataArray type="{}" Name="{}" NumberOfComponents="{}""#,
            a.vtk_type, a.name, a.comps
        );
        let (h, b) = block(&a.bytes, self.h64, self.comp);
        let inline_text = if self.comp == Comp::None {
            B64.encode([h.clone(), b.clone()].concat())
        } else {
            B64.encode(&h) + &B64.encode(&b)
        };
        match self.enc {
            Enc::Ascii => format!("{head} format=\"ascii\">\n{}\n</DataArray>\n", a.ascii),
            Enc::Binary => format!("{head} format=\"binary\">\n{inline_text}\n</DataArray>\n"),
            Enc::AppendedBase64 => {
                let off = self.appended.len();
                self.appended.extend_from_slice(inline_text.as_bytes());
                format!("{head} format=\"appended\" offset=\"{off}\"/>\n")
            }
            Enc::AppendedRaw => {
                let off = self.appended.len();
                self.appended.extend_from_slice(&h);
                self.appended.extend_from_slice(&b);
                format!("{head} format=\"appended\" offset=\"{off}\"></DataArray>\n")
            }
        }
    }

    fn file(&self, kind: &str, inner: &str) -> Vec<u8> {
        let mut attrs = format!(
            r#"type="{kind}" version="1.0" byte_order="LittleEndian" header_type="{}""#,
            if self.h64 { "UInt64" } else { "UInt32" }
        );
        if self.comp != Comp::None {
            attrs.push_str(r#" compressor="vtkZLibDataCompressor""#);
        }
        let mut out = format!("<?xml version=\"1.0\"?>\n<VTKFile {attrs}>\n{inner}").into_bytes();
        match self.enc {
            Enc::AppendedBase64 => {
                out.extend_from_slice(b"<AppendedData encoding=\"base64\">\n_");
                out.extend_from_slice(&self.appended);
                out.extend_from_slice(b"\n</AppendedData>\n");
            }
            Enc::AppendedRaw => {
                out.extend_from_slice(b"<AppendedData encoding=\"raw\">\n   _");
                out.extend_from_slice(&self.appended);
                out.extend_from_slice(b"\n</AppendedData>\n");
            }
            _ => {}
        }
        out.extend_from_slice(b"</VTKFile>\n");
        out
    }
}

/// A 4×2×2 ImageData: "a" = 0.5 i + 0.25 (f32), "b" = (i, −i, 2i) (i16 × 3), "c" cell data.
/// With `Comp::Full` the arrays are sized to exactly fill their one block.
fn image_fixture(enc: Enc, h64: bool, comp: Comp) -> Vec<u8> {
    let n = 16;
    let a: Vec<f32> = (0..n).map(|i| 0.5 * i as f32 + 0.25).collect();
    let b: Vec<i16> = (0..n as i16).flat_map(|i| [i, -i, 2 * i]).collect();
    let c: Vec<f32> = vec![7.0, 8.0, 9.0];
    let mut w = Writer::new(enc, h64, comp);
    let pa = w.array(&f32_arr("a", &a, 1));
    let pb = w.array(&i16_arr("b", &b, 3));
    let cc = w.array(&f32_arr("c", &c, 1));
    let inner = format!(
        r#"<ImageData WholeExtent="0 3 0 1 0 1" Origin="10 20 30" Spacing="0.5 1 2" Direction="1 0 0 0 1 0 0 0 1">
<Piece Extent="0 3 0 1 0 1">
<PointData Scalars="a">
{pa}{pb}</PointData>
<CellData>
{cc}</CellData>
</Piece>
</ImageData>
"#
    );
    w.file("ImageData", &inner)
}

#[test]
fn image_data_loads_in_every_encoding() {
    let dir = tempfile::tempdir().unwrap();
    let mut tried = 0;
    for enc in [
        Enc::Ascii,
        Enc::Binary,
        Enc::AppendedBase64,
        Enc::AppendedRaw,
    ] {
        for h64 in [false, true] {
            for comp in [Comp::None, Comp::Partial, Comp::Full] {
                if enc == Enc::Ascii && comp != Comp::None {
                    continue;
                }
                let what = format!("{enc:?} h64={h64} {comp:?}");
                let p = write(dir.path(), "fixture.vti", &image_fixture(enc, h64, comp));
                let ds =
                    read(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{what}: {e}"));
                let g = ds.grid.unwrap();
                assert_eq!(g.dims, [4, 2, 2], "{what}");
                assert_eq!(g.origin, [10.0, 20.0, 30.0], "{what}");
                assert_eq!(g.spacing, [0.5, 1.0, 2.0], "{what}");
                assert_eq!(ds.field, "a", "{what}");
                for i in 0..16 {
                    assert_eq!(ds.values[i], 0.5 * i as f32 + 0.25, "{what} value {i}");
                }
                assert_eq!(ds.points[5], [10.5, 21.0, 30.0], "{what}");
                let b1 = read(&p, &field("b:1")).unwrap();
                assert_eq!(b1.values[3], -3.0, "{what}");
                let bm = read(&p, &field("b:mag")).unwrap();
                assert!((bm.values[2] - 2.0 * 6f32.sqrt()).abs() < 1e-5, "{what}");
                // Cell data, averaged to the points: the 3 cells along x hold 7, 8, 9, so the
                // points along x take 7, 7.5, 8.5, 9 on every row.
                let (c, rep) = read_with_report(&p, &field("c")).unwrap();
                for (i, v) in c.values.iter().enumerate() {
                    assert_eq!(*v, [7.0, 7.5, 8.5, 9.0][i % 4], "{what} point {i}");
                }
                assert!(
                    rep.warnings
                        .iter()
                        .any(|w| w.contains("\"c\" is cell data")),
                    "{what}: {rep:?}"
                );
                tried += 1;
            }
        }
    }
    assert_eq!(tried, 20);
}

#[test]
fn an_undecodable_array_is_named_not_reported_missing() {
    // Corrupt the zlib stream of "a" (the first array): vtkio drops such arrays silently.
    let dir = tempfile::tempdir().unwrap();
    let mut f = image_fixture(Enc::AppendedRaw, false, Comp::Partial);
    let at = f.windows(2).position(|w| w == [0x78, 0x01]).unwrap();
    f[at] = 0x00;
    let p = write(dir.path(), "broken.vti", &f);
    let e = read(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(
        e.contains("\"a\"") && e.contains("could not be decoded"),
        "{e}"
    );
    // The other arrays still load, with a warning about the lost one.
    let (ds, rep) = read_with_report(&p, &field("b:0")).unwrap();
    assert_eq!(ds.values[4], 4.0);
    assert!(
        rep.warnings.iter().any(|w| w.contains("\"a\"")),
        "{:?}",
        rep.warnings
    );
}

#[test]
fn multi_piece_and_offset_extents_assemble() {
    let dir = tempfile::tempdir().unwrap();
    let f = r#"<?xml version="1.0"?>
<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian">
<ImageData WholeExtent="2 5 0 1 0 0" Origin="1 1 1" Spacing="0.5 0.5 0.5">
<Piece Extent="2 4 0 1 0 0"><PointData><DataArray type="Float64" Name="s" format="ascii">0 1 2 10 11 12</DataArray></PointData></Piece>
<Piece Extent="4 5 0 1 0 0"><PointData><DataArray type="Float64" Name="s" format="ascii">2 3 12 13</DataArray></PointData></Piece>
</ImageData>
</VTKFile>
"#;
    let p = write(dir.path(), "pieces.vti", f.as_bytes());
    let (ds, rep) = read_with_report(&p, &ReadOptions::default()).unwrap();
    assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);
    let g = ds.grid.unwrap();
    assert_eq!(g.dims, [4, 2, 1]);
    // Index (2, 0, 0) of the extent sits at Origin + 2 · spacing.
    assert_eq!(g.origin, [2.0, 1.0, 1.0]);
    assert_eq!(ds.values, vec![0.0, 1.0, 2.0, 3.0, 10.0, 11.0, 12.0, 13.0]);
    assert_eq!(ds.points[7], [3.5, 1.5, 1.0]);
    // A rotated grid is read axis-aligned, and says so.
    let rotated = f.replace(
        r#"Spacing="0.5 0.5 0.5""#,
        r#"Spacing="0.5 0.5 0.5" Direction="0 1 0 -1 0 0 0 0 1""#,
    );
    let p = write(dir.path(), "rotated.vti", rotated.as_bytes());
    let (_, rep) = read_with_report(&p, &ReadOptions::default()).unwrap();
    assert!(
        rep.warnings.iter().any(|w| w.contains("Direction")),
        "{:?}",
        rep.warnings
    );
}

/// An UnstructuredGrid with a tetra, a wedge, a pyramid, a voxel, a triangle and a line
/// (plus `extra` cells of the given (type, nodes)).
fn mesh_fixture(enc: Enc, comp: Comp, extra: &[(u8, usize)]) -> Vec<u8> {
    mesh_fixture_with(enc, false, comp, extra)
}

/// [`mesh_fixture`] with UInt64 block headers when `h64`.
fn mesh_fixture_with(enc: Enc, h64: bool, comp: Comp, extra: &[(u8, usize)]) -> Vec<u8> {
    let mut pts: Vec<f32> = Vec::new();
    let mut add = |x: f32, y: f32, z: f32| {
        pts.extend_from_slice(&[x, y, z]);
    };
    // tetra 0..4
    add(0.0, 0.0, 0.0);
    add(1.0, 0.0, 0.0);
    add(0.0, 1.0, 0.0);
    add(0.0, 0.0, 1.0);
    // wedge 4..10
    for z in [0.0, 1.0] {
        add(2.0, 0.0, z);
        add(3.0, 0.0, z);
        add(2.0, 1.0, z);
    }
    // pyramid 10..15
    add(4.0, 0.0, 0.0);
    add(5.0, 0.0, 0.0);
    add(5.0, 1.0, 0.0);
    add(4.0, 1.0, 0.0);
    add(4.5, 0.5, 1.0);
    // voxel 15..23 (x fastest)
    for z in [0.0, 1.0] {
        for y in [0.0, 1.0] {
            for x in [6.0, 7.0] {
                add(x, y, z);
            }
        }
    }
    let n = pts.len() / 3;
    let mut conn: Vec<i64> = (0..23).collect();
    conn.extend_from_slice(&[0, 1, 2, 5, 6]); // triangle, line
    let mut types: Vec<u8> = vec![10, 13, 14, 11, 5, 3];
    for &(t, k) in extra {
        conn.extend((0..k as i64).map(|i| i % n as i64));
        types.push(t);
    }
    let mut offsets = vec![4i64, 10, 15, 23, 26, 28];
    for &(_, k) in extra {
        offsets.push(offsets.last().unwrap() + k as i64);
    }
    let t: Vec<f32> = (0..n).map(|i| 100.0 + i as f32).collect();
    let u: Vec<f32> = (0..n).flat_map(|i| [i as f32, 0.0, 0.0]).collect();
    let cd: Vec<f32> = (0..types.len()).map(|i| i as f32).collect();
    let mut w = Writer::new(enc, h64, comp);
    let (pt, pu) = (w.array(&f32_arr("T", &t, 1)), w.array(&f32_arr("U", &u, 3)));
    let cdx = w.array(&f32_arr("cd", &cd, 1));
    let px = w.array(&f32_arr("Points", &pts, 3));
    let (cx, ox, tx) = (
        w.array(&i64_arr("connectivity", &conn)),
        w.array(&i64_arr("offsets", &offsets)),
        w.array(&u8_arr("types", &types)),
    );
    let inner = format!(
        r#"<UnstructuredGrid>
<Piece NumberOfPoints="{n}" NumberOfCells="{}">
<PointData>
{pt}{pu}</PointData>
<CellData>
{cdx}</CellData>
<Points>
{px}</Points>
<Cells>
{cx}{ox}{tx}</Cells>
</Piece>
</UnstructuredGrid>
"#,
        types.len()
    );
    w.file("UnstructuredGrid", &inner)
}

#[test]
fn unstructured_cells_are_kept_converted_or_skipped() {
    let dir = tempfile::tempdir().unwrap();
    for (enc, comp) in [
        (Enc::Ascii, Comp::None),
        (Enc::Binary, Comp::Partial),
        (Enc::AppendedRaw, Comp::Full),
        (Enc::AppendedBase64, Comp::Full),
    ] {
        let what = format!("{enc:?} {comp:?}");
        let p = write(dir.path(), "mesh.vtu", &mesh_fixture(enc, comp, &[]));
        let (ds, rep) =
            read_with_report(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(ds.points.len(), 23, "{what}");
        assert_eq!(ds.points[22], [7.0, 1.0, 1.0], "{what}");
        assert_eq!(ds.field, "T");
        assert_eq!(ds.values[3], 103.0);
        let c = ds.cells.as_ref().unwrap();
        assert_eq!(
            c.kinds().collect::<Vec<_>>(),
            vec![
                CellKind::Tetra,
                CellKind::Wedge,
                CellKind::Pyramid,
                CellKind::Hexahedron
            ],
            "{what}"
        );
        assert_eq!(c.cell(0), &[0, 1, 2, 3]);
        assert_eq!(c.cell(1), &[4, 5, 6, 7, 8, 9]);
        assert_eq!(c.cell(2), &[10, 11, 12, 13, 14]);
        // Voxel (x fastest) → hexahedron (round each face).
        assert_eq!(c.cell(3), &[15, 16, 18, 17, 19, 20, 22, 21], "{what}");
        assert_eq!(
            rep.skipped_cells,
            vec![("Line (3)".to_string(), 1), ("Triangle (5)".to_string(), 1)],
            "{what}"
        );
        assert!(
            rep.messages()
                .iter()
                .any(|m| m.contains("skipped 1 Triangle"))
        );
        assert!(rep.warnings.iter().any(|w| w.contains("voxel")));
        // Cell data, averaged over every cell that uses a point (the skipped triangle (0, 1,
        // 2) and line (5, 6) included): cells hold their index 0 … 5.
        let (cd, rep) = read_with_report(&p, &field("cd")).unwrap();
        for (point, want) in [(0, 2.0), (3, 0.0), (5, 3.0), (7, 1.0), (12, 2.0), (20, 3.0)] {
            assert_eq!(cd.values[point], want, "{what} point {point}");
        }
        assert!(
            rep.warnings.iter().any(|w| w.contains("is cell data")),
            "{what}"
        );
        assert_eq!(
            cd.cells.as_ref().map(|c| c.len()),
            ds.cells.as_ref().map(|c| c.len())
        );
        assert_eq!(read(&p, &field("U:0")).unwrap().values[7], 7.0);
    }
}

#[test]
fn the_streaming_vtu_reader_reads_what_vtkio_reads() {
    // Raw appended files take the streaming reader; vtkio (through the raw-to-inline rewrite)
    // must read the same dataset and report from them, for every header width, compression and
    // field choice.
    for h64 in [false, true] {
        for comp in [Comp::None, Comp::Partial, Comp::Full] {
            let bytes = mesh_fixture_with(Enc::AppendedRaw, h64, comp, &[(12, 8), (3, 2)]);
            for spec in [
                None,
                Some("T"),
                Some("U"),
                Some("U:0"),
                Some("U:2"),
                Some("U:mag"),
            ] {
                let what = format!("h64 {h64} {comp:?} field {spec:?}");
                let src = Source::Memory {
                    name: Path::new("m.vtu"),
                    bytes: &bytes,
                };
                let mut streamed_report = ReadReport::default();
                let streamed = vtu_stream::read(src, spec, &mut streamed_report)
                    .unwrap_or_else(|e| panic!("{what}: {e}"))
                    .unwrap_or_else(|| panic!("{what}: not taken by the streaming reader"));
                let mut report = ReadReport::default();
                let parsed = vtk::read_with_vtkio(src, spec, &mut report)
                    .unwrap_or_else(|e| panic!("{what}: {e}"));
                assert_eq!(streamed, parsed, "{what}");
                assert_eq!(streamed_report, report, "{what}");
                assert_eq!(streamed.cells.as_ref().map(Cells::len), Some(5), "{what}");
            }
        }
    }
    // Encodings it leaves to vtkio.
    for enc in [Enc::Ascii, Enc::Binary, Enc::AppendedBase64] {
        let bytes = mesh_fixture(enc, Comp::None, &[]);
        let src = Source::Memory {
            name: Path::new("m.vtu"),
            bytes: &bytes,
        };
        let taken = vtu_stream::read(src, None, &mut ReadReport::default()).unwrap();
        assert!(taken.is_none(), "{enc:?}");
    }
}

#[test]
fn streamed_cells_refused_or_damaged_are_errors() {
    // A quadratic tetra is named with its count, as vtkio's path names it.
    let bytes = mesh_fixture(Enc::AppendedRaw, Comp::None, &[(24, 10)]);
    let p = Path::new("q.vtu");
    let e = read_bytes(p, &bytes, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("1 × QuadraticTetra (24)"), "{e}");
    // Every truncation is an error, never a panic or a short dataset.
    let whole = mesh_fixture(Enc::AppendedRaw, Comp::Partial, &[]);
    let data = find_bytes(&whole, b"_").unwrap();
    // (The closing tags after the data are not needed to read it.)
    let end = find_bytes(&whole, b"\n</AppendedData>").unwrap();
    for cut in (data..end).step_by(7) {
        let r = read_bytes(p, &whole[..cut], &ReadOptions::default());
        assert!(r.is_err(), "cut at {cut} of {} read", whole.len());
    }
}

#[test]
fn a_mesh_too_large_for_the_machine_is_refused_before_it_is_read() {
    if nif_core::memory::available_memory().is_none() {
        eprintln!("SKIP: this system does not say how much memory is available");
        return;
    }
    // 10¹¹ points declared: 1.6 TB for the points alone.
    let whole = mesh_fixture(Enc::AppendedRaw, Comp::None, &[]);
    let at = find_bytes(&whole, b"NumberOfPoints=\"23\"").unwrap();
    let mut huge = whole[..at].to_vec();
    huge.extend_from_slice(b"NumberOfPoints=\"100000000000\"");
    huge.extend_from_slice(&whole[at + b"NumberOfPoints=\"23\"".len()..]);
    let e = read_bytes(Path::new("huge.vtu"), &huge, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("needs about") && e.contains("GiB of memory") && e.contains("available"),
        "{e}"
    );
    assert!(e.contains("100000000000 points"), "{e}");
}

fn find_bytes(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

#[test]
fn unsupported_3d_cells_are_named_with_counts() {
    let dir = tempfile::tempdir().unwrap();
    let f = mesh_fixture(Enc::Ascii, Comp::None, &[(24, 10), (24, 10), (42, 4)]);
    let p = write(dir.path(), "quad.vtu", &f);
    let e = read(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("2 × QuadraticTetra (24)"), "{e}");
    assert!(e.contains("1 × Polyhedron (42)"), "{e}");
}

#[test]
fn a_mesh_without_3d_cells_is_a_point_cloud() {
    let dir = tempfile::tempdir().unwrap();
    let f = r#"<?xml version="1.0"?>
<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian">
<UnstructuredGrid><Piece NumberOfPoints="3" NumberOfCells="1">
<PointData><DataArray type="Float32" Name="s" format="ascii">1 2 3</DataArray></PointData>
<Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">0 0 0 1 0 0 0 1 0</DataArray></Points>
<Cells>
<DataArray type="Int32" Name="connectivity" format="ascii">0 1 2</DataArray>
<DataArray type="Int32" Name="offsets" format="ascii">3</DataArray>
<DataArray type="UInt8" Name="types" format="ascii">5</DataArray>
</Cells></Piece></UnstructuredGrid></VTKFile>
"#;
    let p = write(dir.path(), "tri.vtu", f.as_bytes());
    let (ds, rep) = read_with_report(&p, &ReadOptions::default()).unwrap();
    assert!(ds.cells.is_none() && ds.grid.is_none());
    assert_eq!(ds.values, vec![1.0, 2.0, 3.0]);
    assert!(rep.warnings.iter().any(|w| w.contains("point cloud")));
    // The same content under a .vti name is read for what it is, with a warning.
    let q = write(dir.path(), "tri.vti", f.as_bytes());
    let (_, rep) = read_with_report(&q, &ReadOptions::default()).unwrap();
    assert!(rep.warnings.iter().any(|w| w.contains("UnstructuredGrid")));
}

#[test]
fn cell_data_only_files_are_averaged_to_the_points() {
    let dir = tempfile::tempdir().unwrap();
    let f = r#"<?xml version="1.0"?>
<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian">
<ImageData WholeExtent="0 1 0 1 0 1" Origin="0 0 0" Spacing="1 1 1">
<Piece Extent="0 1 0 1 0 1"><CellData><DataArray type="Float32" Name="rho" format="ascii">5</DataArray></CellData></Piece>
</ImageData></VTKFile>
"#;
    let p = write(dir.path(), "cells.vti", f.as_bytes());
    let (ds, rep) = read_with_report(&p, &ReadOptions::default()).unwrap();
    assert_eq!(ds.field, "rho");
    assert_eq!(ds.values, vec![5.0; 8]);
    assert!(
        rep.warnings
            .iter()
            .any(|w| w.contains("\"rho\" is cell data")),
        "{rep:?}"
    );
    // A mesh point no cell uses has no value: NaN, which `prepare` refuses by name.
    let f = r#"<?xml version="1.0"?>
<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian">
<UnstructuredGrid><Piece NumberOfPoints="5" NumberOfCells="1">
<CellData><DataArray type="Float32" Name="p" format="ascii">2</DataArray></CellData>
<Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">0 0 0 1 0 0 0 1 0 0 0 1 5 5 5</DataArray></Points>
<Cells>
<DataArray type="Int32" Name="connectivity" format="ascii">0 1 2 3</DataArray>
<DataArray type="Int32" Name="offsets" format="ascii">4</DataArray>
<DataArray type="UInt8" Name="types" format="ascii">10</DataArray>
</Cells></Piece></UnstructuredGrid></VTKFile>
"#;
    let p = write(dir.path(), "orphan.vtu", f.as_bytes());
    let (ds, rep) = read_with_report(&p, &ReadOptions::default()).unwrap();
    assert_eq!(&ds.values[..4], &[2.0; 4]);
    assert!(ds.values[4].is_nan());
    assert!(
        rep.warnings
            .iter()
            .any(|w| w.contains("1 point(s) belong to no cell")),
        "{rep:?}"
    );
}

#[test]
fn legacy_vtk_grid_and_mesh_load() {
    let dir = tempfile::tempdir().unwrap();
    let vals: Vec<String> = (0..12).map(|i| i.to_string()).collect();
    let grid = format!(
        "# vtk DataFile Version 3.0\ngrid\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 3 2 2\n\
         ORIGIN 1 2 3\nSPACING 0.5 0.5 2\nPOINT_DATA 12\nSCALARS s float 1\nLOOKUP_TABLE default\n{}\n",
        vals.join(" ")
    );
    let p = write(dir.path(), "grid.vtk", grid.as_bytes());
    let ds = read(&p, &ReadOptions::default()).unwrap();
    let g = ds.grid.unwrap();
    assert_eq!(
        (g.dims, g.origin, g.spacing),
        ([3, 2, 2], [1.0, 2.0, 3.0], [0.5, 0.5, 2.0])
    );
    assert_eq!(ds.values[11], 11.0);
    assert_eq!(ds.points[1], [1.5, 2.0, 3.0]);

    let mesh = "# vtk DataFile Version 3.0\nhex\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 8 float\n\
                0 0 0 1 0 0 1 1 0 0 1 0 0 0 1 1 0 1 1 1 1 0 1 1\nCELLS 1 9\n8 0 1 2 3 4 5 6 7\n\
                CELL_TYPES 1\n12\nPOINT_DATA 8\nSCALARS t double 1\nLOOKUP_TABLE default\n\
                0 1 2 3 4 5 6 7\n";
    let p = write(dir.path(), "hex.vtk", mesh.as_bytes());
    let ds = read(&p, &ReadOptions::default()).unwrap();
    let c = ds.cells.unwrap();
    assert_eq!(c.kinds().collect::<Vec<_>>(), vec![CellKind::Hexahedron]);
    assert_eq!(c.cell(0), &[0, 1, 2, 3, 4, 5, 6, 7]);
    assert_eq!(ds.values[6], 6.0);
    assert_eq!(ds.field, "t");

    // Legacy CELL_DATA, two hexahedra sharing a face: the shared points take the mean.
    let mesh = "# vtk DataFile Version 3.0\nhexes\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 12 float\n\
                0 0 0 1 0 0 1 1 0 0 1 0 0 0 1 1 0 1 1 1 1 0 1 1 2 0 0 2 1 0 2 0 1 2 1 1\n\
                CELLS 2 18\n8 0 1 2 3 4 5 6 7\n8 1 8 9 2 5 10 11 6\nCELL_TYPES 2\n12\n12\n\
                CELL_DATA 2\nSCALARS rho float 1\nLOOKUP_TABLE default\n1 3\n";
    let p = write(dir.path(), "hexes.vtk", mesh.as_bytes());
    let (ds, rep) = read_with_report(&p, &ReadOptions::default()).unwrap();
    assert_eq!(ds.field, "rho");
    assert_eq!(ds.values[0], 1.0);
    assert_eq!(ds.values[1], 2.0);
    assert_eq!(ds.values[8], 3.0);
    assert!(
        rep.warnings.iter().any(|w| w.contains("is cell data")),
        "{rep:?}"
    );
}

// ------------------------------------------------------------------------------ npy

/// An `.npy` file (format 1.0) written from its definition.
fn npy(descr: &str, fortran: bool, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let shape = match shape {
        [n] => format!("({n},)"),
        s => format!(
            "({})",
            s.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let fo = if fortran { "True" } else { "False" };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': {fo}, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

#[test]
fn npy_3d_arrays_map_the_fastest_axis_to_x() {
    let dir = tempfile::tempdir().unwrap();
    // C order, shape (2, 3, 4) = (nz, ny, nx): a[k, j, i] = 100 k + 10 j + i, stored i fastest.
    let mut c = Vec::new();
    for k in 0..2 {
        for j in 0..3 {
            for i in 0..4 {
                c.push((100 * k + 10 * j + i) as f32);
            }
        }
    }
    let bytes: Vec<u8> = c.iter().flat_map(|v| v.to_le_bytes()).collect();
    let p = write(dir.path(), "c.npy", &npy("<f4", false, &[2, 3, 4], &bytes));
    let ds = read(&p, &ReadOptions::default()).unwrap();
    assert_eq!(ds.grid.unwrap().dims, [4, 3, 2]);
    assert_eq!(ds.field, "c");
    for (n, (&pt, &v)) in ds.points.iter().zip(&ds.values).enumerate() {
        let [i, j, k] = pt;
        assert_eq!(v, 100.0 * k + 10.0 * j + i, "sample {n}");
    }
    // Fortran order, shape (4, 3, 2) = (nx, ny, nz): the first axis is fastest, so x is axis 0.
    let u: Vec<u8> = c.iter().map(|&v| v as u8).collect();
    let p = write(dir.path(), "f.npy", &npy("|u1", true, &[4, 3, 2], &u));
    let ds = read(&p, &field("density")).unwrap();
    assert_eq!(ds.grid.unwrap().dims, [4, 3, 2]);
    assert_eq!(ds.field, "density");
    for (&[i, j, k], &v) in ds.points.iter().zip(&ds.values) {
        assert_eq!(v, 100.0 * k + 10.0 * j + i);
    }
    // ... and says so, since NumPy's own asfortranarray of a C-order array reads transposed.
    let (_, report) = super::read_with_report(&p, &field("density")).unwrap();
    assert!(
        report
            .messages()
            .iter()
            .any(|m| m.contains("a Fortran-order array of shape (4, 3, 2): its first axis is x")),
        "{:?}",
        report.messages()
    );
    // Raw dimensions given for a file with a header are ignored, with a note.
    let mut with_dims = field("density");
    with_dims.raw = Some(([2, 3, 4], "f32".parse().unwrap()));
    let (ds, report) = super::read_with_report(&p, &with_dims).unwrap();
    assert_eq!(ds.grid.unwrap().dims, [4, 3, 2]);
    assert!(
        report
            .messages()
            .iter()
            .any(|m| m.contains("--dims and --dtype are for headerless")),
        "{:?}",
        report.messages()
    );
}

#[test]
fn npy_sample_types_convert() {
    let dir = tempfile::tempdir().unwrap();
    let vals = [-3i32, 0, 7, 1000, -2, 5, 9, 11];
    let cases: Vec<(&str, Vec<u8>, Vec<f32>)> = vec![
        (
            "<f8",
            vals.iter()
                .flat_map(|&v| (f64::from(v) * 0.5).to_le_bytes())
                .collect(),
            vals.iter().map(|&v| v as f32 * 0.5).collect(),
        ),
        (
            ">f8",
            vals.iter()
                .flat_map(|&v| f64::from(v).to_be_bytes())
                .collect(),
            vals.iter().map(|&v| v as f32).collect(),
        ),
        (
            "<i2",
            vals.iter()
                .flat_map(|&v| (v as i16).to_le_bytes())
                .collect(),
            vals.iter().map(|&v| v as f32).collect(),
        ),
        (
            "<u2",
            vals.iter()
                .flat_map(|&v| (v.unsigned_abs() as u16).to_le_bytes())
                .collect(),
            vals.iter().map(|&v| v.unsigned_abs() as f32).collect(),
        ),
        (
            "<i4",
            vals.iter().flat_map(|&v| v.to_le_bytes()).collect(),
            vals.iter().map(|&v| v as f32).collect(),
        ),
        (
            "|u1",
            vals.iter().map(|&v| v.unsigned_abs() as u8).collect(),
            vals.iter()
                .map(|&v| f32::from(v.unsigned_abs() as u8))
                .collect(),
        ),
    ];
    for (descr, bytes, want) in cases {
        let p = write(dir.path(), "t.npy", &npy(descr, false, &[2, 2, 2], &bytes));
        assert_eq!(
            read(&p, &ReadOptions::default()).unwrap().values,
            want,
            "{descr}"
        );
    }
    let p = write(dir.path(), "b.npy", &npy("|b1", false, &[2, 2, 2], &[1; 8]));
    assert!(
        read(&p, &ReadOptions::default())
            .unwrap_err()
            .to_string()
            .contains("not supported")
    );
}

#[test]
fn npy_n_by_4_tables_are_point_clouds() {
    let dir = tempfile::tempdir().unwrap();
    let rows = [
        [0.0, 1.0, 2.0, 10.0],
        [3.0, 4.0, 5.0, 20.0],
        [6.0, 7.0, 8.0, 30.0],
    ];
    let c: Vec<u8> = rows
        .iter()
        .flatten()
        .flat_map(|v: &f64| v.to_le_bytes())
        .collect();
    let mut f = Vec::new();
    for col in 0..4 {
        for r in &rows {
            f.extend_from_slice(&(r[col] as f32).to_le_bytes());
        }
    }
    for (name, bytes) in [
        ("c.npy", npy("<f8", false, &[3, 4], &c)),
        ("f.npy", npy("<f4", true, &[3, 4], &f)),
    ] {
        let p = write(dir.path(), name, &bytes);
        let ds = read(&p, &ReadOptions::default()).unwrap();
        assert!(ds.grid.is_none() && ds.cells.is_none(), "{name}");
        assert_eq!(
            ds.points,
            vec![[0.0, 1.0, 2.0], [3.0, 4.0, 5.0], [6.0, 7.0, 8.0]],
            "{name}"
        );
        assert_eq!(ds.values, vec![10.0, 20.0, 30.0], "{name}");
    }
    let p = write(dir.path(), "bad.npy", &npy("<f4", false, &[2, 3], &[0; 24]));
    let e = read(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("N×4") && e.contains("[2, 3]"), "{e}");
    let p = write(dir.path(), "junk.npy", b"not numpy at all");
    assert!(matches!(
        read(&p, &ReadOptions::default()),
        Err(Error::Parse { .. })
    ));
}

// ------------------------------------------------------------------------------ raw

#[test]
fn raw_volumes_read_x_fastest_in_every_type() {
    let dir = tempfile::tempdir().unwrap();
    let dims = [3, 2, 2];
    let vals: Vec<i32> = (0..12).map(|i| i * 7 - 20).collect();
    let cases: Vec<(RawType, Vec<u8>)> = vec![
        (
            RawType::F32,
            vals.iter()
                .flat_map(|&v| (v as f32).to_le_bytes())
                .collect(),
        ),
        (
            RawType::F64,
            vals.iter()
                .flat_map(|&v| f64::from(v).to_le_bytes())
                .collect(),
        ),
        (
            RawType::I16,
            vals.iter()
                .flat_map(|&v| (v as i16).to_le_bytes())
                .collect(),
        ),
        (
            RawType::I32,
            vals.iter().flat_map(|&v| v.to_le_bytes()).collect(),
        ),
        (
            RawType::U16,
            vals.iter()
                .flat_map(|&v| ((v + 20) as u16).to_le_bytes())
                .collect(),
        ),
        (RawType::U8, vals.iter().map(|&v| (v + 20) as u8).collect()),
    ];
    for (t, bytes) in cases {
        assert_eq!(bytes.len(), 12 * t.size());
        let p = write(dir.path(), "v.raw", &bytes);
        let opts = ReadOptions {
            field: None,
            raw: Some((dims, t)),
        };
        let ds = read(&p, &opts).unwrap();
        let shift = if matches!(t, RawType::U8 | RawType::U16) {
            20.0
        } else {
            0.0
        };
        for (n, &v) in ds.values.iter().enumerate() {
            assert_eq!(v, vals[n] as f32 + shift, "{t} sample {n}");
        }
        assert_eq!(ds.points[4], [1.0, 1.0, 0.0]);
        assert_eq!(ds.grid.unwrap().dims, dims);
        assert_eq!(ds.field, "v");
        assert_eq!(t.name().parse::<RawType>().unwrap(), t);
    }
    assert_eq!("Float32".parse::<RawType>().unwrap(), RawType::F32);
    assert!(
        "f16"
            .parse::<RawType>()
            .unwrap_err()
            .to_string()
            .contains("f32")
    );
}

#[test]
fn raw_size_mismatch_says_expected_and_found_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "v.bin", &[0u8; 95]);
    let e = read_raw(&p, [4, 3, 2], RawType::F32, "v")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("expected 96 bytes") && e.contains("found 95"),
        "{e}"
    );
    let e = read(&p, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("--dims"), "{e}");
    let e = read_raw(&p, [0, 3, 2], RawType::U8, "v")
        .unwrap_err()
        .to_string();
    assert!(e.contains("dimensions"), "{e}");
    let e = read_raw(&p, [usize::MAX, 2, 1], RawType::U8, "v")
        .unwrap_err()
        .to_string();
    assert!(e.contains("dimensions"), "{e}");
}

// ------------------------------------------------------------------------------ obj

#[test]
fn obj_faces_are_triangulated_and_merged() {
    let dir = tempfile::tempdir().unwrap();
    let f = "mtllib missing.mtl\no a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n\
             o b\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 5/1 6/1 7/1\nl 5 6\n";
    let p = write(dir.path(), "m.obj", f.as_bytes());
    let m = read_obj(&p).unwrap();
    assert_eq!(m.vertices.len(), 7);
    assert_eq!(m.triangles.len(), 3);
    assert!(m.triangles.iter().flatten().all(|&i| i < 7));
    // The second object's triangle uses its own vertices (z = 1), after the first object's.
    assert!(
        m.triangles[2]
            .iter()
            .all(|&i| m.vertices[i as usize][2] == 1.0)
    );
}

#[test]
fn obj_without_faces_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "pts.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n");
    match read_obj(&p) {
        Err(Error::BadInput(m)) => assert!(m.ends_with(": no faces"), "{m}"),
        other => panic!("expected BadInput, got {other:?}"),
    }
    let p = write(dir.path(), "bad.obj", b"v 0 0 0\nf 1 2 3\n");
    assert!(read_obj(&p).is_err());
    assert!(matches!(
        read_obj(&dir.path().join("none.obj")),
        Err(Error::Io { .. })
    ));
}

// ------------------------------------------------------------------------------ why the fixups

/// The point arrays vtkio itself returns for a fixture, with no fixups.
fn vtkio_alone(bytes: &[u8]) -> Option<Vec<String>> {
    let vtk = vtkio::Vtk::parse_xml(bytes).ok()?;
    let vtkio::model::DataSet::ImageData { pieces, .. } = vtk.data else {
        return None;
    };
    let piece = pieces
        .into_iter()
        .next()?
        .into_loaded_piece_data(None)
        .ok()?;
    Some(
        piece
            .data
            .point
            .iter()
            .map(|a| a.name().to_owned())
            .collect(),
    )
}

#[test]
fn vtkio_alone_misreads_what_the_fixups_repair() {
    // If a vtkio upgrade makes these pass, the fixups can go.
    let ok = vtkio_alone(&image_fixture(Enc::Binary, false, Comp::Partial));
    assert_eq!(ok, Some(vec!["a".to_string(), "b".to_string()]));
    let full = vtkio_alone(&image_fixture(Enc::Binary, false, Comp::Full));
    assert_ne!(full, ok, "vtkio now reads full last blocks");
    let raw = vtkio_alone(&image_fixture(Enc::AppendedRaw, false, Comp::None));
    assert_ne!(raw, ok, "vtkio now reads raw appended data");
}

// ------------------------------------------------------------------------------ fuzz seeds

/// Writes the seed corpora of the fuzz targets (`fuzz/seeds/<target>/`): the fixtures above in
/// every encoding, and small slices of the real datasets. Run by hand when the fixtures change:
/// `cargo test -p nif-train --lib write_fuzz_seeds -- --ignored`.
#[test]
#[ignore = "writes fuzz/seeds; run by hand"]
fn write_fuzz_seeds() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds");
    let put = |target: &str, name: &str, bytes: &[u8]| {
        let dir = root.join(target);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(name), bytes).unwrap();
    };
    let encodings = [
        Enc::Ascii,
        Enc::Binary,
        Enc::AppendedBase64,
        Enc::AppendedRaw,
    ];
    for enc in encodings {
        for h64 in [false, true] {
            for comp in [Comp::None, Comp::Partial, Comp::Full] {
                if enc == Enc::Ascii && comp != Comp::None {
                    continue;
                }
                let tag = format!("{enc:?}-{}-{comp:?}", if h64 { "u64" } else { "u32" });
                put(
                    "vti",
                    &format!("fixture-{tag}.vti"),
                    &image_fixture(enc, h64, comp),
                );
            }
        }
        for comp in [Comp::None, Comp::Partial] {
            if enc == Enc::Ascii && comp != Comp::None {
                continue;
            }
            let f = mesh_fixture(enc, comp, &[(12, 8)]);
            put("vtu", &format!("fixture-{enc:?}-{comp:?}.vtu"), &f);
        }
    }

    // Slices of the real data: an 8³ block of each grid, the first 40 cells of the mesh.
    let block = |ds: &Dataset, n: usize, at: usize| -> Vec<f32> {
        let d = ds.grid.unwrap().dims;
        let mut v = Vec::new();
        for k in at..at + 8 {
            for j in at..at + 8 {
                for i in at..at + 8 {
                    v.push(ds.values[i + d[0] * (j + d[1] * k)]);
                }
            }
        }
        assert_eq!(v.len(), n * n * n);
        v
    };
    let image = |enc: Enc, comp: Comp, arr: &Arr| {
        let mut w = Writer::new(enc, false, comp);
        let a = w.array(arr);
        let inner = format!(
            r#"<ImageData WholeExtent="0 7 0 7 0 7" Origin="28 28 28" Spacing="1 1 1">
<Piece Extent="0 7 0 7 0 7">
<PointData Scalars="{}">
{a}</PointData>
</Piece>
</ImageData>
"#,
            arr.name
        );
        w.file("ImageData", &inner)
    };
    let hydrogen = read(&data("hydrogen.vti"), &ReadOptions::default()).unwrap();
    let h = block(&hydrogen, 8, 28);
    put(
        "vti",
        "hydrogen-8cubed-raw-zlib.vti",
        &image(
            Enc::AppendedRaw,
            Comp::Partial,
            &f32_arr("probability_density", &h, 1),
        ),
    );
    let neghip = read(&data("neghip.vti"), &ReadOptions::default()).unwrap();
    let g: Vec<u8> = block(&neghip, 8, 29).iter().map(|&v| v as u8).collect();
    put(
        "vti",
        "neghip-8cubed-binary-zlib.vti",
        &image(Enc::Binary, Comp::Full, &u8_arr("SLCImage", &g)),
    );

    let disk = read(&data("disk_out_ref.vtu"), &ReadOptions::default()).unwrap();
    let cells = disk.cells.as_ref().unwrap();
    let mut used: Vec<u32> = (0..40).flat_map(|c| cells.cell(c).to_vec()).collect();
    used.sort_unstable();
    used.dedup();
    let new_id = |v: u32| used.binary_search(&v).unwrap() as i64;
    let pts: Vec<f32> = used.iter().flat_map(|&v| disk.points[v as usize]).collect();
    let temp: Vec<f32> = used.iter().map(|&v| disk.values[v as usize]).collect();
    let conn: Vec<i64> = (0..40)
        .flat_map(|c| cells.cell(c).iter().map(|&v| new_id(v)).collect::<Vec<_>>())
        .collect();
    let offsets: Vec<i64> = (1..=40).map(|c| 8 * c).collect();
    let mut w = Writer::new(Enc::AppendedRaw, false, Comp::Partial);
    let (t, p) = (
        w.array(&f32_arr("Temp", &temp, 1)),
        w.array(&f32_arr("Points", &pts, 3)),
    );
    let (c, o, ty) = (
        w.array(&i64_arr("connectivity", &conn)),
        w.array(&i64_arr("offsets", &offsets)),
        w.array(&u8_arr("types", &[12; 40])),
    );
    let inner = format!(
        r#"<UnstructuredGrid>
<Piece NumberOfPoints="{}" NumberOfCells="40">
<PointData>
{t}</PointData>
<Points>
{p}</Points>
<Cells>
{c}{o}{ty}</Cells>
</Piece>
</UnstructuredGrid>
"#,
        used.len()
    );
    put(
        "vtu",
        "disk_out_ref-40-hexahedra-raw-zlib.vtu",
        &w.file("UnstructuredGrid", &inner),
    );

    // Legacy VTK: ASCII grid and mesh, and a big-endian binary grid of the hydrogen block.
    let legacy_grid = format!(
        "# vtk DataFile Version 3.0\nhydrogen block\nASCII\nDATASET STRUCTURED_POINTS\n\
         DIMENSIONS 8 8 8\nORIGIN 28 28 28\nSPACING 1 1 1\nPOINT_DATA 512\n\
         SCALARS probability_density float 1\nLOOKUP_TABLE default\n{}\n",
        h.iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(" ")
    );
    put(
        "vtk_legacy",
        "hydrogen-8cubed-ascii.vtk",
        legacy_grid.as_bytes(),
    );
    let mut bin =
        b"# vtk DataFile Version 3.0\nhydrogen block\nBINARY\nDATASET STRUCTURED_POINTS\n\
        DIMENSIONS 8 8 8\nORIGIN 28 28 28\nSPACING 1 1 1\nPOINT_DATA 512\n\
        SCALARS probability_density float 1\nLOOKUP_TABLE default\n"
            .to_vec();
    bin.extend(h.iter().flat_map(|v| v.to_be_bytes()));
    bin.push(b'\n');
    put("vtk_legacy", "hydrogen-8cubed-binary.vtk", &bin);
    let mesh = "# vtk DataFile Version 3.0\nhex\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 8 float\n\
                0 0 0 1 0 0 1 1 0 0 1 0 0 0 1 1 0 1 1 1 1 0 1 1\nCELLS 2 14\n8 0 1 2 3 4 5 6 7\n\
                4 0 1 3 4\nCELL_TYPES 2\n12\n10\nPOINT_DATA 8\nSCALARS t double 1\n\
                LOOKUP_TABLE default\n0 1 2 3 4 5 6 7\nVECTORS v float\n\
                0 0 0 1 0 0 0 1 0 0 0 1 1 1 0 1 0 1 0 1 1 1 1 1\n";
    put("vtk_legacy", "hex-tet-ascii.vtk", mesh.as_bytes());

    // NumPy: the hydrogen block in both orders and two types, and a small point table.
    let le = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    put(
        "npy",
        "hydrogen-8cubed-f4.npy",
        &npy("<f4", false, &[8, 8, 8], &le(&h)),
    );
    let h64: Vec<u8> = h.iter().flat_map(|&x| f64::from(x).to_le_bytes()).collect();
    put(
        "npy",
        "hydrogen-8cubed-f8-fortran.npy",
        &npy("<f8", true, &[8, 8, 8], &h64),
    );
    put(
        "npy",
        "neghip-8cubed-u1.npy",
        &npy("|u1", false, &[8, 8, 8], &g),
    );
    let table: Vec<f32> = (0..64)
        .flat_map(|i| {
            let p = disk.points[i];
            [p[0], p[1], p[2], disk.values[i]]
        })
        .collect();
    put(
        "npy",
        "disk_out_ref-64-points.npy",
        &npy("<f4", false, &[64, 4], &le(&table)),
    );
    let be: Vec<u8> = (0..24i16).flat_map(|x| x.to_be_bytes()).collect();
    put(
        "npy",
        "small-i2-big-endian.npy",
        &npy(">i2", false, &[2, 3, 4], &be),
    );

    // OBJ: the first 60 triangles of each real surface, and a hand-made file of polygons.
    for name in ["bunny", "cow"] {
        let m = read_obj(&data(&format!("{name}.obj"))).unwrap();
        let tris = &m.triangles[..60];
        let mut used: Vec<u32> = tris.iter().flatten().copied().collect();
        used.sort_unstable();
        used.dedup();
        let mut s = format!("# first 60 triangles of {name}.obj\n");
        for &v in &used {
            let p = m.vertices[v as usize];
            s.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
        }
        for t in tris {
            let id = |v: u32| used.binary_search(&v).unwrap() + 1;
            s.push_str(&format!("f {} {} {}\n", id(t[0]), id(t[1]), id(t[2])));
        }
        put("obj", &format!("{name}-60-triangles.obj"), s.as_bytes());
    }
    put(
        "obj",
        "polygons-groups-normals.obj",
        b"mtllib x.mtl\no cube\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\n\
          v 0 1 1\nvt 0 0\nvn 0 0 1\ng bottom\nusemtl m\nf 1/1/1 4/1/1 3/1/1 2/1/1\ng top\n\
          f 5//1 6//1 7//1 8//1\nf -8 -7 -3 -4\nl 1 2\np 3\n",
    );

    // Raw: four bytes of type and dims (see nif_tests::fuzz::raw), then the samples.
    let mut raw = vec![0u8, 7, 7, 7];
    raw.extend(le(&h));
    put("raw", "hydrogen-8cubed-f32.raw", &raw);
    let mut raw = vec![2u8, 7, 7, 7];
    raw.extend(&g);
    put("raw", "neghip-8cubed-u8.raw", &raw);
    let mut raw = vec![3u8, 2, 1, 0];
    raw.extend((0..6u16).flat_map(|x| (x * 1000).to_le_bytes()));
    put("raw", "small-u16.raw", &raw);
}

// -------------------------------------------------------------- structured and rectilinear

/// A 3×2×2 StructuredGrid (`.vts`, its points sheared in x by z) and the same lattice as a
/// RectilinearGrid (`.vtr`, uneven x spacing) and as legacy STRUCTURED_GRID: each is the
/// unstructured mesh of its two hexahedra, point data as stored, cell data averaged.
#[test]
fn structured_and_rectilinear_grids_are_read_as_hexahedral_meshes() {
    let dir = tempfile::tempdir().unwrap();
    let lattice = |f: &dyn Fn(usize, usize, usize) -> [f32; 3]| {
        let mut out = Vec::new();
        for k in 0..2 {
            for j in 0..2 {
                for i in 0..3 {
                    out.push(f(i, j, k));
                }
            }
        }
        out
    };
    let sheared = lattice(&|i, j, k| [i as f32 + 0.5 * k as f32, j as f32, k as f32]);
    let flat = |p: &[[f32; 3]]| {
        p.iter()
            .flat_map(|q| q.iter().map(|v| v.to_string()))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let s: Vec<String> = (0..12).map(|i| (10 * i).to_string()).collect();
    let s = s.join(" ");
    let vts = format!(
        r#"<?xml version="1.0"?>
<VTKFile type="StructuredGrid" version="1.0" byte_order="LittleEndian">
<StructuredGrid WholeExtent="0 2 0 1 0 1"><Piece Extent="0 2 0 1 0 1">
<PointData><DataArray type="Float32" Name="s" format="ascii">{s}</DataArray></PointData>
<CellData><DataArray type="Float32" Name="c" format="ascii">1 3</DataArray></CellData>
<Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">{}</DataArray></Points>
</Piece></StructuredGrid></VTKFile>
"#,
        flat(&sheared)
    );
    let vtr = format!(
        r#"<?xml version="1.0"?>
<VTKFile type="RectilinearGrid" version="1.0" byte_order="LittleEndian">
<RectilinearGrid WholeExtent="0 2 0 1 0 1"><Piece Extent="0 2 0 1 0 1">
<PointData><DataArray type="Float32" Name="s" format="ascii">{s}</DataArray></PointData>
<CellData><DataArray type="Float32" Name="c" format="ascii">1 3</DataArray></CellData>
<Coordinates>
<DataArray type="Float32" format="ascii">0 1 3</DataArray>
<DataArray type="Float32" format="ascii">0 1</DataArray>
<DataArray type="Float32" format="ascii">0 2</DataArray>
</Coordinates>
</Piece></RectilinearGrid></VTKFile>
"#
    );
    let legacy = format!(
        "# vtk DataFile Version 3.0\nsg\nASCII\nDATASET STRUCTURED_GRID\nDIMENSIONS 3 2 2\n\
         POINTS 12 float\n{}\nPOINT_DATA 12\nSCALARS s float 1\nLOOKUP_TABLE default\n{s}\n\
         CELL_DATA 2\nSCALARS c float 1\nLOOKUP_TABLE default\n1 3\n",
        flat(&sheared)
    );
    let uneven = lattice(&|i, j, k| [[0.0, 1.0, 3.0][i], j as f32, 2.0 * k as f32]);
    for (name, text, points) in [
        ("g.vts", vts, &sheared),
        ("g.vtr", vtr, &uneven),
        ("g.vtk", legacy, &sheared),
    ] {
        let p = write(dir.path(), name, text.as_bytes());
        let (ds, rep) =
            read_with_report(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(ds.grid.is_none(), "{name}");
        assert_eq!(&ds.points, points, "{name}");
        assert_eq!(ds.values[5], 50.0, "{name}");
        assert_eq!(ds.field, "s", "{name}");
        assert!(
            !rep.warnings.iter().any(|w| w.contains("extension")),
            "{name}: {rep:?}"
        );
        let c = ds.cells.as_ref().unwrap();
        assert_eq!(
            c.kinds().collect::<Vec<_>>(),
            vec![CellKind::Hexahedron; 2],
            "{name}"
        );
        assert_eq!(c.len(), 2, "{name}");
        assert_eq!(c.cell(0), &[0, 1, 4, 3, 6, 7, 10, 9], "{name}");
        assert_eq!(c.cell(1), &[1, 2, 5, 4, 7, 8, 11, 10], "{name}");
        // Cell data: the middle column of points shares both cells.
        let cd = read(&p, &field("c")).unwrap();
        assert_eq!(&cd.values[..3], &[1.0, 2.0, 3.0], "{name}");
        // Damaged: a cell value or a point too few is an error, never a panic or a guess.
        let short_cells = text.replace(">1 3<", ">1<").replace("\n1 3\n", "\n1\n");
        let q = write(dir.path(), name, short_cells.as_bytes());
        assert!(read(&q, &field("c")).is_err(), "{name}");
        let short_points =
            text.replacen(">0 1 3<", ">0 1<", 1)
                .replacen(&flat(points), &flat(&points[1..]), 1);
        let q = write(dir.path(), name, short_points.as_bytes());
        assert!(read(&q, &ReadOptions::default()).is_err(), "{name}");
    }
}

/// An O-grid (an annulus whose last layer of angles repeats its first, exactly, as solvers
/// write a periodic seam): the repeated points are welded where the boundary is extracted, so
/// it is the annulus's four walls and no wall runs through the seam.
#[test]
fn an_o_grid_seam_is_welded() {
    let dir = tempfile::tempdir().unwrap();
    let (nr, nt, nz) = (2, 9, 2);
    let mut pts = Vec::new();
    for k in 0..nz {
        for j in 0..nt {
            // The last angle is the first again, bit for bit.
            let t = (j % (nt - 1)) as f32 * std::f32::consts::TAU / (nt - 1) as f32;
            for i in 0..nr {
                let r = 0.5 + 0.5 * i as f32;
                pts.push(format!("{} {} {}", r * t.cos(), r * t.sin(), k as f32));
            }
        }
    }
    let n = nr * nt * nz;
    let s: Vec<String> = (0..n).map(|i| i.to_string()).collect();
    let vts = format!(
        r#"<?xml version="1.0"?>
<VTKFile type="StructuredGrid" version="1.0" byte_order="LittleEndian">
<StructuredGrid WholeExtent="0 {} 0 {} 0 {}"><Piece Extent="0 {} 0 {} 0 {}">
<PointData><DataArray type="Float32" Name="s" format="ascii">{}</DataArray></PointData>
<Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">{}</DataArray></Points>
</Piece></StructuredGrid></VTKFile>
"#,
        nr - 1,
        nt - 1,
        nz - 1,
        nr - 1,
        nt - 1,
        nz - 1,
        s.join(" "),
        pts.join(" ")
    );
    let p = write(dir.path(), "ogrid.vts", vts.as_bytes());
    let ds = read(&p, &ReadOptions::default()).unwrap();
    assert_eq!(ds.points.len(), n);
    let cells = ds.cells.as_ref().unwrap();
    assert_eq!(cells.len(), 8);
    let (surface, welded) = crate::boundary::extract_boundary_welded(&ds.points, cells).unwrap();
    assert_eq!(welded, 4);
    // Inner, outer, bottom and top walls: 8 quads each, 2 triangles a quad; a seam would add 4.
    assert_eq!(surface.triangles.len(), 64);
    assert!(crate::boundary::surface_report(&surface).closed);
}
