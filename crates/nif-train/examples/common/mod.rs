//! Command-line flags shared by the training benchmarks (`train_bench`, `train_domain_bench`).

use std::collections::HashMap;

use nif_train::train::{Schedule, TrainConfig, TrainPreset};

pub(crate) type AnyResult<T> = Result<T, Box<dyn std::error::Error>>;

/// `--name value` pairs of the command line, by name without the dashes.
pub(crate) struct Flags(HashMap<String, String>);

impl Flags {
    /// The flags of this process's command line.
    pub(crate) fn from_args() -> Self {
        let args: Vec<String> = std::env::args().skip(1).collect();
        let mut o = HashMap::new();
        for pair in args.chunks(2) {
            let key = pair[0].trim_start_matches("--").to_string();
            o.insert(key, pair.get(1).cloned().unwrap_or_default());
        }
        Self(o)
    }

    /// The value of `--k`, if given.
    pub(crate) fn opt(&self, k: &str) -> Option<&String> {
        self.0.get(k)
    }

    /// The value of `--k`, or `d`.
    pub(crate) fn get(&self, k: &str, d: &str) -> String {
        self.0.get(k).cloned().unwrap_or_else(|| d.to_string())
    }

    /// `--preset default|paper`.
    pub(crate) fn preset(&self) -> TrainPreset {
        if self.get("preset", "default") == "paper" {
            TrainPreset::Paper
        } else {
            TrainPreset::Default
        }
    }

    /// Applies `--batch`, `--steps` or `--epochs`, `--half-life-steps`, `--half-life-epochs` or
    /// `--cosine`, `--lr`, `--threads` (default 2) and `--seed` (default 0) to `cfg`.
    pub(crate) fn configure(&self, cfg: &mut TrainConfig) -> AnyResult<()> {
        if let Some(b) = self.opt("batch") {
            cfg.batch = b.parse()?;
        }
        if let Some(s) = self.opt("steps") {
            cfg.max_steps = Some(s.parse()?);
            cfg.epochs = usize::MAX;
        }
        if let Some(e) = self.opt("epochs") {
            cfg.epochs = e.parse()?;
            cfg.max_steps = None;
        }
        if let Some(h) = self.opt("half-life-steps") {
            cfg.schedule = Schedule::HalfLifeSteps(h.parse()?);
        }
        if let Some(h) = self.opt("half-life-epochs") {
            cfg.schedule = Schedule::HalfLifeEpochs(h.parse()?);
        }
        if let Some(f) = self.opt("cosine") {
            cfg.schedule = Schedule::Cosine {
                final_fraction: f.parse()?,
            };
        }
        if let Some(lr) = self.opt("lr") {
            cfg.lr = lr.parse()?;
        }
        cfg.threads = self.get("threads", "2").parse()?;
        cfg.seed = self.get("seed", "0").parse()?;
        Ok(())
    }
}
