//! Times SDF sampling on the Stanford bunny (or any OBJ given as the first argument):
//! 10⁶ samples on the closed surface (pseudo-normal signs), a check of those signs against
//! generalized winding numbers, and 10⁶ samples with one triangle removed (winding-number signs).
//!
//! `cargo run -p nif-train --profile ci --example sdf_bunny [path.obj]`

use std::time::Instant;

use nif_train::TriMesh;
use nif_train::boundary::surface_report;
use nif_train::sdf_sampling::{MeshSdf, SamplingReport, SdfSampleOptions, SdfSamples, sample_sdf};

/// One line on a sampling run: what was sampled, how many samples, how long, what it found.
fn print_run(what: &str, samples: &SdfSamples, report: &SamplingReport) {
    println!(
        "{what}, {} samples: {:.3} s, closed {}, inside {:.3}, warnings {:?}",
        samples.points.len(),
        report.seconds,
        report.closed,
        report.inside_fraction,
        report.warnings
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let default = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/bunny.obj"
    );
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| default.to_string());
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(&path, &opts)?;
    let mut mesh = TriMesh::default();
    for m in &models {
        let base = mesh.vertices.len() as u32;
        mesh.vertices
            .extend(m.mesh.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
        mesh.triangles.extend(
            m.mesh
                .indices
                .chunks_exact(3)
                .map(|t| [0, 1, 2].map(|k| base + t[k])),
        );
    }
    println!("{path}: {:?}", surface_report(&mesh));
    println!("rayon threads: {}", rayon::current_num_threads());

    let (samples, report) = sample_sdf(&mesh, &SdfSampleOptions::default())?;
    print_run("closed surface", &samples, &report);

    // Pseudo-normal signs against generalized winding numbers on the first 10⁵ samples.
    let sdf = MeshSdf::new(&mesh)?;
    let t = Instant::now();
    let n = 100_000.min(samples.points.len());
    let agree = samples.points[..n]
        .iter()
        .zip(&samples.distances)
        .filter(|(p, d)| (sdf.winding_number(**p).abs() > 0.5) == (**d < 0.0))
        .count();
    println!(
        "winding-number signs agree on {agree} of {n} samples ({:.3} s, one thread)",
        t.elapsed().as_secs_f64()
    );

    let mut open = mesh.clone();
    open.triangles.pop();
    let (samples, report) = sample_sdf(&open, &SdfSampleOptions::default())?;
    print_run("one triangle removed", &samples, &report);
    Ok(())
}
