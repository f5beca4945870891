//! Tests of the trainer: gradients against f64 central differences, the forward pass against
//! `nif_core`'s inference, fits that must reach a stated loss, determinism, checkpoint resumption,
//! divergence.

use nif_core::weights::Quantisation;
use nif_core::{DomainNet, DomainNetSpec, ValueNet, ValueNetSpec};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::domain::DomainModel;
use super::value::ValueModel;
use super::*;

fn random_points(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            [
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.6..0.6),
            ]
        })
        .collect()
}

/// A reference value network in f64, sample by sample, written from `docs/DESIGN.md` and independent of
/// the chunked code (only the f32 rounding of the Fourier arguments is copied, as inference does).
fn value_ref(spec: &ValueNetSpec, th: &[f64], p: [f32; 3]) -> f64 {
    let l = spec.fourier as usize;
    let mut x: Vec<f64> = Vec::new();
    if l == 0 {
        x.extend(p.iter().map(|&c| f64::from(spec.omega0) * f64::from(c)));
    } else {
        for &c in &p {
            let args: Vec<f64> = (0..l)
                .map(|k| f64::from((1u32 << k) as f32 * std::f32::consts::PI * c))
                .collect();
            x.extend(args.iter().map(|a| f64::from(spec.omega0) * a.sin()));
            x.extend(args.iter().map(|a| f64::from(spec.omega0) * a.cos()));
        }
    }
    let mut at = 0;
    let mut dense = |x: &[f64], outs: usize| -> Vec<f64> {
        let ins = x.len();
        let (w, b) = (
            &th[at..at + outs * ins],
            &th[at + outs * ins..at + outs * ins + outs],
        );
        at += outs * ins + outs;
        (0..outs)
            .map(|o| b[o] + (0..ins).map(|i| w[o * ins + i] * x[i]).sum::<f64>())
            .collect()
    };
    let m = spec.width;
    let mut h: Vec<f64> = dense(&x, m).iter().map(|z| z.sin()).collect();
    for _ in 0..spec.blocks {
        let s: Vec<f64> = dense(&h, m).iter().map(|z| z.sin()).collect();
        let u: Vec<f64> = dense(&s, m).iter().map(|z| z.sin()).collect();
        h = h.iter().zip(&u).map(|(a, b)| 0.5 * (a + b)).collect();
    }
    dense(&h, 1)[0]
}

/// The reference domain network in f64.
fn domain_ref(spec: &DomainNetSpec, th: &[f64], p: [f32; 3]) -> f64 {
    let mut h: Vec<f64> = p.iter().map(|&c| f64::from(c)).collect();
    let mut at = 0;
    for layer in 0..=spec.hidden_layers {
        let outs = if layer == spec.hidden_layers {
            1
        } else {
            spec.width
        };
        let ins = h.len();
        let (w, b) = (
            &th[at..at + outs * ins],
            &th[at + outs * ins..at + outs * ins + outs],
        );
        at += outs * ins + outs;
        h = (0..outs)
            .map(|o| {
                let z = b[o] + (0..ins).map(|i| w[o * ins + i] * h[i]).sum::<f64>();
                if layer == spec.hidden_layers {
                    z
                } else {
                    z.max(0.0)
                }
            })
            .collect();
    }
    h[0]
}

/// Compares the analytic gradient of the mean squared error with f64 central differences of the
/// reference, for every parameter; `names` labels parameter ranges for the failure message.
fn check_gradient<M: ChunkModel>(
    model: &M,
    theta: &[f32],
    reference: impl Fn(&[f64], [f32; 3]) -> f64,
    names: &[(&str, usize)],
) {
    check_gradient_with(model, theta, reference, names, |y, t| y - t, |y, t| y - t);
}

/// [`check_gradient`] of the loss `Σ residual(y, t)²`, whose gradient the model computes as
/// `2·straight(y, t)·∂y/∂θ` (for the plain squared error both are `y − t`).
fn check_gradient_with<M: ChunkModel>(
    model: &M,
    theta: &[f32],
    reference: impl Fn(&[f64], [f32; 3]) -> f64,
    names: &[(&str, usize)],
    residual: impl Fn(f64, f64) -> f64,
    straight: impl Fn(f64, f64) -> f64,
) {
    let n = 37;
    let pts = random_points(n, 5);
    let targets: Vec<f32> = pts
        .iter()
        .map(|p| (3.0 * p[0]).sin() * 0.5 + p[1] * p[2])
        .collect();
    let idx: Vec<u32> = (0..n as u32).collect();
    let mut s = model.scratch(n);
    model.load(&mut s, &pts, &targets, &idx);
    let mut grad = vec![0.0f32; theta.len()];
    let sq = model.gradient(theta, &mut s, n, 1.0 / n as f32, &mut grad);
    let th64: Vec<f64> = theta.iter().map(|&v| f64::from(v)).collect();
    let loss = |th: &[f64]| -> f64 {
        pts.iter()
            .zip(&targets)
            .map(|(&p, &t)| residual(reference(th, p), f64::from(t)).powi(2))
            .sum::<f64>()
            / n as f64
    };
    let l0 = loss(&th64);
    // The surrogate whose exact gradient the model computes: `Σ 2·straight(y₀, t)·y(θ)`.
    let weights: Vec<f64> = pts
        .iter()
        .zip(&targets)
        .map(|(&p, &t)| 2.0 * straight(reference(&th64, p), f64::from(t)))
        .collect();
    let surrogate = |th: &[f64]| -> f64 {
        pts.iter()
            .zip(&weights)
            .map(|(&p, &w)| w * reference(th, p))
            .sum::<f64>()
            / n as f64
    };
    assert!(
        (sq / n as f64 - l0).abs() < 1e-4 * l0.max(1e-3),
        "loss {} vs {l0}",
        sq / n as f64
    );
    let mut fd = vec![0.0f64; theta.len()];
    let h = 1e-6;
    for i in 0..theta.len() {
        let mut t = th64.clone();
        t[i] += h;
        let up = surrogate(&t);
        t[i] -= 2.0 * h;
        fd[i] = (up - surrogate(&t)) / (2.0 * h);
    }
    let big = fd.iter().fold(0.0f64, |a, &g| a.max(g.abs()));
    assert!(big > 1e-3, "degenerate test: all gradients tiny");
    let mut start = 0;
    for &(name, len) in names {
        for i in start..start + len {
            let (a, want) = (f64::from(grad[i]), fd[i]);
            assert!(
                (a - want).abs() <= 1e-2 * want.abs() + 1e-4 * big,
                "{name}: parameter {} of the layer (flat {i}): analytic {a:e} vs central difference \
                 {want:e}",
                i - start
            );
        }
        start += len;
    }
    assert_eq!(start, theta.len(), "names cover every parameter");
}

fn perturbed_value_net(spec: ValueNetSpec, seed: u64) -> ValueNet {
    let mut net = ValueNet::init(spec, seed).expect("valid spec");
    // Non-zero biases, so their gradients are exercised away from the initialisation's zeros.
    let mut rng = Pcg64Mcg::seed_from_u64(seed + 100);
    for layer in net.layers_mut() {
        for b in &mut layer.bias {
            *b = rng.random_range(-0.3..0.3);
        }
    }
    net
}

fn value_layer_names(spec: &ValueNetSpec) -> Vec<(&'static str, usize)> {
    let (n_in, m) = (spec.inputs(), spec.width);
    let mut v = vec![
        ("first sine layer W0 (through the encoding)", n_in * m),
        ("first b0", m),
    ];
    for _ in 0..spec.blocks {
        v.extend([
            ("residual block W_a", m * m),
            ("residual block b_a", m),
            ("residual block W_b", m * m),
            ("residual block b_b", m),
        ]);
    }
    v.extend([("output W", m), ("output b", 1)]);
    v
}

#[test]
fn value_gradients_match_central_differences() {
    for spec in [
        // raw coordinates, first sine layer and output only
        ValueNetSpec {
            fourier: 0,
            width: 5,
            blocks: 0,
            omega0: 3.0,
        },
        // Fourier encoding with ω0 = 30, one residual block
        ValueNetSpec {
            fourier: 2,
            width: 4,
            blocks: 1,
            omega0: 30.0,
        },
        // two blocks
        ValueNetSpec {
            fourier: 1,
            width: 6,
            blocks: 2,
            omega0: 5.0,
        },
    ] {
        let net = perturbed_value_net(spec, 3);
        let model = ValueModel::new(spec);
        check_gradient(
            &model,
            &net.flat_params(),
            |th, p| value_ref(&spec, th, p),
            &value_layer_names(&spec),
        );
    }
}

#[test]
fn domain_gradients_match_central_differences() {
    for spec in [
        DomainNetSpec {
            hidden_layers: 1,
            width: 7,
        },
        DomainNetSpec {
            hidden_layers: 3,
            width: 5,
        },
    ] {
        let mut net = DomainNet::init(spec, 4).expect("valid spec");
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        for layer in net.layers_mut() {
            for b in &mut layer.bias {
                *b = rng.random_range(0.0..0.3);
            }
        }
        let q = spec.width;
        let mut names = vec![];
        for i in 0..spec.hidden_layers {
            names.extend([
                ("ReLU layer W", if i == 0 { 3 } else { q } * q),
                ("ReLU layer b", q),
            ]);
        }
        names.extend([("output W", q), ("output b", 1)]);
        let model = DomainModel::new(spec, None);
        check_gradient(
            &model,
            &net.flat_params(),
            |th, p| domain_ref(&spec, th, p),
            &names,
        );
        // DeepSDF's clamped loss, its gradient straight through the prediction's clamp (the
        // targets reach ±0.75, so the clamp at 0.2 cuts both sides).
        let c = 0.2;
        let clamped = |y: f64, t: f64| y.clamp(-c, c) - t.clamp(-c, c);
        check_gradient_with(
            &DomainModel::new(spec, Some(c as f32)),
            &net.flat_params(),
            |th, p| domain_ref(&spec, th, p),
            &names,
            clamped,
            clamped,
        );
    }
}

#[test]
fn training_forward_pass_matches_inference() {
    let spec = ValueNetSpec {
        fourier: 10,
        width: 9,
        blocks: 2,
        omega0: 30.0,
    };
    let net = perturbed_value_net(spec, 11);
    let pts = random_points(70, 2);
    let t = vec![0.0; pts.len()];
    let idx: Vec<u32> = (0..70).collect();
    let model = ValueModel::new(spec);
    let mut s = model.scratch(70);
    model.load(&mut s, &pts, &t, &idx);
    let y = model.outputs(&net.flat_params(), &mut s, 70).to_vec();
    for (p, y) in pts.iter().zip(&y) {
        let want = net.eval(*p);
        assert!(
            (y - want).abs() < 2e-5,
            "{p:?}: training {y} vs inference {want}"
        );
    }
    let dspec = DomainNetSpec {
        hidden_layers: 2,
        width: 13,
    };
    let dnet = DomainNet::init(dspec, 1).expect("valid spec");
    let model = DomainModel::new(dspec, None);
    let mut s = model.scratch(70);
    model.load(&mut s, &pts, &t, &idx);
    let y = model.outputs(&dnet.flat_params(), &mut s, 70).to_vec();
    for (p, y) in pts.iter().zip(&y) {
        assert!((y - dnet.eval(*p)).abs() < 1e-5);
    }
}

fn sine_field(n: usize) -> (Vec<[f32; 3]>, Vec<f32>) {
    let pts = random_points(n, 21);
    let t = pts
        .iter()
        .map(|p| 0.8 * (4.0 * p[0]).sin() + 0.1 * p[1])
        .collect();
    (pts, t)
}

fn quick_config(steps: usize, batch: usize) -> TrainConfig {
    TrainConfig {
        epochs: usize::MAX,
        max_steps: Some(steps),
        batch,
        lr: 1e-3,
        schedule: Schedule::HalfLifeSteps(steps as f32 / 3.0),
        adam: AdamConfig::default(),
        seed: 7,
        threads: 2,
        checkpoint_every: None,
        progress_every: 0,
        sdf_clamp: None,
    }
}

#[test]
fn value_network_fits_a_sine_field() {
    let (pts, t) = sine_field(4096);
    let spec = ValueNetSpec {
        fourier: 0,
        width: 24,
        blocks: 1,
        omega0: 3.0,
    };
    let mut net = ValueNet::init(spec, 1).expect("valid spec");
    let before = value_metrics(&net, &pts, &t).expect("metrics");
    let mut reports = 0;
    let report = train_value(
        &mut net,
        &pts,
        &t,
        &quick_config(1500, 256),
        None,
        &mut |p: &Progress| {
            reports += 1;
            assert!(p.step <= p.total_steps && p.loss.is_finite());
            Control::Continue
        },
    )
    .expect("trains");
    let after = value_metrics(&net, &pts, &t).expect("metrics");
    assert_eq!(report.steps, 1500);
    assert!(reports >= 100, "{reports} progress reports");
    assert!(
        after.mse < 1e-3,
        "MSE {} (before training {})",
        after.mse,
        before.mse
    );
    assert!((f64::from(report.final_loss) - after.mse).abs() < 0.5 * after.mse + 1e-4);
}

#[test]
fn domain_network_learns_a_sphere() {
    let pts = random_points(4096, 8);
    let sdf: Vec<f32> = pts
        .iter()
        .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.5)
        .collect();
    let spec = DomainNetSpec {
        hidden_layers: 2,
        width: 16,
    };
    let mut net = DomainNet::init(spec, 2).expect("valid spec");
    let cfg = TrainConfig {
        lr: 3e-3,
        ..quick_config(1500, 128)
    };
    train_domain(&mut net, &pts, &sdf, &cfg, None, &mut Silent).expect("trains");
    let m = sdf_metrics(&net, &pts, &sdf).expect("metrics");
    assert!(m.sign_accuracy > 0.97 && m.mean_abs_error < 0.02, "{m:?}");
}

fn small_run(threads: usize, seed: u64) -> Vec<f32> {
    let (pts, t) = sine_field(1000);
    let spec = ValueNetSpec {
        fourier: 2,
        width: 8,
        blocks: 2,
        omega0: 30.0,
    };
    let mut net = ValueNet::init(spec, 1).expect("valid spec");
    let cfg = TrainConfig {
        epochs: 3,
        max_steps: None,
        seed,
        threads,
        ..quick_config(30, 300)
    };
    let r = train_value(&mut net, &pts, &t, &cfg, None, &mut Silent).expect("trains");
    assert_eq!(r.steps, 12, "3 epochs of ceil(1000/300) steps");
    net.flat_params()
}

#[test]
fn same_seed_same_bits_for_any_thread_count() {
    let one = small_run(1, 5);
    for threads in [2, 3] {
        let other = small_run(threads, 5);
        assert!(
            one.iter()
                .zip(&other)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{threads} threads differ from 1"
        );
    }
    assert_eq!(small_run(2, 5), small_run(2, 5));
    assert_ne!(
        small_run(2, 5),
        small_run(2, 6),
        "the seed changes the shuffle"
    );
}

/// Keeps the checkpoint of one step, as bytes, and can stop the run there.
struct Keep {
    at: usize,
    bytes: Option<Vec<u8>>,
    stop: bool,
}

impl Observer for Keep {
    fn progress(&mut self, p: &Progress) -> Control {
        if self.stop && p.step >= self.at {
            Control::Stop
        } else {
            Control::Continue
        }
    }

    fn checkpoint(&mut self, c: &Checkpoint) -> Result<()> {
        if c.step == self.at {
            self.bytes = Some(c.to_bytes());
        }
        Ok(())
    }
}

#[test]
fn resuming_from_a_checkpoint_ends_bit_for_bit_like_an_uninterrupted_run() {
    let (pts, t) = sine_field(900);
    let spec = ValueNetSpec {
        fourier: 2,
        width: 8,
        blocks: 1,
        omega0: 30.0,
    };
    let cfg = TrainConfig {
        checkpoint_every: Some(5),
        progress_every: 1,
        schedule: Schedule::HalfLifeEpochs(1.0),
        epochs: 4,
        max_steps: None,
        ..quick_config(32, 128)
    };
    // 8 steps per epoch; step 13 is in the middle of epoch 1.
    let mut full = ValueNet::init(spec, 1).expect("valid spec");
    train_value(&mut full, &pts, &t, &cfg, None, &mut Silent).expect("trains");

    let mut killed = ValueNet::init(spec, 1).expect("valid spec");
    let mut keep = Keep {
        at: 15,
        bytes: None,
        stop: true,
    };
    let r = train_value(&mut killed, &pts, &t, &cfg, None, &mut keep).expect("trains");
    assert!(r.stopped && r.steps == 15);
    let ck = Checkpoint::from_bytes(&keep.bytes.expect("checkpoint at step 15")).expect("parses");
    assert_eq!(ck.step, 15);

    // A fresh process: a network of the same shape, other weights, another thread count.
    let mut resumed = ValueNet::zeros(spec);
    let cfg2 = TrainConfig {
        threads: 1,
        ..cfg.clone()
    };
    let r = train_value(&mut resumed, &pts, &t, &cfg2, Some(&ck), &mut Silent).expect("resumes");
    assert_eq!((r.resumed_from, r.steps), (Some(15), 32));
    let (a, b) = (full.flat_params(), resumed.flat_params());
    assert!(
        a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
        "resumed run differs"
    );

    // The checkpoint refuses other settings and other data.
    let other = TrainConfig {
        lr: 2e-3,
        ..cfg.clone()
    };
    let e = train_value(
        &mut ValueNet::zeros(spec),
        &pts,
        &t,
        &other,
        Some(&ck),
        &mut Silent,
    );
    assert!(
        matches!(&e, Err(Error::Training(m)) if m.contains("other training settings: learning rate")),
        "{e:?}"
    );
    let wider = ValueNetSpec {
        width: spec.width + 1,
        ..spec
    };
    let e = train_value(
        &mut ValueNet::zeros(wider),
        &pts,
        &t,
        &cfg,
        Some(&ck),
        &mut Silent,
    );
    assert!(
        matches!(&e, Err(Error::Training(m)) if m.contains(&format!(
            "holds a value network of width {}, {} blocks", spec.width, spec.blocks
        ))),
        "{e:?}"
    );
    let mut t2 = t.clone();
    t2[0] += 0.5;
    let e = train_value(
        &mut ValueNet::zeros(spec),
        &pts,
        &t2,
        &cfg,
        Some(&ck),
        &mut Silent,
    );
    assert!(matches!(e, Err(Error::Training(m)) if m.contains("other data")));
}

#[test]
fn checkpoint_bytes_round_trip_and_damage_is_reported() {
    let ck = Checkpoint {
        shape: NetShape::Domain(DomainNetSpec {
            hidden_layers: 2,
            width: 3,
        }),
        config: TrainConfig::preset(TrainPreset::Paper, Role::Domain, 1000, 22),
        step: 17,
        samples: 1000,
        data_fingerprint: 0xdead_beef_0123_4567,
        params: vec![1.5, -2.0, f32::MIN_POSITIVE],
        adam_m: vec![0.1, 0.2, 0.3],
        adam_v: vec![1e-9, 2e-9, 3e-9],
    };
    let bytes = ck.to_bytes();
    assert_eq!(Checkpoint::from_bytes(&bytes).expect("parses"), ck);
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("run.ckpt");
    ck.save(&path).expect("saves");
    assert_eq!(Checkpoint::load(&path).expect("loads"), ck);
    let mut bad = bytes.clone();
    bad[30] ^= 1;
    assert!(
        matches!(Checkpoint::from_bytes(&bad), Err(Error::BadInput(m)) if m.contains("checksum"))
    );
    assert!(Checkpoint::from_bytes(&bytes[..bytes.len() - 5]).is_err());
    assert!(Checkpoint::from_bytes(b"hello").is_err());
}

#[test]
fn divergence_is_an_error_that_suggests_a_lower_learning_rate() {
    let pts = random_points(512, 3);
    let t: Vec<f32> = pts.iter().map(|p| p[0]).collect();
    let mut net = DomainNet::init(
        DomainNetSpec {
            hidden_layers: 3,
            width: 8,
        },
        1,
    )
    .expect("valid spec");
    let cfg = TrainConfig {
        lr: 1e13,
        schedule: Schedule::Constant,
        ..quick_config(200, 64)
    };
    match train_domain(&mut net, &pts, &t, &cfg, None, &mut Silent) {
        Err(Error::Training(m)) => assert!(
            m.contains("diverged") && m.contains("lower learning rate"),
            "{m}"
        ),
        other => panic!("expected divergence, got {other:?}"),
    }
}

#[test]
fn bad_inputs_and_settings_are_errors() {
    let pts = random_points(10, 1);
    let mut net = ValueNet::init(
        ValueNetSpec {
            fourier: 0,
            width: 2,
            blocks: 0,
            omega0: 1.0,
        },
        0,
    )
    .expect("valid spec");
    let cfg = quick_config(5, 4);
    assert!(train_value(&mut net, &pts, &[0.0; 9], &cfg, None, &mut Silent).is_err());
    let mut t = vec![0.0; 10];
    t[3] = f32::NAN;
    assert!(
        matches!(train_value(&mut net, &pts, &t, &cfg, None, &mut Silent), Err(Error::BadInput(m)) if m.contains("target 3"))
    );
    let t = vec![0.0; 10];
    for bad in [
        TrainConfig {
            batch: 0,
            ..cfg.clone()
        },
        TrainConfig {
            lr: -1.0,
            ..cfg.clone()
        },
        TrainConfig {
            schedule: Schedule::HalfLifeSteps(0.0),
            ..cfg.clone()
        },
        TrainConfig {
            checkpoint_every: Some(0),
            ..cfg.clone()
        },
    ] {
        assert!(
            matches!(
                train_value(&mut net, &pts, &t, &bad, None, &mut Silent),
                Err(Error::Training(_))
            ),
            "{bad:?}"
        );
    }
}

#[test]
fn schedules_and_presets() {
    let s = Schedule::HalfLifeEpochs(2.0);
    assert_eq!(s.lr(1e-3, 0, 10, 400), 1e-3);
    assert!((s.lr(1e-3, 20, 10, 400) - 5e-4).abs() < 1e-9);
    assert!((Schedule::HalfLifeSteps(100.0).lr(1.0, 300, 7, 1000) - 0.125).abs() < 1e-6);
    let c = Schedule::Cosine {
        final_fraction: 0.1,
    };
    assert!(
        (c.lr(1.0, 1000, 7, 1000) - 0.1).abs() < 1e-6
            && (c.lr(1.0, 500, 7, 1000) - 0.55).abs() < 1e-6
    );
    let paper = TrainConfig::preset(TrainPreset::Paper, Role::Value, 262_144, 5000);
    assert_eq!(
        (paper.epochs, paper.batch, paper.total_steps(262_144)),
        (40, 4096, 40 * 64)
    );
    assert_eq!(paper.schedule, Schedule::HalfLifeEpochs(2.0));
    assert_eq!(
        TrainConfig::preset(TrainPreset::Paper, Role::Domain, 10, 22).batch,
        256
    );
    // The default preset is a step budget: the same number of steps for small and large data.
    let value = |samples, parameters| {
        TrainConfig::preset(TrainPreset::Default, Role::Value, samples, parameters)
            .total_steps(samples)
    };
    let small = TrainConfig::preset(TrainPreset::Default, Role::Value, 3000, 600);
    assert_eq!(value(3000, 600), value(300_000, 600));
    assert_eq!(value(300_000, 600), 20_000);
    assert!(small.total_steps(3000) > 40 * 3000usize.div_ceil(small.batch));
    // ... at least two passes over a large one ...
    assert_eq!(value(30_000_000, 600), 2 * 30_000_000usize.div_ceil(256));
    // ... and 4 steps a parameter for a large network, up to 250,000.
    assert_eq!(value(262_144, 4985), 20_000);
    assert_eq!(value(262_144, 10_235), 40_940);
    assert_eq!(value(9_000_000, 44_885), 179_540);
    assert_eq!(value(9_000_000, 10_000_000), 250_000);
    assert_eq!(
        value(1_000_000_000, 10_000_000),
        2 * 1_000_000_000usize.div_ceil(256)
    );
    // The domain network's steps do not grow with its size.
    let domain = |parameters| {
        TrainConfig::preset(TrainPreset::Default, Role::Domain, 1_000_000, parameters)
            .total_steps(1_000_000)
    };
    assert_eq!(domain(92), 60_000);
    assert_eq!(domain(50_000), 60_000);
    assert!(matches!(small.schedule, Schedule::Cosine { .. }));
}

#[test]
fn chunks_depend_on_batch_and_width_only() {
    assert_eq!(chunk_len(4096, 60), 256);
    assert_eq!(chunk_len(512, 29), 128);
    assert_eq!(chunk_len(256, 16), 64);
    assert_eq!(chunk_len(10, 16), 16);
    // wide layers shrink the chunk below matrixmultiply's own threading threshold
    let c = chunk_len(4096, 128);
    assert!(c * 2 * 128 < 32_768 && c.is_multiple_of(16), "{c}");
}

#[test]
fn metrics_of_constant_networks() {
    let pts = random_points(5000, 4);
    let mut net = ValueNet::zeros(ValueNetSpec {
        fourier: 1,
        width: 3,
        blocks: 1,
        omega0: 30.0,
    });
    net.out.bias = vec![0.5];
    let m = value_metrics(&net, &pts, &vec![0.3; 5000]).expect("metrics");
    assert!((m.mse - 0.04).abs() < 1e-6 && (m.max_abs_error - 0.2).abs() < 1e-6);
    assert!((m.psnr_db - (20.0 * 2f64.log10() - 10.0 * 0.04f64.log10())).abs() < 1e-3);
    assert!((psnr_db(4e-4) - 40.0).abs() < 0.01);
    let mut d = DomainNet::zeros(DomainNetSpec {
        hidden_layers: 1,
        width: 2,
    });
    d.out.bias = vec![-0.1];
    let sdf: Vec<f32> = (0..5000)
        .map(|i| if i % 4 == 0 { 0.2 } else { -0.3 })
        .collect();
    let s = sdf_metrics(&d, &pts, &sdf).expect("metrics");
    assert!((s.sign_accuracy - 0.75).abs() < 1e-12 && (s.max_abs_error - 0.3).abs() < 1e-6);
    assert!(value_metrics(&net, &pts, &[0.0; 3]).is_err());
}

/// The value network of [`value_network_fits_a_sine_field`] trained on the sine field, in two
/// blocks so that four of its six layers are quantised.
fn trained_sine_net(steps: usize) -> (ValueNet, Vec<[f32; 3]>, Vec<f32>) {
    let (pts, t) = sine_field(4096);
    let spec = ValueNetSpec {
        fourier: 0,
        width: 24,
        blocks: 2,
        omega0: 3.0,
    };
    let mut net = ValueNet::init(spec, 1).expect("valid spec");
    train_value(
        &mut net,
        &pts,
        &t,
        &quick_config(steps, 256),
        None,
        &mut Silent,
    )
    .expect("trains");
    (net, pts, t)
}

/// Distinct values of a weight matrix.
fn distinct(w: &[f32]) -> usize {
    let mut v: Vec<u32> = w.iter().map(|x| x.to_bits()).collect();
    v.sort_unstable();
    v.dedup();
    v.len()
}

#[test]
fn quantised_weights_dequantise_within_their_codebook_step_and_round_trip_the_file() {
    use nif_core::weights::{NifFile, Precision};
    use nif_core::{Scene, ValueField};
    let (trained, _, _) = trained_sine_net(300);
    let spec = trained.spec;
    for bits in [3u32, 6, 8] {
        let q = Quantisation::hidden(bits, Some(&spec), None);
        let mut net = trained.clone();
        let report =
            quantise::quantise_value(&mut net, &q, Precision::F16, &[], &[], None, &mut Silent)
                .expect("quantises");
        assert_eq!(report.codebook_sizes.len(), 4);
        // Each quantised matrix: at most 2^b values; each weight replaced by the entry nearest
        // it; an RMS error below the uniform quantiser's over the same range (k-means puts its
        // entries where the weights are), and no weight far out in a sparse tail more than a few
        // uniform steps from its entry.
        for (before, after) in trained
            .blocks
            .iter()
            .flat_map(|b| [&b.a, &b.b])
            .zip(net.blocks.iter().flat_map(|b| [&b.a, &b.b]))
        {
            assert!(distinct(&after.weight) <= 1 << bits);
            let mut codebook = after.weight.clone();
            codebook.sort_unstable_by(f32::total_cmp);
            codebook.dedup();
            for (w, e) in before.weight.iter().zip(&after.weight) {
                let best = codebook
                    .iter()
                    .map(|c| (c - w).abs())
                    .fold(f32::MAX, f32::min);
                assert!((e - w).abs() <= best, "{w} → {e}, nearest is {best} away");
            }
            let (lo, hi) = before
                .weight
                .iter()
                .fold((f32::MAX, f32::MIN), |a, &w| (a.0.min(w), a.1.max(w)));
            let step = (hi - lo) / (1u32 << bits) as f32;
            let worst = before
                .weight
                .iter()
                .zip(&after.weight)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            let rms = (before
                .weight
                .iter()
                .zip(&after.weight)
                .map(|(a, b)| f64::from(a - b).powi(2))
                .sum::<f64>()
                / before.weight.len() as f64)
                .sqrt();
            let uniform = f64::from(step) / 12f64.sqrt();
            assert!(
                rms <= uniform && worst <= 4.0 * step,
                "{bits} bits: RMS error {rms:e} (uniform {uniform:e}), largest {worst}, step {step}"
            );
        }
        // The float layers and every bias: f16 rounding alone.
        for (a, b) in [(&trained.first, &net.first), (&trained.out, &net.out)] {
            for (x, y) in a
                .weight
                .iter()
                .chain(&a.bias)
                .zip(b.weight.iter().chain(&b.bias))
            {
                assert!((x - y).abs() <= x.abs() * 1e-3 + 1e-7, "{x} → {y}");
            }
        }
        // The file stores exactly this network, in fewer bytes than f16.
        let mut file = NifFile::new(
            Scene {
                value: ValueField::Net(net.clone()),
                ..Scene::tangle()
            },
            Precision::F16,
        );
        file.meta.quantisation = Some(q);
        let bytes = file.to_bytes().expect("writes");
        let back = NifFile::from_bytes(&bytes, std::path::Path::new("q.nif")).expect("reads");
        assert_eq!(back.scene.value, ValueField::Net(net));
        let mut plain = file.clone();
        plain.meta.quantisation = None;
        assert!(
            bytes.len() < plain.to_bytes().expect("writes").len(),
            "{bits} bits"
        );
    }
}

#[test]
fn fine_tune_with_fixed_codebooks_recovers_what_quantising_lost() {
    use nif_core::weights::Precision;
    let (trained, pts, t) = trained_sine_net(1500);
    let q = Quantisation::hidden(3, Some(&trained.spec), None);
    let float = value_metrics(&trained, &pts, &t).expect("metrics").psnr_db;
    let mut plain = trained.clone();
    quantise::quantise_value(&mut plain, &q, Precision::F16, &pts, &t, None, &mut Silent)
        .expect("quantises");
    let projected = value_metrics(&plain, &pts, &t).expect("metrics").psnr_db;
    let mut tuned = trained.clone();
    let cfg = quantise::fine_tune_config(&quick_config(1500, 256), pts.len(), 500);
    let before: Vec<Vec<f32>> = {
        // The codebooks the fine-tune must keep: k-means of the trained weights.
        tuned
            .blocks
            .iter()
            .flat_map(|b| [&b.a, &b.b])
            .map(|l| quantise::kmeans_codebook(&l.weight, 8, Precision::F16))
            .collect()
    };
    let r = quantise::quantise_value(
        &mut tuned,
        &q,
        Precision::F16,
        &pts,
        &t,
        Some((&cfg, quantise::FineTune::default())),
        &mut Silent,
    )
    .expect("fine-tunes");
    assert_eq!(r.fine_tune.map(|f| f.steps), Some(500));
    let after = value_metrics(&tuned, &pts, &t).expect("metrics").psnr_db;
    assert!(
        after > projected + 1.0 && projected < float,
        "float {float:.2} dB, 3-bit k-means {projected:.2} dB, fine-tuned {after:.2} dB"
    );
    // Every quantised weight is still an entry of its layer's original codebook.
    for (l, cb) in tuned.blocks.iter().flat_map(|b| [&b.a, &b.b]).zip(&before) {
        assert!(l.weight.iter().all(|w| cb.contains(w)));
    }
}
