//! Trains one domain network on the SDF samples of a real boundary under one choice of sampling,
//! loss and shape, and prints one JSON line with its accuracy where it matters: the sign within
//! 0.01 r of the boundary (the held-out set `nif compress` scores), the sign at uniform points of
//! the bounding ball, and the volume IoU there. Used for issue 14 item 4 (BENCHMARKS.md, "A
//! boundary that holds"); `bench/sdf_study.sh` runs the grid of choices.
//!
//! ```text
//! cargo run --release -p nif-train --example sdf_study -- --data ../shared/data/bunny.obj
//!     [--ratio 50] [--samples 1000000] [--sigma-near 0.01] [--sigma-far 0.1] [--uniform 0.2]
//!     [--clamp C] [--layers 2] [--batch B] [--steps S] [--lr LR] [--threads 2] [--seed 0]
//! ```
//! `--clamp C` trains on DeepSDF's clamped loss, `(clamp(y, ±C) − clamp(t, ±C))²` (C in units of
//! r; `TrainConfig::sdf_clamp`), its gradient passed straight through the prediction's clamp.

mod common;

use std::path::Path;
use std::time::Instant;

use common::{AnyResult, Flags};
use nif_core::nets::{DEFAULT_DOMAIN_LAYERS, budget_for_ratio};
use nif_core::{DomainNet, DomainNetSpec};
use nif_train::boundary::extract_boundary;
use nif_train::preprocess::{PrepareOptions, prepare};
use nif_train::readers::{ReadOptions, read, read_obj};
use nif_train::sdf_sampling::{SdfSampleOptions, SdfSamples, held_out_near_surface, sample_sdf};
use nif_train::train::{Role, Silent, TrainConfig, sdf_metrics, train_domain};
use nif_train::{Dataset, TriMesh};

/// The boundary surface of `path` and the dataset it bounds (for the normalisation).
fn load(path: &Path) -> AnyResult<(TriMesh, Dataset)> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
    {
        let mesh = read_obj(path)?;
        let ds = Dataset::of_surface(&mesh, path);
        return Ok((mesh, ds));
    }
    let ds = read(path, &ReadOptions::default())?;
    let cells = ds.cells.as_ref().ok_or("the dataset has no cells")?;
    Ok((extract_boundary(&ds.points, cells)?, ds))
}

fn main() -> AnyResult<()> {
    let flags = Flags::from_args();
    let get = |k: &str, d: &str| flags.get(k, d);
    let path = get("data", "../shared/data/bunny.obj");
    let (mesh, ds) = load(Path::new(&path))?;
    let prep = prepare(&ds, &PrepareOptions::default())?;
    let (centre, radius) = (prep.norm.centre, prep.norm.radius);
    let normalised = |s: &SdfSamples| s.normalised(&prep.norm);
    let seed: u64 = get("seed", "0").parse()?;
    let opts = SdfSampleOptions {
        count: get("samples", "1000000").parse()?,
        seed,
        sigma_near: get("sigma-near", "0.01").parse()?,
        sigma_far: get("sigma-far", "0.1").parse()?,
        uniform_fraction: get("uniform", "0.2").parse()?,
        bounding_sphere: Some((centre, radius)),
    };
    let (samples, _) = sample_sdf(&mesh, &opts)?;
    let (pts, sdf) = normalised(&samples);
    // The held-out sets do not depend on the choice under study.
    let (near_p, near_d) = normalised(&held_out_near_surface(&mesh, 20_000, 7)?);
    let uniform = SdfSampleOptions {
        count: 20_000,
        seed: 11,
        uniform_fraction: 1.0,
        bounding_sphere: Some((centre, radius)),
        ..SdfSampleOptions::default()
    };
    let (uni_p, uni_d) = normalised(&sample_sdf(&mesh, &uniform)?.0);

    let clamp: Option<f32> = flags.opt("clamp").map(|c| c.parse()).transpose()?;
    let layers: usize = get("layers", &DEFAULT_DOMAIN_LAYERS.to_string()).parse()?;
    // As `nif compress` sizes it: every input point (a surface's are its vertices).
    let budget = budget_for_ratio(ds.points.len(), 3, get("ratio", "50").parse()?)?;
    let spec = DomainNetSpec::for_budget(budget, layers)?;
    let mut cfg = TrainConfig::preset(flags.preset(), Role::Domain, pts.len(), spec.parameters());
    flags.configure(&mut cfg)?;
    cfg.sdf_clamp = clamp;
    let mut net = DomainNet::init(spec, seed.wrapping_add(1))?;
    let started = Instant::now();
    let r = train_domain(&mut net, &pts, &sdf, &cfg, None, &mut Silent)?;
    let seconds = started.elapsed().as_secs_f64();
    let near = sdf_metrics(&net, &near_p, &near_d)?;
    let uni = sdf_metrics(&net, &uni_p, &uni_d)?;
    let mut pred = vec![0.0; uni_p.len()];
    net.eval_batch(
        &uni_p,
        &mut pred,
        &mut nif_core::nets::NetScratch::new(net.max_features()),
    );
    let (mut both, mut either) = (0usize, 0usize);
    for (&y, &t) in pred.iter().zip(&uni_d) {
        both += usize::from(y < 0.0 && t < 0.0);
        either += usize::from(y < 0.0 || t < 0.0);
    }
    println!(
        "{{\"data\":\"{path}\",\"parameters\":{},\"layers\":{},\"width\":{},\"samples\":{},\
         \"sigma_near\":{},\"sigma_far\":{},\"uniform\":{},\"clamp\":{},\"batch\":{},\"lr\":{},\
         \"steps\":{},\"seconds\":{seconds:.2},\"near_sign_accuracy\":{:.4},\
         \"near_mean_abs_error\":{:.5},\"uniform_sign_accuracy\":{:.4},\"volume_iou\":{:.4}}}",
        spec.parameters(),
        spec.hidden_layers,
        spec.width,
        pts.len(),
        opts.sigma_near,
        opts.sigma_far,
        opts.uniform_fraction,
        clamp.map_or("null".to_string(), |c| c.to_string()),
        cfg.batch,
        cfg.lr,
        r.steps,
        near.sign_accuracy,
        near.mean_abs_error,
        uni.sign_accuracy,
        both as f64 / either.max(1) as f64,
    );
    Ok(())
}
