//! The bodies of the fuzz targets in `fuzz/` (cargo-fuzz, nightly), kept here so that the
//! committed corpus replays through exactly the same code on stable (`tests/fuzz_corpus.rs`).
//!
//! Each body feeds untrusted bytes to a public entry point and then checks what came back: a
//! parser may refuse its input with an error, but it may not panic, and what it accepts must be
//! self-consistent (one value per point, cell indices in range, a grid's dims matching its
//! points). Small accepted datasets also go through `prepare` and boundary extraction, which
//! must likewise fail cleanly on the odd data a parser lets through (NaN, coincident points,
//! degenerate or non-manifold cells, a constant field).

use std::path::Path;

use nif_core::weights::NifFile;
use nif_train::Dataset;
use nif_train::boundary::{extract_boundary, surface_report};
use nif_train::preprocess::{PrepareOptions, prepare};
use nif_train::readers::{RawType, ReadOptions, read_bytes, read_obj_bytes};

/// Lets panics that nif catches (vtkio's and npyz's, turned into parse errors) pass under
/// libFuzzer, whose panic hook aborts on every panic, caught or not: a panic that escapes still
/// aborts, through libfuzzer-sys's own `catch_unwind`. Each fuzz target calls this first; the
/// stable replay (`tests/fuzz_corpus.rs`) needs nothing of the kind.
pub fn let_caught_panics_pass() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| std::panic::set_hook(Box::new(|_| {})));
}

/// Datasets up to this many points also go through `prepare` and boundary extraction (larger
/// ones, which a compressed array can declare in a few bytes, would only slow the fuzzer down).
pub const DEEP_CHECK_POINTS: usize = 4096;

/// `fuzz_targets/nif_file.rs`: the weight-file parser.
pub fn nif_file(data: &[u8]) {
    if let Ok(file) = NifFile::from_bytes(data, Path::new("fuzz.nif")) {
        // What loads must be a valid scene, and must survive its own round trip.
        assert!(
            file.scene.validate().is_ok(),
            "a loaded scene must validate"
        );
        let again = file
            .to_bytes()
            .and_then(|b| NifFile::from_bytes(&b, Path::new("fuzz.nif")));
        assert!(again.is_ok(), "a loaded file must write and read back");
    }
}

/// `fuzz_targets/{vti,vtu,vtk_legacy,npy}.rs`: the dataset reader chosen by extension `ext`.
pub fn dataset(ext: &str, data: &[u8]) {
    let name = format!("fuzz.{ext}");
    if let Ok((ds, _)) = read_bytes(Path::new(&name), data, &ReadOptions::default()) {
        check_dataset(&ds);
    }
}

/// `fuzz_targets/raw.rs`: a raw volume. The first four bytes choose the sample type and the
/// dimensions (1..=16 each), the rest is the file.
pub fn raw(data: &[u8]) {
    let [t, x, y, z, rest @ ..] = data else {
        return;
    };
    let dtype = RawType::ALL[usize::from(*t) % RawType::ALL.len()];
    let dims = [x, y, z].map(|&d| usize::from(d % 16) + 1);
    let opts = ReadOptions {
        field: None,
        raw: Some((dims, dtype)),
    };
    if let Ok((ds, _)) = read_bytes(Path::new("fuzz.raw"), rest, &opts) {
        assert_eq!(ds.values.len(), dims.iter().product::<usize>());
        check_dataset(&ds);
    }
}

/// `fuzz_targets/obj.rs`: the OBJ surface reader, then the surface report.
pub fn obj(data: &[u8]) {
    if let Ok(mesh) = read_obj_bytes(Path::new("fuzz.obj"), data) {
        let n = mesh.vertices.len();
        assert!(!mesh.triangles.is_empty(), "an accepted OBJ has faces");
        assert!(mesh.triangles.iter().flatten().all(|&i| (i as usize) < n));
        assert!(mesh.vertices.iter().flatten().all(|c| c.is_finite()));
        let report = surface_report(&mesh);
        assert_eq!(report.triangles, mesh.triangles.len());
    }
}

/// What every accepted dataset must satisfy, then (for small ones) the rest of the pipeline's
/// first stages.
fn check_dataset(ds: &Dataset) {
    let n = ds.points.len();
    assert_eq!(ds.values.len(), n, "one value per point");
    if let Some(g) = &ds.grid {
        let count = g.dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        assert_eq!(count, Some(n), "grid dims {:?} for {n} points", g.dims);
    }
    if let Some(c) = &ds.cells {
        assert_eq!(c.check(), Ok(()), "cell lists");
        for i in 0..c.len() {
            assert_eq!(c.cell(i).len(), c.kind(i).nodes());
        }
        assert!(c.connectivity.iter().all(|&v| (v as usize) < n));
    }
    if n > DEEP_CHECK_POINTS {
        return;
    }
    for drop_nonfinite in [false, true] {
        let Ok(prep) = prepare(ds, &PrepareOptions { drop_nonfinite }) else {
            continue;
        };
        assert_eq!(prep.points.len(), prep.values.len());
        assert!(prep.step_delta.is_finite() && prep.step_delta > 0.0);
        assert!(prep.lipschitz.is_finite() && prep.lipschitz >= 0.0);
        assert!(prep.values.iter().all(|v| (-1.0..=1.0).contains(v)));
        if let Some(cells) = prep.cells.as_ref().filter(|c| !c.is_empty())
            && let Ok(mesh) = extract_boundary(&prep.world_points(), cells)
        {
            let _ = surface_report(&mesh);
        }
    }
}
