//! Trains a domain network on signed-distance samples of an analytic shape (a torus fused with a
//! box, minus a sphere: flat faces, edges and a curved cavity) and prints one JSON line: shape,
//! steps, seconds and accuracy on held-out samples. Used for the domain preset in BENCHMARKS.md.
//!
//! ```text
//! cargo run --release -p nif-train --example train_domain_bench -- [--samples 200000]
//!     [--budget 1200] [--layers 2] [--preset default|paper] [--batch B] [--steps S | --epochs E]
//!     [--cosine F | --half-life-steps H] [--lr LR] [--threads 2] [--seed 0]
//! ```
//! Half the samples are uniform in the unit ball, half within ±0.05 of the surface (as an SDF
//! sampler concentrates them), distances already in units of the bounding radius.

mod common;

use common::{AnyResult, Flags};
use nif_core::nets::DEFAULT_DOMAIN_LAYERS;
use nif_core::{AnalyticSdf, DomainNet, DomainNetSpec, Vec3};
use nif_train::train::{Role, Silent, TrainConfig, sdf_metrics, train_domain};

fn shape() -> AnalyticSdf {
    AnalyticSdf::Torus {
        centre: [0.0, 0.0, 0.0],
        major: 0.55,
        minor: 0.18,
    }
    .union(AnalyticSdf::Box {
        centre: [0.0, 0.1, 0.0],
        half_extents: [0.3, 0.3, 0.3],
    })
    .difference(AnalyticSdf::Sphere {
        centre: [0.0, 0.35, 0.0],
        radius: 0.2,
    })
}

/// `n` samples: uniform in the unit ball and near the surface, alternately. A small LCG keeps the
/// example free of extra dependencies and the samples the same on every run.
fn samples(n: usize, seed: u64) -> (Vec<[f32; 3]>, Vec<f32>) {
    let sdf = shape();
    let mut s = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut rnd = move || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    let (mut pts, mut d) = (Vec::with_capacity(n), Vec::with_capacity(n));
    while pts.len() < n {
        let p = Vec3::new(rnd(), rnd(), rnd());
        if p.length() > 1.0 {
            continue;
        }
        let v = sdf.eval(p);
        if pts.len() % 2 == 1 && v.abs() > 0.05 {
            continue;
        }
        pts.push(p.to_array());
        d.push(v);
    }
    (pts, d)
}

fn main() -> AnyResult<()> {
    let flags = Flags::from_args();
    let get = |k: &str, d: &str| flags.get(k, d);
    let n: usize = get("samples", "200000").parse()?;
    let (pts, sdf) = samples(n, 1);
    let (test_pts, test_sdf) = samples(100_000, 2);
    let layers: usize = get("layers", &DEFAULT_DOMAIN_LAYERS.to_string()).parse()?;
    let spec = DomainNetSpec::for_budget(get("budget", "1200").parse()?, layers)?;
    let mut cfg = TrainConfig::preset(flags.preset(), Role::Domain, n, spec.parameters());
    flags.configure(&mut cfg)?;
    let mut net = DomainNet::init(spec, 0)?;
    let r = train_domain(&mut net, &pts, &sdf, &cfg, None, &mut Silent)?;
    let m = sdf_metrics(&net, &test_pts, &test_sdf)?;
    println!(
        "{{\"samples\":{n},\"layers\":{},\"width\":{},\"parameters\":{},\"batch\":{},\"schedule\":\"{:?}\",\
         \"lr\":{},\"steps\":{},\"epochs\":{:.2},\"seconds\":{:.3},\"samples_per_s\":{:.0},\
         \"sign_accuracy\":{:.5},\"mean_abs_error\":{:.5},\"max_abs_error\":{:.4}}}",
        spec.hidden_layers,
        spec.width,
        spec.parameters(),
        cfg.batch,
        cfg.schedule,
        cfg.lr,
        r.steps,
        r.epochs,
        r.seconds,
        r.samples_per_s,
        m.sign_accuracy,
        m.mean_abs_error,
        m.max_abs_error
    );
    Ok(())
}
