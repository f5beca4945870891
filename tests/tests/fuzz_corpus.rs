//! Replays the fuzz corpora on stable, through the fuzz targets' own bodies
//! (`nif_tests::fuzz`): the hand-made and sliced seeds (`fuzz/seeds/`), the minimised corpus the
//! fuzzer grew from them (`fuzz/corpus/`), and every input that once crashed a target
//! (`fuzz/regressions/`). A few seconds; no nightly and no libFuzzer needed.

use std::path::{Path, PathBuf};
use std::time::Instant;

/// The fuzz targets, as named in `fuzz/Cargo.toml`.
const TARGETS: [&str; 7] = ["nif_file", "vti", "vtu", "vtk_legacy", "npy", "obj", "raw"];

fn fuzz_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

/// The files of `fuzz/<kind>/<target>/`, sorted (none if the folder does not exist).
fn inputs(kind: &str, target: &str) -> Vec<PathBuf> {
    let Ok(dir) = std::fs::read_dir(fuzz_dir().join(kind).join(target)) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = dir
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

/// Runs one input through the body of `target`.
fn run(target: &str, bytes: &[u8]) {
    use nif_tests::fuzz;
    match target {
        "nif_file" => fuzz::nif_file(bytes),
        "vti" => fuzz::dataset("vti", bytes),
        "vtu" => fuzz::dataset("vtu", bytes),
        "vtk_legacy" => fuzz::dataset("vtk", bytes),
        "npy" => fuzz::dataset("npy", bytes),
        "obj" => fuzz::obj(bytes),
        "raw" => fuzz::raw(bytes),
        other => panic!("unknown fuzz target {other}"),
    }
}

fn replay(kind: &str) -> usize {
    let mut count = 0;
    for target in TARGETS {
        for path in inputs(kind, target) {
            let bytes = std::fs::read(&path).expect("read a corpus file");
            let name = path.strip_prefix(fuzz_dir()).unwrap_or(&path).display();
            let started = Instant::now();
            // A panic names the input; `cargo fuzz run <target> <file>` reproduces it.
            let outcome = std::panic::catch_unwind(|| run(target, &bytes));
            assert!(outcome.is_ok(), "fuzz/{name} panics in target {target}");
            let secs = started.elapsed().as_secs_f64();
            assert!(
                secs < 5.0,
                "fuzz/{name} takes {secs:.1} s in target {target}"
            );
            count += 1;
        }
    }
    count
}

#[test]
fn seeds_replay_without_panics() {
    assert!(replay("seeds") >= 40, "the seed corpora are missing");
}

#[test]
fn minimised_corpus_replays_without_panics() {
    replay("corpus");
}

#[test]
fn past_crashes_stay_fixed() {
    replay("regressions");
}

/// The seeds are well-formed files: each must load, or it seeds nothing but error paths.
#[test]
fn every_seed_is_a_file_nif_reads() {
    use nif_core::weights::NifFile;
    use nif_train::readers::{RawType, ReadOptions, read_bytes, read_obj_bytes};
    for target in TARGETS {
        for path in inputs("seeds", target) {
            let bytes = std::fs::read(&path).unwrap();
            let name = Path::new(path.file_name().unwrap());
            let ok = match target {
                "nif_file" => NifFile::from_bytes(&bytes, name)
                    .map(|_| ())
                    .map_err(|e| e.to_string()),
                "obj" => read_obj_bytes(name, &bytes)
                    .map(|_| ())
                    .map_err(|e| e.to_string()),
                "raw" => {
                    let dims = [bytes[1], bytes[2], bytes[3]].map(|d| usize::from(d % 16) + 1);
                    let dtype = RawType::ALL[usize::from(bytes[0]) % RawType::ALL.len()];
                    let opts = ReadOptions {
                        field: None,
                        raw: Some((dims, dtype)),
                    };
                    read_bytes(Path::new("seed.raw"), &bytes[4..], &opts)
                        .map(|_| ())
                        .map_err(|e| e.to_string())
                }
                _ => read_bytes(name, &bytes, &ReadOptions::default())
                    .map(|_| ())
                    .map_err(|e| e.to_string()),
            };
            assert!(ok.is_ok(), "seed {}: {}", path.display(), ok.unwrap_err());
        }
    }
}
