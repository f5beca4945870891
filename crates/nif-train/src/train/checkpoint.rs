//! Checkpoints: the whole state of a training run, so a long run survives being killed.
//!
//! File layout (little-endian): the magic `NIFCKPT\0`, a `u32` format version, a `u32` header
//! length, a JSON header (network shape, configuration, step, sample count, data fingerprint,
//! parameter count), then the parameters, Adam's first and second moments as `f32`, and an FNV-1a
//! 64 checksum of everything before it. The shuffling needs no state of its own: the permutation of
//! an epoch is a function of the seed and the epoch, which the step counter gives.

use std::path::Path;

use nif_core::{DomainNetSpec, ValueNetSpec};
use serde::{Deserialize, Serialize};

use super::TrainConfig;
use crate::{Error, Result};

const MAGIC: &[u8; 8] = b"NIFCKPT\0";
const VERSION: u32 = 1;

/// The network a checkpoint belongs to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum NetShape {
    /// A value network of this shape.
    Value(ValueNetSpec),
    /// A domain network of this shape.
    Domain(DomainNetSpec),
}

/// The state of a training run after `step` optimiser steps.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// The network trained.
    pub shape: NetShape,
    /// The run's configuration (a resumed run must use the same, threads and reporting aside).
    pub config: TrainConfig,
    /// Optimiser steps done.
    pub step: usize,
    /// Samples of the training data.
    pub samples: usize,
    /// FNV-1a of the training data's bits, so a checkpoint is not resumed on other data.
    pub data_fingerprint: u64,
    /// Flat parameters, laid out as the network's `flat_params`.
    pub params: Vec<f32>,
    /// Adam's first moments, one per parameter.
    pub adam_m: Vec<f32>,
    /// Adam's second moments, one per parameter.
    pub adam_v: Vec<f32>,
}

#[derive(Serialize, Deserialize)]
struct Header {
    shape: NetShape,
    config: TrainConfig,
    step: usize,
    samples: usize,
    data_fingerprint: u64,
    parameters: usize,
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn bad(problem: impl std::fmt::Display) -> Error {
    Error::BadInput(format!("checkpoint: {problem}"))
}

impl Checkpoint {
    /// Serialises the checkpoint (layout in the module docs).
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = Header {
            shape: self.shape.clone(),
            config: self.config.clone(),
            step: self.step,
            samples: self.samples,
            data_fingerprint: self.data_fingerprint,
            parameters: self.params.len(),
        };
        // A header of plain numbers, strings and finite floats always serialises.
        let json = serde_json::to_vec(&header).unwrap_or_default();
        let mut out = Vec::with_capacity(24 + json.len() + 12 * self.params.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(&json);
        for v in [&self.params, &self.adam_m, &self.adam_v] {
            for x in v.iter() {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        let sum = fnv(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        out
    }

    /// Parses [`Self::to_bytes`]' output, checking the magic, version, lengths and checksum.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
            return Err(bad("not a nif training checkpoint (bad magic)"));
        }
        let u32_at =
            |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        let version = u32_at(8);
        if version != VERSION {
            return Err(bad(format!(
                "format version {version}; this nif reads {VERSION}"
            )));
        }
        let (body, sum) = bytes.split_at(bytes.len() - 8);
        let mut s = [0u8; 8];
        s.copy_from_slice(sum);
        if fnv(body) != u64::from_le_bytes(s) {
            return Err(bad("checksum mismatch: the file is truncated or damaged"));
        }
        let hlen = u32_at(12) as usize;
        let json = body
            .get(16..16 + hlen)
            .ok_or_else(|| bad("header runs past the end"))?;
        let h: Header = serde_json::from_slice(json).map_err(|e| bad(format!("header: {e}")))?;
        let data = &body[16 + hlen..];
        let p = h.parameters;
        if p.checked_mul(12) != Some(data.len()) {
            return Err(bad(format!(
                "{} bytes of vectors for {p} parameters (expected {})",
                data.len(),
                p.saturating_mul(12)
            )));
        }
        let floats: Vec<f32> = data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let (params, rest) = floats.split_at(p);
        let (adam_m, adam_v) = rest.split_at(p);
        Ok(Self {
            shape: h.shape,
            config: h.config,
            step: h.step,
            samples: h.samples,
            data_fingerprint: h.data_fingerprint,
            params: params.to_vec(),
            adam_m: adam_m.to_vec(),
            adam_v: adam_v.to_vec(),
        })
    }

    /// Writes the checkpoint to `path` atomically (a temporary file in the same directory, then a
    /// rename), so a kill during the write leaves the previous checkpoint intact.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".partial");
        let tmp = std::path::PathBuf::from(tmp);
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |source| Error::Io {
                path: p,
                error: source,
            }
        };
        std::fs::write(&tmp, self.to_bytes()).map_err(io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(io(path))
    }

    /// Reads a checkpoint written by [`Self::save`].
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            error: source,
        })?;
        Self::from_bytes(&bytes)
    }
}
