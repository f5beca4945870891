//! The `.nif` weight file: one file holds a whole compressed [`Scene`] (`docs/DESIGN.md`, "Weight files").
//!
//! The container is a [safetensors](https://huggingface.co/docs/safetensors) file, so any
//! safetensors tool can list and read the weights. Its tensors are the networks' parameters
//! (row-major `[outputs, inputs]`, dtype `F32` or `F16`):
//!
//! | tensor | shape |
//! |---|---|
//! | `value.first.weight`, `value.first.bias` | `[m, n_in]`, `[m]` |
//! | `value.blocks.{k}.a.weight`, `value.blocks.{k}.a.bias` | `[m, m]`, `[m]` |
//! | `value.blocks.{k}.b.weight`, `value.blocks.{k}.b.bias` | `[m, m]`, `[m]` |
//! | `value.out.weight`, `value.out.bias` | `[1, m]`, `[1]` |
//! | `domain.hidden.{i}.weight`, `domain.hidden.{i}.bias` | `[q, 3 or q]`, `[q]` |
//! | `domain.out.weight`, `domain.out.bias` | `[1, q]`, `[1]` |
//!
//! The names and shapes come from each network's [`LayerLayout`]s ([`ValueNetSpec::layers`],
//! [`DomainNetSpec::layers`], in `flat_params` order): the network, then
//! [`LayerName::path`](crate::nets::LayerName::path). An analytic role has no tensors.
//!
//! **Quantised weights** (format version 2). A layer named in the metadata's
//! `quantisation.layers` stores its weight matrix as a codebook and one index per weight, as
//! NeurComp does (k-means per matrix, at most 2^b entries at b bits). A network with a quantised
//! layer is stored packed, since every tensor costs about 90 bytes of header and its biases are
//! a few dozen bytes each:
//!
//! | tensor | dtype | shape |
//! |---|---|---|
//! | `{net}.{layer}.weight` of each layer not quantised | `precision` | `[outputs, inputs]` |
//! | `{net}.biases`: every layer's bias, in layer order | `precision` | `[Σ outputs]` |
//! | `{net}.codebooks`: each quantised layer's codebook, in layer order | `precision` | `[Σ k]` |
//! | `{net}.indices`: each quantised layer's indices, in layer order | `U8` | `[Σ ⌈outputs·inputs·b / 8⌉]` |
//!
//! (`{net}` is `value` or `domain`.) A codebook holds `k` entries, 1 ≤ k ≤ 2^b, strictly
//! increasing; the `k` of each quantised layer is in `quantisation.codebook_sizes`, in the order
//! of `quantisation.layers`, which lists the layers in the networks' order (value, then domain).
//! Each layer's indices start on a byte boundary; index `i` (row-major, as the weight tensor)
//! occupies bits `i·b … i·b + b − 1` of the layer's bytes read as one little-endian bit stream
//! (bit `j` is bit `j mod 8` of byte `⌊j/8⌋`); the bits after its last index are zero, and every
//! index is below its `k`. A network without a quantised layer keeps the per-layer weight and
//! bias tensors above. Loading looks each index up in its codebook, so every backend sees an
//! ordinary f32 network (dequantised at load). Writing takes the codebook from the weights
//! themselves: a quantised layer must hold at most 2^b distinct values, each exact at
//! `precision` (the trainer's quantisation-aware fine-tune, `nif_train::train::quantise`, leaves
//! them so), so a file read and written again is the same bytes.
//!
//! The safetensors metadata map holds one key, `"nif"`, whose value is a JSON document:
//!
//! ```json
//! { "format_version": 3,
//!   "value":  {"kind": "neural", "fourier": 10, "width": 17, "blocks": 2, "omega0": 30.0},
//!   "domain": {"kind": "analytic", "sdf": {"kind": "box", "centre": [0,0,0], "half_extents": [1,1,1]}},
//!   "normalisation": {"centre": [0,0,0], "radius": 1.7, "vmin": -0.75, "vmax": 0.0},
//!   "iso": -0.4, "lipschitz": 16.0, "step_delta": 0.0045,
//!   "precision": "f16",
//!   "quantisation": {"bits": 8,
//!                    "layers": ["value.blocks.0.a", "value.blocks.0.b", "value.blocks.1.a",
//!                               "value.blocks.1.b"],
//!                    "codebook_sizes": [256, 256, 255, 256]},
//!   "lipschitz_bricks": {"per_axis": 8, "max": 15.2},
//!   "provenance": {"source": "tangle.vti", "samples": 16777216, "created_by": "nif 0.1.0"},
//!   "training": {}, "metrics": {"psnr_db": 48.6} }
//! ```
//!
//! **Local Lipschitz bounds** (format version 3). A file whose scene carries
//! [`LipschitzBricks`] (`nif_core::bricks`: a bound on the slope of the normalised value field
//! per brick of a `n³` grid over [−1, 1]³) holds them as one byte per brick, a log-scale code
//! relative to the largest bound, since a demo network is 2.5 KB and 16³ f32 bounds would be
//! 16 KB:
//!
//! | tensor | dtype | shape |
//! |---|---|---|
//! | `lipschitz.bricks` | `U8` | `[n, n, n]` (z, y, x: x fastest, as [`LipschitzBricks::bounds`]) |
//!
//! with the metadata section `"lipschitz_bricks": {"per_axis": n, "max": M}` (1 ≤ n ≤
//! [`crate::bricks::MAX_PER_AXIS`], M finite and ≥ 0). Code `q` < [`BRICK_ZERO`] stands for
//! `M · 2^(−q / BRICK_CODES_PER_OCTAVE)` rounded up to f32 ([`decode_brick_bound`]), code
//! [`BRICK_ZERO`] for 0. Writing rounds every bound *up* to the tightest code not below it
//! ([`encode_brick_bounds`]: a stored bound is never below the measured one; at most 4.4 % above,
//! or `M · 2^(−254/16)` for bounds below that), and M is the largest bound, so some code is 0
//! (all codes are [`BRICK_ZERO`] when M = 0); loading checks both. The loaded scene holds the
//! decoded bounds, so [`stored_bricks`] is what a scene written and read back carries.
//!
//! **Versions.** This build reads versions 1 to 4 and writes the lowest of 3 and 4 that holds the
//! scene ([`write_version`]): version 4 is version 3 whose analytic domain may use the shapes of
//! [`SHAPES_SINCE`] (`cylinder`, `oriented_cylinder`, `oriented_box`), so a build that predates
//! them refuses such a file by its version, with a message that a newer nif may read it, rather
//! than on an unknown shape; every other file stays version 3 and loads in builds of format 3.
//! (The build that added these shapes wrote them at version 3; such files still load.)
//! Optional sections ([`OPTIONAL_SECTIONS`]) are top-level keys that may be absent (absent = none):
//! `quantisation` exists from version 2 on, `lipschitz_bricks` from version 3 on; in an older
//! document each is an unknown key. Version 1 is version 2 without optional sections, version
//! 2 is version 3 without `lipschitz_bricks`, so files of versions 1 and 2 load as they always
//! did (no bricks). A later section is one more entry of [`OPTIONAL_SECTIONS`], one more `Option`
//! field of `Header` parsed in `parse_header`. Tensors a section adds must be claimed by that
//! section (added to `expected` in [`NifFile::from_bytes`]), or loading reports them as
//! unexpected.
//!
//! Choices made here, where `docs/DESIGN.md` is silent:
//! - Loading is strict. Every tensor is checked for presence, dtype, shape and finiteness; a tensor
//!   the architecture does not name, an unknown top-level metadata key (a misspelt key must not be
//!   silently ignored), or a float tensor whose dtype disagrees with `"precision"` is an error.
//!   Free-form data belongs in `provenance`, `training` and `metrics`, which must be JSON objects.
//! - Extra keys in the safetensors metadata map besides `"nif"` and [`CHECKSUM_KEY`] are
//!   ignored, so other tools may annotate the file.
//! - The file's checksum ([`CHECKSUM_KEY`], a CRC-32 of the document and the tensors) is its own
//!   metadata key, not a document field: builds before it ignore it and still read new files,
//!   and files without it (older builds') load unchecked. Loading checks it before anything else
//!   is parsed, so a damaged file is named as such; the writer sorts the header's JSON objects
//!   (safetensors writes its metadata map in a `HashMap`'s order), so a scene is always the same
//!   bytes.
//! - Writing validates the scene first and refuses to write a file it could not read back (a NaN
//!   weight, an f32 weight that overflows f16, a quantised layer with more distinct values than
//!   its codebook holds).
//! - [`NifFile::write`] is atomic: a temporary file in the target's directory, fsync, rename.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use half::f16;
use safetensors::tensor::{Dtype, SafeTensorError, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use crate::bricks::{LipschitzBricks, MAX_PER_AXIS, MIN_PER_AXIS};
use crate::fields::{AnalyticSdf, AnalyticValue};
use crate::nets::{
    Dense, DomainNet, DomainNetSpec, LayerLayout, ValueNet, ValueNetSpec, check_layer_shape,
};
use crate::scene::{DomainSdf, Normalisation, Scene, ValueField};
use crate::{Error, Result};

/// The newest version of the metadata document this build writes. A file is written at the
/// lowest version from [`BASE_WRITE_VERSION`] up that holds its scene ([`write_version`]).
pub const FORMAT_VERSION: u32 = 4;

/// The version written for a scene that needs nothing newer.
pub const BASE_WRITE_VERSION: u32 = 3;

/// The versions of the metadata document this build reads.
pub const READABLE_VERSIONS: [u32; 4] = [1, 2, 3, 4];

/// The analytic domain shapes (their `"kind"` in the document) that need a later version than
/// [`BASE_WRITE_VERSION`], and that version: a build that predates a shape then refuses the file
/// by its version ("format_version 4 is not supported … a newer nif may read it") instead of
/// failing on an unknown shape.
pub const SHAPES_SINCE: [(&str, u32); 3] = [
    ("cylinder", 4),
    ("oriented_cylinder", 4),
    ("oriented_box", 4),
];

/// The optional top-level sections of a document (absent = none) and the first format version
/// that has each.
pub const OPTIONAL_SECTIONS: [(&str, u32); 2] = [("quantisation", 2), ("lipschitz_bricks", 3)];

/// The tensor of the `lipschitz_bricks` section: one U8 code per brick.
pub const BRICKS_TENSOR: &str = "lipschitz.bricks";

/// Codes per factor of two of the `lipschitz_bricks` section: neighbouring codes differ by
/// 2^(1/16), about 4.4 %.
pub const BRICK_CODES_PER_OCTAVE: u32 = 16;

/// The code of a zero bound; every smaller code `q` is `max · 2^(−q / 16)`.
pub const BRICK_ZERO: u8 = 255;

/// The key of the safetensors metadata map that holds the nif JSON document.
pub const METADATA_KEY: &str = "nif";

/// The key of the safetensors metadata map that holds the file's checksum: eight lowercase hex
/// digits of the CRC-32 (IEEE, as zlib's `crc32`) of the [`METADATA_KEY`] document's bytes, then
/// of each tensor, in name order, its name's bytes and its data bytes ([`checksum`]). Files of
/// builds before it have none and load unchecked; a file whose checksum does not match is
/// refused as damaged. The header's shapes, dtypes and offsets are not hashed: loading checks
/// each against the document, and an offset that moves changes the data hashed.
pub const CHECKSUM_KEY: &str = "nif.crc32";

/// The file extension of weight files.
pub const EXTENSION: &str = "nif";

/// An allowance for the 8-byte length field plus the nif metadata document, used by
/// [`NifFile::bytes_estimate`] (typically 0.6–1 KiB with a short provenance).
pub const HEADER_ESTIMATE: usize = 1024;

/// An allowance for one tensor's entry in the safetensors header (name, dtype, shape, offsets:
/// about 60–90 bytes), used by [`NifFile::bytes_estimate`].
pub const TENSOR_HEADER_ESTIMATE: usize = 96;

/// How the weights are stored on disk. Inference always runs in f32.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// 4 bytes per parameter, bit-exact.
    #[default]
    F32,
    /// 2 bytes per parameter, rounded to nearest (relative error ≤ 2⁻¹¹ for normal values).
    F16,
}

impl Precision {
    /// Bytes per stored parameter.
    pub fn bytes(self) -> usize {
        match self {
            Self::F32 => 4,
            Self::F16 => 2,
        }
    }

    /// `v` as this precision stores it: itself for f32, rounded to the nearest f16 for f16 (±∞
    /// beyond f16's range, which writing refuses).
    pub fn round(self, v: f32) -> f32 {
        match self {
            Self::F32 => v,
            Self::F16 => f16::from_f32(v).to_f32(),
        }
    }

    fn dtype(self) -> Dtype {
        match self {
            Self::F32 => Dtype::F32,
            Self::F16 => Dtype::F16,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::F16 => "f16",
        }
    }
}

/// Which weight matrices are stored as b-bit indices into a per-matrix codebook (module docs,
/// "Quantised weights").
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quantisation {
    /// Bits per index, 1..=[`Self::MAX_BITS`]; a codebook holds at most 2^bits entries.
    pub bits: u32,
    /// The quantised layers by tensor prefix (`value.blocks.0.a`, `domain.hidden.1`).
    pub layers: Vec<String>,
}

impl Quantisation {
    /// The widest index this build writes and reads.
    pub const MAX_BITS: u32 = 12;

    /// NeurComp's choice at `bits`: every layer but the first and the last of each network
    /// (those, and every bias, stay at the file's float precision).
    pub fn hidden(bits: u32, value: Option<&ValueNetSpec>, domain: Option<&DomainNetSpec>) -> Self {
        let mut layers = Vec::new();
        let mut inner = |slots: Vec<LayerSlot>| {
            let n = slots.len();
            layers.extend(
                slots
                    .into_iter()
                    .enumerate()
                    .filter(|(i, _)| *i > 0 && *i + 1 < n)
                    .map(|(_, s)| s.prefix),
            );
        };
        if let Some(v) = value {
            inner(value_slots(v));
        }
        if let Some(d) = domain {
            inner(domain_slots(d));
        }
        Self { bits, layers }
    }

    /// The entries a codebook may hold: 2^bits.
    pub fn capacity(&self) -> usize {
        1usize << self.bits.min(Self::MAX_BITS)
    }

    /// Whether the layer with tensor prefix `prefix` is quantised.
    pub fn quantises(&self, prefix: &str) -> bool {
        self.layers.iter().any(|l| l == prefix)
    }

    /// Bytes of the bit-packed indices of `weights` weights.
    pub fn index_bytes(&self, weights: usize) -> usize {
        (weights * self.bits as usize).div_ceil(8)
    }

    fn validate(&self) -> std::result::Result<(), String> {
        if !(1..=Self::MAX_BITS).contains(&self.bits) {
            return Err(format!(
                "quantisation bits {} outside 1..={}",
                self.bits,
                Self::MAX_BITS
            ));
        }
        let mut seen = HashSet::new();
        if let Some(dup) = self.layers.iter().find(|l| !seen.insert(l.as_str())) {
            return Err(format!("quantisation names layer {dup} twice"));
        }
        Ok(())
    }
}

/// The tensor-name prefix (`value.first`, `value.blocks.0.a`, …) and layout of every layer of a
/// value network, in `flat_params` order: how [`Quantisation::layers`] names them.
pub fn value_layer_names(spec: &ValueNetSpec) -> Vec<(String, LayerLayout)> {
    value_slots(spec)
        .into_iter()
        .map(|s| (s.prefix, s.layer))
        .collect()
}

/// As [`value_layer_names`], for a domain network (`domain.hidden.0`, …, `domain.out`).
pub fn domain_layer_names(spec: &DomainNetSpec) -> Vec<(String, LayerLayout)> {
    domain_slots(spec)
        .into_iter()
        .map(|s| (s.prefix, s.layer))
        .collect()
}

/// Everything in a weight file that is not the scene itself.
#[derive(Clone, Debug, PartialEq)]
pub struct Metadata {
    /// Where the scene came from: source file, field name, sample count, `created_by`, … (a JSON
    /// object, free-form).
    pub provenance: serde_json::Value,
    /// A summary of the training run (a JSON object, free-form).
    pub training: serde_json::Value,
    /// Measured quality, e.g. `psnr_db` (a JSON object, free-form).
    pub metrics: serde_json::Value,
    /// How the float tensors (and codebooks) are stored.
    pub precision: Precision,
    /// Which weight matrices are stored as codebook indices (`None`: all as floats).
    pub quantisation: Option<Quantisation>,
}

impl Metadata {
    /// Metadata with the given precision, no quantisation, `provenance = {"created_by": "nif
    /// <version>"}` and empty `training` and `metrics`.
    pub fn new(precision: Precision) -> Self {
        Self {
            provenance: serde_json::json!({ "created_by": created_by() }),
            training: empty_object(),
            metrics: empty_object(),
            precision,
            quantisation: None,
        }
    }
}

impl Default for Metadata {
    fn default() -> Self {
        Self::new(Precision::F32)
    }
}

/// `"nif <version of nif-core>"`, the `created_by` of files this build writes.
pub fn created_by() -> String {
    format!("nif {}", env!("CARGO_PKG_VERSION"))
}

fn empty_object() -> serde_json::Value {
    serde_json::Value::Object(serde_json::Map::new())
}

/// A whole weight file: the scene and its metadata.
#[derive(Clone, Debug, PartialEq)]
pub struct NifFile {
    /// The compressed scene.
    pub scene: Scene,
    /// Provenance, training summary, metrics and storage precision.
    pub meta: Metadata,
}

/// The value role as the metadata document describes it.
#[derive(Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum ValueHeader {
    Neural(ValueNetSpec),
    Analytic { field: AnalyticValue },
}

/// The domain role as the metadata document describes it.
#[derive(Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum DomainHeader {
    Neural(DomainNetSpec),
    Analytic { sdf: AnalyticSdf },
}

/// [`Quantisation`] as the metadata document holds it: with the codebook size of each layer, in
/// the order of `layers`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct QuantisationDoc {
    bits: u32,
    layers: Vec<String>,
    codebook_sizes: Vec<usize>,
}

impl QuantisationDoc {
    fn validate(&self) -> std::result::Result<Quantisation, String> {
        let q = Quantisation {
            bits: self.bits,
            layers: self.layers.clone(),
        };
        q.validate()?;
        if self.codebook_sizes.len() != self.layers.len() {
            return Err(format!(
                "{} codebook sizes for {} layers",
                self.codebook_sizes.len(),
                self.layers.len()
            ));
        }
        if let Some(k) = self
            .codebook_sizes
            .iter()
            .find(|k| !(1..=q.capacity()).contains(*k))
        {
            return Err(format!(
                "a codebook of {k} entries; {} bits allow 1 to {}",
                q.bits,
                q.capacity()
            ));
        }
        Ok(q)
    }
}

/// The `lipschitz_bricks` section: bricks per axis and the largest bound, which the codes of
/// [`BRICKS_TENSOR`] are relative to.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BricksDoc {
    per_axis: u32,
    max: f32,
}

impl BricksDoc {
    fn validate(&self) -> std::result::Result<(), String> {
        if !(MIN_PER_AXIS..=MAX_PER_AXIS).contains(&self.per_axis) {
            return Err(format!(
                "per_axis {} outside {MIN_PER_AXIS}..={MAX_PER_AXIS}",
                self.per_axis
            ));
        }
        if !(self.max.is_finite() && self.max >= 0.0) {
            return Err(format!("max {} must be finite and ≥ 0", self.max));
        }
        Ok(())
    }

    /// The tensor shape the section claims: `[n, n, n]`.
    fn shape(&self) -> Vec<usize> {
        vec![self.per_axis as usize; 3]
    }
}

/// The bound that code `q` of a `lipschitz_bricks` section with largest bound `max` stands for:
/// `max · 2^(−q/16)` rounded up to f32 for `q` < [`BRICK_ZERO`], 0 for [`BRICK_ZERO`].
/// Computed in f64 from exact powers of two, so that every build decodes the same bounds.
pub fn decode_brick_bound(max: f32, q: u8) -> f32 {
    if q == BRICK_ZERO {
        return 0.0;
    }
    let per = BRICK_CODES_PER_OCTAVE;
    let (octaves, rest) = (u32::from(q) / per, u32::from(q) % per);
    let exact =
        f64::from(max) * (-f64::from(rest) / f64::from(per)).exp2() / f64::from(1u32 << octaves);
    let mut b = exact as f32;
    if f64::from(b) < exact {
        b = b.next_up();
    }
    b
}

/// The `lipschitz_bricks` encoding of `bounds` (finite, ≥ 0): the largest bound `max` and one code
/// per bound, the largest code whose [`decode_brick_bound`] is still ≥ the bound (rounded up:
/// a stored bound is never below the measured one).
pub fn encode_brick_bounds(bounds: &[f32]) -> (f32, Vec<u8>) {
    let max = bounds.iter().copied().fold(0.0f32, f32::max);
    let codes = bounds
        .iter()
        .map(|&b| {
            if b <= 0.0 || max <= 0.0 {
                return BRICK_ZERO;
            }
            // A first guess from the logarithm, then corrected so that it is exact.
            let guess = -f64::from(BRICK_CODES_PER_OCTAVE) * (f64::from(b) / f64::from(max)).log2();
            let mut q = guess.floor().clamp(0.0, f64::from(BRICK_ZERO - 1)) as u8;
            while q > 0 && decode_brick_bound(max, q) < b {
                q -= 1;
            }
            while q + 1 < BRICK_ZERO && decode_brick_bound(max, q + 1) >= b {
                q += 1;
            }
            q
        })
        .collect();
    (max, codes)
}

/// The bricks a `.nif` file stores for `b`: every bound rounded up to its code, what a scene
/// written with `b` and read back carries. Writing these again stores the same codes.
pub fn stored_bricks(b: &LipschitzBricks) -> Result<LipschitzBricks> {
    let (max, codes) = encode_brick_bounds(b.bounds());
    LipschitzBricks::new(
        b.per_axis(),
        codes.iter().map(|&q| decode_brick_bound(max, q)).collect(),
    )
}

/// Bytes the `lipschitz_bricks` section of `per_axis`³ bricks adds to a file: its codes, an
/// allowance for its tensor's header entry ([`TENSOR_HEADER_ESTIMATE`]) and 48 bytes for its
/// JSON.
pub fn bricks_bytes(per_axis: u32) -> usize {
    (per_axis as usize).pow(3) + TENSOR_HEADER_ESTIMATE + 48
}

/// The JSON document under the `"nif"` metadata key. Written with serde; read field by field by
/// [`parse_header`], so that every error names the field it is about.
#[derive(Serialize)]
struct Header {
    format_version: u32,
    value: ValueHeader,
    domain: DomainHeader,
    normalisation: Normalisation,
    iso: f32,
    lipschitz: f32,
    step_delta: f32,
    precision: Precision,
    #[serde(skip_serializing_if = "Option::is_none")]
    quantisation: Option<QuantisationDoc>,
    #[serde(skip_serializing_if = "Option::is_none")]
    lipschitz_bricks: Option<BricksDoc>,
    provenance: serde_json::Value,
    training: serde_json::Value,
    metrics: serde_json::Value,
}

/// The fields of a metadata document of format `version`, each removed from `map` as it is read,
/// every error naming the field.
struct Fields<'a, 'p> {
    map: serde_json::Map<String, serde_json::Value>,
    version: u32,
    bad: &'a Problem<'p>,
}

impl Fields<'_, '_> {
    /// A required field.
    fn take<T: serde::de::DeserializeOwned>(&mut self, key: &str) -> Result<T> {
        let v = self
            .map
            .remove(key)
            .ok_or_else(|| self.bad.err(format!("the metadata has no {key}")))?;
        serde_json::from_value(v).map_err(|e| self.bad.err(format!("metadata {key}: {e}")))
    }

    /// A free-form field: `{}` when absent, else a JSON object.
    fn free_form(&mut self, key: &str) -> Result<serde_json::Value> {
        match self.map.remove(key) {
            None => Ok(empty_object()),
            Some(v) if v.is_object() => Ok(v),
            Some(v) => Err(self
                .bad
                .err(format!("metadata {key} must be a JSON object, not {v}"))),
        }
    }

    /// The optional section `key` ([`OPTIONAL_SECTIONS`]) as a `T` that `validate` accepts; an
    /// error if the document's version predates it.
    fn section<T: serde::de::DeserializeOwned, U>(
        &mut self,
        key: &str,
        validate: impl FnOnce(&T) -> std::result::Result<U, String>,
    ) -> Result<Option<T>> {
        let (version, bad) = (self.version, self.bad);
        let since = OPTIONAL_SECTIONS
            .iter()
            .find(|(k, _)| *k == key)
            .map_or(FORMAT_VERSION, |(_, v)| *v);
        let v = match self.map.remove(key) {
            Some(_) if version < since => {
                return Err(bad.err(format!(
                    "metadata key \"{key}\" is not part of format_version {version} (it exists \
                     from version {since} on)"
                )));
            }
            None => return Ok(None),
            Some(v) => v,
        };
        let doc: T =
            serde_json::from_value(v).map_err(|e| bad.err(format!("metadata {key}: {e}")))?;
        validate(&doc).map_err(|e| bad.err(format!("metadata {key}: {e}")))?;
        Ok(Some(doc))
    }
}

/// Checks the format version, then reads each field of the metadata document, naming the field in
/// any error. Unknown keys are an error (a misspelt key must not be silently ignored); the
/// free-form `provenance`, `training` and `metrics` default to `{}` and must be objects.
fn parse_header(doc: serde_json::Value, bad: &Problem<'_>) -> Result<Header> {
    let serde_json::Value::Object(mut map) = doc else {
        return Err(bad.err(format!(
            "the \"{METADATA_KEY}\" metadata must be a JSON object, not {doc}"
        )));
    };
    let version = map
        .remove("format_version")
        .ok_or_else(|| bad.err("the metadata has no format_version"))?;
    let version = match version.as_u64().and_then(|v| u32::try_from(v).ok()) {
        Some(v) if READABLE_VERSIONS.contains(&v) => v,
        _ => {
            return Err(bad.err(format!(
                "format_version {version} is not supported; this build of nif reads versions \
                 {READABLE_VERSIONS:?} (a newer nif may read it)"
            )));
        }
    };
    let mut f = Fields { map, version, bad };
    let header = Header {
        format_version: version,
        value: f.take("value")?,
        domain: f.take("domain")?,
        normalisation: f.take("normalisation")?,
        iso: f.take("iso")?,
        lipschitz: f.take("lipschitz")?,
        step_delta: f.take("step_delta")?,
        precision: f.take("precision")?,
        quantisation: f.section("quantisation", QuantisationDoc::validate)?,
        lipschitz_bricks: f.section("lipschitz_bricks", BricksDoc::validate)?,
        provenance: f.free_form("provenance")?,
        training: f.free_form("training")?,
        metrics: f.free_form("metrics")?,
    };
    if let Some(key) = f.map.keys().next() {
        return Err(bad.err(format!(
            "unknown metadata key {key:?} (free-form data belongs in provenance, training or \
             metrics)"
        )));
    }
    Ok(header)
}

/// One layer's place in the file: its tensor-name prefix (`value.blocks.0.a`) and its layout.
struct LayerSlot {
    prefix: String,
    layer: LayerLayout,
}

impl LayerSlot {
    fn weight_name(&self) -> String {
        format!("{}.weight", self.prefix)
    }

    fn bias_name(&self) -> String {
        format!("{}.bias", self.prefix)
    }

    /// `[outputs, inputs]`: row-major weights.
    fn weight_shape(&self) -> Vec<usize> {
        vec![self.layer.outputs, self.layer.inputs]
    }
}

/// The tensors of a network's layers (`layers` in the order of its `flat_params`), named under
/// `net` (`value` or `domain`).
fn slots(net: &str, layers: Vec<LayerLayout>) -> Vec<LayerSlot> {
    layers
        .into_iter()
        .map(|layer| LayerSlot {
            prefix: format!("{net}.{}", layer.name.path()),
            layer,
        })
        .collect()
}

/// The value network's tensors, in the order of [`ValueNetSpec::layers`].
fn value_slots(spec: &ValueNetSpec) -> Vec<LayerSlot> {
    slots("value", spec.layers())
}

/// The domain network's tensors, in the order of [`DomainNetSpec::layers`].
fn domain_slots(spec: &DomainNetSpec) -> Vec<LayerSlot> {
    slots("domain", spec.layers())
}

/// A tensor ready to be serialised.
struct OwnedTensor {
    name: String,
    dtype: Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
}

fn encode_tensor(
    name: String,
    shape: Vec<usize>,
    values: &[f32],
    precision: Precision,
) -> Result<OwnedTensor> {
    if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::InvalidNetwork(format!(
            "tensor {name} holds a non-finite parameter {v} at index {i}; refusing to write it"
        )));
    }
    let data = match precision {
        Precision::F32 => values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        Precision::F16 => {
            let mut data = Vec::with_capacity(values.len() * 2);
            for (i, &v) in values.iter().enumerate() {
                let h = f16::from_f32(v);
                if !h.is_finite() {
                    return Err(Error::InvalidNetwork(format!(
                        "tensor {name}: parameter {v} at index {i} overflows f16 (largest is \
                         {}); store this network as f32",
                        f16::MAX
                    )));
                }
                data.extend_from_slice(&h.to_le_bytes());
            }
            data
        }
    };
    Ok(OwnedTensor {
        name,
        dtype: precision.dtype(),
        shape,
        data,
    })
}

/// The codebook (distinct values, ascending) of a quantised weight matrix, and its indices
/// appended to `packed` (bit-packed from a byte boundary). Fails when the weights hold more
/// distinct values than `q` allows, or a value `precision` cannot store exactly: the file would
/// not read back as the network written.
fn encode_quantised(
    slot: &LayerSlot,
    weight: &[f32],
    q: &Quantisation,
    precision: Precision,
    packed: &mut Vec<u8>,
) -> Result<Vec<f32>> {
    if let Some((i, v)) = weight.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::InvalidNetwork(format!(
            "tensor {} holds a non-finite parameter {v} at index {i}; refusing to write it",
            slot.weight_name()
        )));
    }
    let mut codebook: Vec<f32> = weight.to_vec();
    codebook.sort_unstable_by(f32::total_cmp);
    codebook.dedup_by(|a, b| a.to_bits() == b.to_bits());
    if codebook.len() > q.capacity() {
        return Err(Error::InvalidNetwork(format!(
            "layer {} holds {} distinct weights, more than a {}-bit codebook's {}: quantise the \
             network before writing it (nif_train::train::quantise)",
            slot.prefix,
            codebook.len(),
            q.bits,
            q.capacity()
        )));
    }
    if let Some(v) = codebook
        .iter()
        .find(|v| precision.round(**v).to_bits() != v.to_bits())
    {
        return Err(Error::InvalidNetwork(format!(
            "layer {}: codebook value {v} is not exact at {}; round the codebook to the file's \
             precision before writing",
            slot.prefix,
            precision.name()
        )));
    }
    let bits = q.bits as usize;
    let start = packed.len();
    packed.resize(start + q.index_bytes(weight.len()), 0);
    for (i, w) in weight.iter().enumerate() {
        // Present by construction; total_cmp orders exactly as the sort above.
        let index = codebook
            .binary_search_by(|c| c.total_cmp(w))
            .unwrap_or_default();
        for b in 0..bits {
            if index >> b & 1 == 1 {
                let j = i * bits + b;
                packed[start + j / 8] |= 1 << (j % 8);
            }
        }
    }
    Ok(codebook)
}

/// Checks a layer's weights and biases against its slot.
fn check_layer(slot: &LayerSlot, layer: &Dense) -> Result<()> {
    check_layer_shape(&slot.layer, layer, format_args!("layer {}", slot.prefix))
}

/// The tensor names of a network `net` (`value`, `domain`) stored with quantised layers: every
/// bias, every codebook and every index stream in one tensor each.
fn packed_names(net: &str) -> [String; 3] {
    [
        format!("{net}.biases"),
        format!("{net}.codebooks"),
        format!("{net}.indices"),
    ]
}

/// Encodes the tensors of network `net` (`slots` and `layers` in `flat_params` order) at
/// `meta`'s precision and quantisation. Without a quantised layer, a weight and a bias tensor per
/// layer; with one, a weight tensor per float layer and the three packed tensors
/// ([`packed_names`]), appending each quantised layer's codebook size to `codebook_sizes`.
fn encode_network(
    net: &str,
    slots: &[LayerSlot],
    layers: Vec<&Dense>,
    meta: &Metadata,
    codebook_sizes: &mut Vec<usize>,
    out: &mut Vec<OwnedTensor>,
) -> Result<()> {
    let (precision, quantisation) = (meta.precision, meta.quantisation.as_ref());
    let quantised = |slot: &LayerSlot| quantisation.filter(|q| q.quantises(&slot.prefix));
    let packed = slots.iter().any(|s| quantised(s).is_some());
    let (mut biases, mut codebooks, mut indices) = (Vec::new(), Vec::new(), Vec::new());
    for (slot, layer) in slots.iter().zip(layers) {
        check_layer(slot, layer)?;
        match quantised(slot) {
            Some(q) => {
                let cb = encode_quantised(slot, &layer.weight, q, precision, &mut indices)?;
                codebook_sizes.push(cb.len());
                codebooks.extend(cb);
            }
            None => out.push(encode_tensor(
                slot.weight_name(),
                slot.weight_shape(),
                &layer.weight,
                precision,
            )?),
        }
        if packed {
            biases.extend_from_slice(&layer.bias);
        } else {
            out.push(encode_tensor(
                slot.bias_name(),
                vec![slot.layer.outputs],
                &layer.bias,
                precision,
            )?);
        }
    }
    if packed {
        let [b, c, i] = packed_names(net);
        out.push(encode_tensor(b, vec![biases.len()], &biases, precision)?);
        out.push(encode_tensor(
            c,
            vec![codebooks.len()],
            &codebooks,
            precision,
        )?);
        out.push(OwnedTensor {
            name: i,
            dtype: Dtype::U8,
            shape: vec![indices.len()],
            data: indices,
        });
    }
    Ok(())
}

/// Builds `BadWeightFile` errors for one file.
struct Problem<'a> {
    path: &'a Path,
}

impl Problem<'_> {
    fn err(&self, problem: impl Into<String>) -> Error {
        Error::BadWeightFile {
            path: self.path.to_path_buf(),
            problem: problem.into(),
        }
    }
}

/// Reads and checks the tensors of one network.
struct TensorReader<'a, 'data> {
    tensors: &'a SafeTensors<'data>,
    precision: Precision,
    quantisation: Option<&'a Quantisation>,
    bad: &'a Problem<'a>,
}

impl TensorReader<'_, '_> {
    fn view(&self, name: &str, what: &str) -> Result<TensorView<'_>> {
        self.tensors.tensor(name).map_err(|_| {
            self.bad.err(format!(
                "missing tensor {name} (the metadata describes {what})"
            ))
        })
    }

    /// The values of a float tensor at the file's precision, checked finite; checked against
    /// `shape` too, where given, after the dtype (a wrong dtype explains a wrong size best).
    fn floats(
        &self,
        name: &str,
        view: &TensorView<'_>,
        shape: Option<(&[usize], &str)>,
    ) -> Result<Vec<f32>> {
        let dtype = view.dtype();
        if dtype != Dtype::F32 && dtype != Dtype::F16 {
            return Err(self.bad.err(format!(
                "tensor {name} has dtype {dtype}; nif weight files hold F32 or F16 only"
            )));
        }
        if dtype != self.precision.dtype() {
            return Err(self.bad.err(format!(
                "tensor {name} has dtype {dtype} but the metadata says precision \"{}\"",
                self.precision.name()
            )));
        }
        if let Some((shape, what)) = shape
            && view.shape() != shape
        {
            return Err(self.bad.err(format!(
                "tensor {name} has shape {:?}, expected {shape:?} for {what}",
                view.shape()
            )));
        }
        let data = view.data();
        let values: Vec<f32> = match dtype {
            Dtype::F16 => data
                .chunks_exact(2)
                .map(|b| f16::from_le_bytes([b[0], b[1]]).to_f32())
                .collect(),
            _ => data
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
        };
        let expected: usize = view.shape().iter().product();
        if values.len() != expected {
            // safetensors checks sizes against shapes; this guards the decoding above.
            return Err(self.bad.err(format!(
                "tensor {name} holds {} values, expected {expected}",
                values.len()
            )));
        }
        if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(self.bad.err(format!(
                "tensor {name} holds a non-finite weight {v} at flat index {i}"
            )));
        }
        Ok(values)
    }

    fn read(&self, name: &str, shape: &[usize], what: &str) -> Result<Vec<f32>> {
        let view = self.view(name, what)?;
        self.floats(name, &view, Some((shape, what)))
    }

    /// A quantised weight matrix of `slot`: its `k`-entry codebook `codebook` looked up at each
    /// index of the stream that starts at `indices[0]`.
    fn quantised(
        &self,
        slot: &LayerSlot,
        q: &Quantisation,
        codebook: &[f32],
        indices: &[u8],
        name: &str,
    ) -> Result<Vec<f32>> {
        let k = codebook.len();
        if let Some(i) = (1..k).find(|&i| codebook[i - 1].total_cmp(&codebook[i]).is_ge()) {
            return Err(self.bad.err(format!(
                "the codebook of layer {} is not strictly increasing at entry {i} ({} then {})",
                slot.prefix,
                codebook[i - 1],
                codebook[i]
            )));
        }
        let n = slot.layer.macs();
        let bits = q.bits as usize;
        let bit = |j: usize| usize::from(indices[j / 8] >> (j % 8) & 1);
        let mut weight = Vec::with_capacity(n);
        for i in 0..n {
            let index = (0..bits).fold(0, |acc, b| acc | bit(i * bits + b) << b);
            let Some(&w) = codebook.get(index) else {
                return Err(self.bad.err(format!(
                    "tensor {name}: index {index} of weight {i} of layer {} is past its \
                     {k}-entry codebook",
                    slot.prefix
                )));
            };
            weight.push(w);
        }
        if (n * bits..8 * q.index_bytes(n)).any(|j| bit(j) == 1) {
            return Err(self.bad.err(format!(
                "tensor {name}: the bits after the last index of layer {} must be zero",
                slot.prefix
            )));
        }
        Ok(weight)
    }

    /// The layers of network `net` and the names of the tensors that held them. `sizes` are the
    /// codebook sizes of its quantised layers, in order (from the metadata).
    fn network(
        &self,
        net: &str,
        slots: &[LayerSlot],
        sizes: &[usize],
        what: &str,
    ) -> Result<(Vec<Dense>, Vec<String>)> {
        let q = self
            .quantisation
            .filter(|q| slots.iter().any(|s| q.quantises(&s.prefix)));
        let mut names = Vec::new();
        let mut layers = Vec::with_capacity(slots.len());
        let Some(q) = q else {
            for slot in slots {
                let weight = self.read(&slot.weight_name(), &slot.weight_shape(), what)?;
                let bias = self.read(&slot.bias_name(), &[slot.layer.outputs], what)?;
                names.extend([slot.weight_name(), slot.bias_name()]);
                layers.push(Dense {
                    inputs: slot.layer.inputs,
                    outputs: slot.layer.outputs,
                    weight,
                    bias,
                });
            }
            return Ok((layers, names));
        };
        let [bn, cn, iname] = packed_names(net);
        let quantised: Vec<&LayerSlot> = slots.iter().filter(|s| q.quantises(&s.prefix)).collect();
        let total_bias: usize = slots.iter().map(|s| s.layer.outputs).sum();
        let biases = self.read(&bn, &[total_bias], what)?;
        let total_cb: usize = sizes.iter().sum();
        let codebooks = self.read(&cn, &[total_cb], what)?;
        let view = self.view(&iname, what)?;
        let total_idx: usize = quantised
            .iter()
            .map(|s| q.index_bytes(s.layer.macs()))
            .sum();
        if view.dtype() != Dtype::U8 || view.shape() != [total_idx] {
            return Err(self.bad.err(format!(
                "tensor {iname} is {} {:?}; the indices of {} quantised layers of {} bits are U8 \
                 [{total_idx}] for {what}",
                view.dtype(),
                view.shape(),
                quantised.len(),
                q.bits
            )));
        }
        let indices = view.data();
        names.extend([bn, cn, iname.clone()]);
        let (mut b0, mut c0, mut i0, mut sizes) = (0, 0, 0, sizes.iter());
        for slot in slots {
            let weight = if q.quantises(&slot.prefix) {
                let k = sizes.next().copied().unwrap_or(0);
                let n = q.index_bytes(slot.layer.macs());
                let w = self.quantised(
                    slot,
                    q,
                    &codebooks[c0..c0 + k],
                    &indices[i0..i0 + n],
                    &iname,
                )?;
                (c0, i0) = (c0 + k, i0 + n);
                w
            } else {
                names.push(slot.weight_name());
                self.read(&slot.weight_name(), &slot.weight_shape(), what)?
            };
            let out = slot.layer.outputs;
            layers.push(Dense {
                inputs: slot.layer.inputs,
                outputs: out,
                weight,
                bias: biases[b0..b0 + out].to_vec(),
            });
            b0 += out;
        }
        Ok((layers, names))
    }
}

/// The bricks of a `lipschitz_bricks` section (already validated: `per_axis` in range, `max`
/// finite and ≥ 0) from its tensor, checked: U8 `[n, n, n]`, and `max` the largest bound (a
/// code 0 somewhere, or every code [`BRICK_ZERO`] when `max` is 0).
fn read_bricks(
    tensors: &SafeTensors<'_>,
    doc: &BricksDoc,
    bad: &Problem<'_>,
) -> Result<LipschitzBricks> {
    let what = format!("{}³ Lipschitz bricks", doc.per_axis);
    let view = tensors.tensor(BRICKS_TENSOR).map_err(|_| {
        bad.err(format!(
            "missing tensor {BRICKS_TENSOR} (the metadata describes {what})"
        ))
    })?;
    if view.dtype() != Dtype::U8 || view.shape() != doc.shape() {
        return Err(bad.err(format!(
            "tensor {BRICKS_TENSOR} is {} {:?}; {what} are U8 {:?}",
            view.dtype(),
            view.shape(),
            doc.shape()
        )));
    }
    let codes = view.data();
    let smallest = codes.iter().copied().min().unwrap_or(BRICK_ZERO);
    if doc.max > 0.0 && smallest != 0 {
        return Err(bad.err(format!(
            "tensor {BRICKS_TENSOR}: no brick has code 0, so the largest bound is not the \
             section's max {} (smallest code {smallest})",
            doc.max
        )));
    }
    if doc.max == 0.0 && smallest != BRICK_ZERO {
        return Err(bad.err(format!(
            "tensor {BRICKS_TENSOR}: code {smallest} with max 0; every bound of a section with max \
             0 has code {BRICK_ZERO}"
        )));
    }
    let bounds = codes
        .iter()
        .map(|&q| decode_brick_bound(doc.max, q))
        .collect();
    LipschitzBricks::new(doc.per_axis, bounds)
        .map_err(|e| bad.err(format!("metadata lipschitz_bricks: {e}")))
}

/// Turns a safetensors parse error into a message that says what is wrong with the file.
fn describe_container_error(bytes: &[u8], e: &SafeTensorError) -> String {
    // A file of another kind given as a .nif: say what it looks like.
    let looks_like = [
        (&b"\x89PNG"[..], "a PNG image"),
        (b"v/1\x01", "an OpenEXR image"),
        (b"\x93NUMPY", "a NumPy .npy array"),
        (b"<?xml", "an XML file (a VTK dataset?)"),
        (b"<VTKFile", "a VTK XML dataset"),
        (b"# vtk", "a legacy VTK file"),
        (b"NIFCKPT", "a nif training checkpoint"),
    ]
    .into_iter()
    .find(|(magic, _)| bytes.starts_with(magic));
    if let Some((_, kind)) = looks_like {
        return format!("not a .nif file: it looks like {kind}");
    }
    // (A .nif's first 8 bytes are its header's length, whose high bytes are 0: text has none.)
    if matches!(bytes.first(), Some(b'{' | b'[')) && !bytes.iter().take(8).any(|&b| b == 0) {
        return "not a .nif file: it looks like JSON text".into();
    }
    let header_len = bytes
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .map(u64::from_le_bytes);
    match (e, header_len) {
        (SafeTensorError::HeaderTooSmall, _) => format!(
            "the file is {} bytes long, too short to be a safetensors file (truncated?)",
            bytes.len()
        ),
        (SafeTensorError::HeaderTooLarge, Some(n)) => format!(
            "not a safetensors file: its first 8 bytes give a header length of {n} bytes, \
             beyond the 100 MB safetensors allows"
        ),
        (SafeTensorError::InvalidHeaderLength, Some(n)) => format!(
            "the header should be {n} bytes but the file holds only {} after the length field: \
             truncated, or not a safetensors file",
            bytes.len().saturating_sub(8)
        ),
        (SafeTensorError::InvalidHeader(_), _) => {
            "not a safetensors file: the header is not UTF-8 JSON".into()
        }
        (SafeTensorError::InvalidHeaderDeserialization(err), _) => {
            format!("not a safetensors file: the header is not valid safetensors JSON ({err})")
        }
        (SafeTensorError::MetadataIncompleteBuffer, _) => format!(
            "the tensor data is incomplete or has trailing bytes: the file is {} bytes, which \
             does not match what its header describes (truncated?)",
            bytes.len()
        ),
        (other, _) => format!("not a valid safetensors file: {other}"),
    }
}

/// The version a file of `scene` is written at: [`BASE_WRITE_VERSION`], or the version of the
/// newest shape its analytic domain is made of ([`SHAPES_SINCE`]).
pub fn write_version(scene: &Scene) -> u32 {
    fn kinds(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => {
                if let Some(serde_json::Value::String(k)) = m.get("kind") {
                    out.push(k.clone());
                }
                m.values().for_each(|v| kinds(v, out));
            }
            serde_json::Value::Array(a) => a.iter().for_each(|v| kinds(v, out)),
            _ => {}
        }
    }
    let DomainSdf::Analytic(sdf) = &scene.domain else {
        return BASE_WRITE_VERSION;
    };
    let mut found = Vec::new();
    // An analytic SDF always serialises (plain numbers and nested shapes).
    if let Ok(doc) = serde_json::to_value(sdf) {
        kinds(&doc, &mut found);
    }
    SHAPES_SINCE
        .iter()
        .filter(|(k, _)| found.iter().any(|f| f == k))
        .map(|&(_, v)| v)
        .fold(BASE_WRITE_VERSION, u32::max)
}

/// `bytes`, a safetensors file, with its header's JSON objects in key order. safetensors writes
/// the metadata map in a `HashMap`'s order, which differs from run to run once it holds two keys
/// ([`METADATA_KEY`] and [`CHECKSUM_KEY`]); sorted, the same scene is always the same bytes. The
/// header holds strings and integers only, so nothing changes but the order (and the padding,
/// spaces to a multiple of 8 bytes, as safetensors pads).
fn canonical_header(bytes: Vec<u8>) -> Result<Vec<u8>> {
    let fail =
        |what: &str| Error::InvalidNetwork(format!("cannot lay out the file's header: {what}"));
    let n = bytes
        .get(..8)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map(u64::from_le_bytes)
        .and_then(|n| usize::try_from(n).ok())
        .filter(|&n| bytes.len() >= 8 + n)
        .ok_or_else(|| fail("no header"))?;
    let mut header: serde_json::Value =
        serde_json::from_slice(&bytes[8..8 + n]).map_err(|e| fail(&e.to_string()))?;
    header.sort_all_objects();
    let mut json = serde_json::to_vec(&header).map_err(|e| fail(&e.to_string()))?;
    json.resize(json.len().next_multiple_of(8), b' ');
    let mut out = Vec::with_capacity(8 + json.len() + bytes.len() - 8 - n);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&bytes[8 + n..]);
    Ok(out)
}

/// The checksum of [`CHECKSUM_KEY`]: the CRC-32 of the document `json`, then of each tensor
/// in name order, its name, then its data. `tensors` may come in any order.
pub fn checksum<'a>(json: &str, tensors: impl IntoIterator<Item = (&'a str, &'a [u8])>) -> u32 {
    let mut tensors: Vec<(&str, &[u8])> = tensors.into_iter().collect();
    tensors.sort_unstable_by_key(|(name, _)| *name);
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(json.as_bytes());
    for (name, data) in tensors {
        hasher.update(name.as_bytes());
        hasher.update(data);
    }
    hasher.finalize()
}

/// The checksum a weight file stores ([`CHECKSUM_KEY`]), as stored: `None` for a file written
/// before nif stored one, or bytes that are not a safetensors file. Loading the file
/// ([`NifFile::from_bytes`]) is what verifies it.
pub fn stored_checksum(bytes: &[u8]) -> Option<String> {
    let (_, meta) = SafeTensors::read_metadata(bytes).ok()?;
    meta.metadata().as_ref()?.get(CHECKSUM_KEY).cloned()
}

/// Checks a file's [`CHECKSUM_KEY`], when it has one, against its document and tensors.
fn verify_checksum(
    stored: Option<&String>,
    json: &str,
    tensors: &SafeTensors<'_>,
    bad: &Problem<'_>,
) -> Result<()> {
    let Some(stored) = stored else {
        return Ok(());
    };
    let parsed = (stored.len() == 8 && stored.bytes().all(|b| b.is_ascii_hexdigit()))
        .then(|| u32::from_str_radix(stored, 16).ok())
        .flatten();
    let Some(stored_sum) = parsed else {
        return Err(bad.err(format!(
            "damaged: its \"{CHECKSUM_KEY}\" metadata is {stored:?}, not eight hex digits"
        )));
    };
    let views = tensors.tensors();
    let computed = checksum(
        json,
        views
            .iter()
            .map(|(name, view)| (name.as_str(), view.data())),
    );
    if computed != stored_sum {
        return Err(bad.err(format!(
            "damaged: its contents do not match the checksum nif stored when it wrote the file \
             (stored {stored_sum:08x}, computed {computed:08x}), so it was changed since; restore \
             a copy or compress the data again (a file edited on purpose loads once its \
             \"{CHECKSUM_KEY}\" metadata key is removed or recomputed)"
        )));
    }
    Ok(())
}

impl NifFile {
    /// A file for `scene` with default metadata at `precision`.
    pub fn new(scene: Scene, precision: Precision) -> Self {
        Self {
            scene,
            meta: Metadata::new(precision),
        }
    }

    /// Serialises the scene and metadata, storing weights at `self.meta.precision` and the layers
    /// of `self.meta.quantisation` as codebooks and indices. Fails (rather than writing a file
    /// that would not load) on an invalid scene, a non-finite weight, a weight that overflows f16,
    /// a quantised layer with more distinct weights than its codebook holds (or one that names no
    /// layer), or free-form metadata that is not a JSON object.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let scene = &self.scene;
        // Shapes first; the rest of `Scene::validate` runs once the tensors are encoded, so a
        // non-finite weight is reported by its tensor name.
        if let ValueField::Net(n) = &scene.value {
            n.spec.validate()?;
        }
        if let DomainSdf::Net(n) = &scene.domain {
            n.spec.validate()?;
        }
        let precision = self.meta.precision;
        let quantisation = self.meta.quantisation.as_ref();
        if let Some(q) = quantisation {
            q.validate().map_err(Error::InvalidNetwork)?;
            let (v, d) = specs(scene);
            check_quantised_layers(q, v, d).map_err(Error::InvalidNetwork)?;
        }
        for (key, v) in [
            ("provenance", &self.meta.provenance),
            ("training", &self.meta.training),
            ("metrics", &self.meta.metrics),
        ] {
            if !v.is_object() {
                return Err(Error::InvalidScene(format!(
                    "weight-file metadata {key} must be a JSON object, not {v}"
                )));
            }
        }
        let mut tensors = Vec::new();
        let mut sizes = Vec::new();
        let mut encode = |net: &str, slots: Vec<LayerSlot>, layers: Vec<&Dense>| {
            check_layer_count(&slots, layers.len(), net)?;
            encode_network(net, &slots, layers, &self.meta, &mut sizes, &mut tensors)
        };
        let value = match &scene.value {
            ValueField::Analytic(field) => ValueHeader::Analytic {
                field: field.clone(),
            },
            ValueField::Net(net) => {
                encode("value", value_slots(&net.spec), net.layers().collect())?;
                ValueHeader::Neural(net.spec)
            }
        };
        let domain = match &scene.domain {
            DomainSdf::Analytic(sdf) => DomainHeader::Analytic { sdf: sdf.clone() },
            DomainSdf::Net(net) => {
                encode("domain", domain_slots(&net.spec), net.layers().collect())?;
                DomainHeader::Neural(net.spec)
            }
        };
        scene.validate()?;
        let lipschitz_bricks = scene.bricks.as_ref().map(|b| {
            let (max, codes) = encode_brick_bounds(b.bounds());
            let doc = BricksDoc {
                per_axis: b.per_axis(),
                max,
            };
            tensors.push(OwnedTensor {
                name: BRICKS_TENSOR.into(),
                dtype: Dtype::U8,
                shape: doc.shape(),
                data: codes,
            });
            doc
        });
        let header = Header {
            format_version: write_version(scene),
            value,
            domain,
            normalisation: scene.norm,
            iso: scene.iso,
            lipschitz: scene.lipschitz,
            step_delta: scene.step_delta,
            precision,
            quantisation: quantisation.map(|q| QuantisationDoc {
                bits: q.bits,
                layers: q.layers.clone(),
                codebook_sizes: sizes,
            }),
            lipschitz_bricks,
            provenance: self.meta.provenance.clone(),
            training: self.meta.training.clone(),
            metrics: self.meta.metrics.clone(),
        };
        let json = serde_json::to_string(&header)
            .map_err(|e| Error::InvalidScene(format!("cannot encode weight-file metadata: {e}")))?;
        let views = tensors
            .iter()
            .map(|t| {
                TensorView::new(t.dtype, t.shape.clone(), &t.data).map(|v| (t.name.as_str(), v))
            })
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|e| Error::InvalidNetwork(format!("cannot lay out tensors: {e}")))?;
        let sum = checksum(
            &json,
            tensors.iter().map(|t| (t.name.as_str(), t.data.as_slice())),
        );
        let info = HashMap::from([
            (METADATA_KEY.to_string(), json),
            (CHECKSUM_KEY.to_string(), format!("{sum:08x}")),
        ]);
        let bytes = safetensors::serialize(views, Some(info))
            .map_err(|e| Error::InvalidNetwork(format!("cannot serialise tensors: {e}")))?;
        canonical_header(bytes)
    }

    /// Parses and validates a weight file held in memory. `path` is used only in error messages
    /// (pass `Path::new("<memory>")` when there is none). Never panics: every problem is an
    /// [`Error::BadWeightFile`] that names it.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self> {
        let bad = Problem { path };
        let tensors = SafeTensors::deserialize(bytes)
            .map_err(|e| bad.err(describe_container_error(bytes, &e)))?;
        let (_, st_meta) = SafeTensors::read_metadata(bytes)
            .map_err(|e| bad.err(describe_container_error(bytes, &e)))?;
        let json = st_meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get(METADATA_KEY))
            .ok_or_else(|| {
                let keys: Vec<&String> = st_meta
                    .metadata()
                    .as_ref()
                    .map(|m| m.keys().collect())
                    .unwrap_or_default();
                bad.err(format!(
                    "a safetensors file, but not a nif weight file: its metadata has no \
                     \"{METADATA_KEY}\" key (keys found: {keys:?})"
                ))
            })?;
        // A damaged file is named as such before any of its parts is parsed.
        let stored = st_meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get(CHECKSUM_KEY));
        verify_checksum(stored, json, &tensors, &bad)?;
        let doc: serde_json::Value = serde_json::from_str(json).map_err(|e| {
            bad.err(format!(
                "the \"{METADATA_KEY}\" metadata is not valid JSON: {e}"
            ))
        })?;
        let header = parse_header(doc, &bad)?;

        // Check the architectures before reading tensors, so a silly spec is reported as such
        // and nothing is allocated from it.
        let quantisation = header
            .quantisation
            .as_ref()
            .map(QuantisationDoc::validate)
            .transpose()
            .map_err(|e| bad.err(format!("metadata quantisation: {e}")))?;
        if let Some(q) = &quantisation {
            let v = match &header.value {
                ValueHeader::Neural(s) => Some(s),
                ValueHeader::Analytic { .. } => None,
            };
            let d = match &header.domain {
                DomainHeader::Neural(s) => Some(s),
                DomainHeader::Analytic { .. } => None,
            };
            check_quantised_layers(q, v, d)
                .map_err(|e| bad.err(format!("metadata quantisation: {e}")))?;
        }
        let mut expected: HashSet<String> = HashSet::new();
        let reader = TensorReader {
            tensors: &tensors,
            precision: header.precision,
            quantisation: quantisation.as_ref(),
            bad: &bad,
        };
        // Codebook sizes follow `layers`, which lists the value network's layers first.
        let sizes = header
            .quantisation
            .as_ref()
            .map_or(&[][..], |q| &q.codebook_sizes[..]);
        let value_quantised = match (&header.value, &quantisation) {
            (ValueHeader::Neural(spec), Some(q)) => value_slots(spec)
                .iter()
                .filter(|s| q.quantises(&s.prefix))
                .count(),
            _ => 0,
        };
        let (value_sizes, domain_sizes) = sizes.split_at(value_quantised.min(sizes.len()));
        let in_net = |net: &str, e: Error| bad.err(format!("{net} network: {e}"));
        let mut read = |net: &str, slots: Vec<LayerSlot>, sizes: &[usize], what: String| {
            let (layers, names) = reader.network(net, &slots, sizes, &what)?;
            expected.extend(names);
            Ok::<_, Error>(layers)
        };
        let value = match header.value {
            ValueHeader::Analytic { field } => ValueField::Analytic(field),
            ValueHeader::Neural(spec) => {
                spec.validate().map_err(|e| in_net("value", e))?;
                let what = format!(
                    "a value network of width {}, {} blocks, {} inputs",
                    spec.width,
                    spec.blocks,
                    spec.inputs()
                );
                let layers = read("value", value_slots(&spec), value_sizes, what)?;
                ValueField::Net(
                    ValueNet::from_layers(spec, layers).map_err(|e| in_net("value", e))?,
                )
            }
        };
        let domain = match header.domain {
            DomainHeader::Analytic { sdf } => DomainSdf::Analytic(sdf),
            DomainHeader::Neural(spec) => {
                spec.validate().map_err(|e| in_net("domain", e))?;
                let what = format!(
                    "a domain network of {} hidden layers of width {}",
                    spec.hidden_layers, spec.width
                );
                let layers = read("domain", domain_slots(&spec), domain_sizes, what)?;
                DomainSdf::Net(
                    DomainNet::from_layers(spec, layers).map_err(|e| in_net("domain", e))?,
                )
            }
        };
        let bricks = match &header.lipschitz_bricks {
            None => None,
            Some(doc) => {
                expected.insert(BRICKS_TENSOR.into());
                Some(read_bricks(&tensors, doc, &bad)?)
            }
        };
        let mut unexpected: Vec<&str> = tensors
            .names()
            .into_iter()
            .filter(|n| !expected.contains(*n))
            .collect();
        unexpected.sort_unstable();
        if let Some(name) = unexpected.first() {
            return Err(bad.err(format!(
                "unexpected tensor {name} ({} tensor(s) in all that the metadata's \
                 architectures do not name: {unexpected:?})",
                unexpected.len()
            )));
        }

        let scene = Scene {
            value,
            domain,
            norm: header.normalisation,
            iso: header.iso,
            lipschitz: header.lipschitz,
            step_delta: header.step_delta,
            bricks,
        };
        scene
            .validate()
            .map_err(|e| bad.err(format!("the scene it describes is unusable: {e}")))?;
        Ok(Self {
            scene,
            meta: Metadata {
                provenance: header.provenance,
                training: header.training,
                metrics: header.metrics,
                precision: header.precision,
                quantisation,
            },
        })
    }

    /// Writes the file atomically ([`crate::files::write_atomically`]): the bytes go to a
    /// temporary file in `path`'s directory, which is flushed to disk and then renamed over
    /// `path`. A failure at any point leaves `path` as it was (absent or the old file) and no
    /// temporary file behind. A new file gets mode `0666` less the umask, a replaced one keeps
    /// its mode.
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes()?;
        crate::files::write_atomically(path, &bytes).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            error: source,
        })
    }

    /// Reads and validates a weight file (see [`Self::from_bytes`]).
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            error: source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Parameters of the value and the domain network; 0 for an analytic role.
    pub fn parameters(&self) -> (usize, usize) {
        let v = match &self.scene.value {
            ValueField::Net(n) => n.parameters(),
            ValueField::Analytic(_) => 0,
        };
        let d = match &self.scene.domain {
            DomainSdf::Net(n) => n.parameters(),
            DomainSdf::Analytic(_) => 0,
        };
        (v, d)
    }

    /// An estimate of the file's size in bytes before it is written, for sizing networks to a
    /// byte budget: [`tensor_bytes`] of each network, [`TENSOR_HEADER_ESTIMATE`] per tensor,
    /// [`HEADER_ESTIMATE`] for the metadata document (`None` = an analytic role) and
    /// [`bricks_bytes`] for `bricks` Lipschitz bricks per axis (`None`: no bricks). It errs high
    /// by up to a few hundred bytes unless the free-form metadata is large; the exact size is
    /// `to_bytes()?.len()`.
    pub fn bytes_estimate(
        value: Option<&ValueNetSpec>,
        domain: Option<&DomainNetSpec>,
        precision: Precision,
        quantisation: Option<&Quantisation>,
        bricks: Option<u32>,
    ) -> usize {
        let layers: Vec<(String, LayerLayout)> = value
            .map(value_layer_names)
            .into_iter()
            .chain(domain.map(domain_layer_names))
            .flatten()
            .collect();
        let (bytes, tensors) = tensor_bytes(&layers, precision, quantisation);
        bytes + tensors * TENSOR_HEADER_ESTIMATE + HEADER_ESTIMATE + bricks.map_or(0, bricks_bytes)
    }

    /// The bytes of the tensor data (no headers) of the value and the domain network as this
    /// file stores them; 0 for an analytic role.
    pub fn tensor_bytes(&self) -> Result<(usize, usize)> {
        let mut tensors = Vec::new();
        let mut bytes = |net: &str, slots: Vec<LayerSlot>, layers: Vec<&Dense>| -> Result<usize> {
            tensors.clear();
            encode_network(
                net,
                &slots,
                layers,
                &self.meta,
                &mut Vec::new(),
                &mut tensors,
            )?;
            Ok(tensors.iter().map(|t| t.data.len()).sum())
        };
        let v = match &self.scene.value {
            ValueField::Net(n) => bytes("value", value_slots(&n.spec), n.layers().collect())?,
            ValueField::Analytic(_) => 0,
        };
        let d = match &self.scene.domain {
            DomainSdf::Net(n) => bytes("domain", domain_slots(&n.spec), n.layers().collect())?,
            DomainSdf::Analytic(_) => 0,
        };
        Ok((v, d))
    }
}

/// The bytes of the tensor data of `layers` (names and layouts, as [`value_layer_names`] gives
/// them, one network or both) at `precision` with `quantisation`, and how many tensors hold them.
/// Exact for float tensors and indices; a codebook is counted full (2^b entries, or one per weight
/// where that is fewer), so the count errs high where k-means leaves entries unused.
pub fn tensor_bytes(
    layers: &[(String, LayerLayout)],
    precision: Precision,
    quantisation: Option<&Quantisation>,
) -> (usize, usize) {
    let quantised = |name: &str| quantisation.filter(|q| q.quantises(name));
    let (mut bytes, mut tensors) = (0, 0);
    for net in ["value", "domain"] {
        let mine: Vec<_> = layers
            .iter()
            .filter(|(name, _)| name.split('.').next() == Some(net))
            .collect();
        let packed = mine.iter().any(|(name, _)| quantised(name).is_some());
        for (name, l) in &mine {
            let w = l.macs();
            bytes += l.outputs * precision.bytes();
            match quantised(name) {
                Some(q) => bytes += q.index_bytes(w) + q.capacity().min(w) * precision.bytes(),
                None => {
                    bytes += w * precision.bytes();
                    tensors += 1;
                }
            }
            tensors += usize::from(!packed);
        }
        tensors += if packed { 3 } else { 0 };
    }
    (bytes, tensors)
}

/// Every layer `q` names must be a layer of one of the networks.
fn check_quantised_layers(
    q: &Quantisation,
    value: Option<&ValueNetSpec>,
    domain: Option<&DomainNetSpec>,
) -> std::result::Result<(), String> {
    let known: Vec<String> = value
        .map(value_slots)
        .into_iter()
        .chain(domain.map(domain_slots))
        .flatten()
        .map(|s| s.prefix)
        .collect();
    if let Some(l) = q.layers.iter().find(|l| !known.contains(l)) {
        return Err(format!(
            "layer {l} is quantised but the networks have no such layer (they have {known:?})"
        ));
    }
    // In file order, which the codebook sizes and the packed tensors follow.
    let order: Vec<&String> = known.iter().filter(|k| q.layers.contains(k)).collect();
    if order.iter().zip(&q.layers).any(|(a, b)| *a != b) {
        return Err(format!(
            "the quantised layers must be listed in the networks' order: {order:?}"
        ));
    }
    Ok(())
}

/// The specs of a scene's networks (`None` = analytic).
fn specs(scene: &Scene) -> (Option<&ValueNetSpec>, Option<&DomainNetSpec>) {
    let v = match &scene.value {
        ValueField::Net(n) => Some(&n.spec),
        ValueField::Analytic(_) => None,
    };
    let d = match &scene.domain {
        DomainSdf::Net(n) => Some(&n.spec),
        DomainSdf::Analytic(_) => None,
    };
    (v, d)
}

fn check_layer_count(slots: &[LayerSlot], layers: usize, what: &str) -> Result<()> {
    if slots.len() == layers {
        Ok(())
    } else {
        Err(Error::InvalidNetwork(format!(
            "the {what} network has {layers} layers but its spec describes {}",
            slots.len()
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::DEFAULT_OMEGA0;

    fn neural_scene() -> Scene {
        let spec = ValueNetSpec {
            fourier: 3,
            width: 9,
            blocks: 2,
            omega0: DEFAULT_OMEGA0,
        };
        let mut value = ValueNet::init(spec, 7).unwrap();
        // Non-zero biases, so a bias that is dropped or misplaced shows up.
        for (i, l) in value.layers_mut().enumerate() {
            for (j, b) in l.bias.iter_mut().enumerate() {
                *b = 0.01 * (i as f32 + 1.0) - 0.003 * j as f32;
            }
        }
        let mut domain = DomainNet::init(
            DomainNetSpec {
                hidden_layers: 3,
                width: 7,
            },
            11,
        )
        .unwrap();
        for l in domain.layers_mut() {
            l.bias.iter_mut().for_each(|b| *b = -0.125);
        }
        Scene {
            value: ValueField::Net(value),
            domain: DomainSdf::Net(domain),
            norm: Normalisation {
                centre: [0.5, -1.25, 3.0],
                radius: 2.5,
                vmin: -3.0,
                vmax: 7.5,
            },
            iso: 0.3,
            lipschitz: 12.75,
            step_delta: 0.0123,
            bricks: None,
        }
    }

    fn neural_file(precision: Precision) -> NifFile {
        let mut f = NifFile::new(neural_scene(), precision);
        f.meta.provenance["source"] = "synthetic".into();
        f.meta.provenance["samples"] = 4096.into();
        f.meta.training = serde_json::json!({ "steps": 100, "loss": [0.5, 0.25] });
        f.meta.metrics = serde_json::json!({ "psnr_db": 41.5 });
        f
    }

    fn mem() -> &'static Path {
        Path::new("<memory>")
    }

    /// The problem text of a `BadWeightFile` error; panics (the test fails) on anything else.
    fn problem(r: Result<NifFile>) -> String {
        match r {
            Err(Error::BadWeightFile { problem, .. }) => problem,
            Err(e) => panic!("expected BadWeightFile, got {e:?}"),
            Ok(_) => panic!("a bad file loaded"),
        }
    }

    type RawTensor = (String, Dtype, Vec<usize>, Vec<u8>);

    /// Decomposes a safetensors file into its tensors and metadata map, less its checksum
    /// ([`CHECKSUM_KEY`]): what these tests edit and [`assemble`] again is a file edited by
    /// hand whose checksum was removed, which loads unchecked, as files written before it do.
    fn explode(bytes: &[u8]) -> (Vec<RawTensor>, HashMap<String, String>) {
        let (tensors, mut meta) = explode_checked(bytes);
        meta.remove(CHECKSUM_KEY);
        (tensors, meta)
    }

    /// [`explode`], keeping the checksum.
    fn explode_checked(bytes: &[u8]) -> (Vec<RawTensor>, HashMap<String, String>) {
        let st = SafeTensors::deserialize(bytes).unwrap();
        let (_, meta) = SafeTensors::read_metadata(bytes).unwrap();
        let tensors = st
            .tensors()
            .into_iter()
            .map(|(n, v)| (n, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
            .collect();
        (tensors, meta.metadata().clone().unwrap_or_default())
    }

    fn assemble(tensors: &[RawTensor], meta: HashMap<String, String>) -> Vec<u8> {
        let views: Vec<_> = tensors
            .iter()
            .map(|(n, d, s, b)| (n.as_str(), TensorView::new(*d, s.clone(), b).unwrap()))
            .collect();
        safetensors::serialize(views, Some(meta)).unwrap()
    }

    /// The file `bytes` with its tensors and metadata document edited.
    fn edited_bytes(
        bytes: &[u8],
        edit_tensors: impl FnOnce(&mut Vec<RawTensor>),
        edit_doc: impl FnOnce(&mut serde_json::Value),
    ) -> Vec<u8> {
        let (mut tensors, mut meta) = explode(bytes);
        edit_tensors(&mut tensors);
        let mut doc: serde_json::Value = serde_json::from_str(&meta[METADATA_KEY]).unwrap();
        edit_doc(&mut doc);
        meta.insert(METADATA_KEY.into(), doc.to_string());
        assemble(&tensors, meta)
    }

    /// A good neural file with its tensors and metadata document edited.
    fn edited(
        edit_tensors: impl FnOnce(&mut Vec<RawTensor>),
        edit_doc: impl FnOnce(&mut serde_json::Value),
    ) -> Vec<u8> {
        let bytes = neural_file(Precision::F32).to_bytes().unwrap();
        edited_bytes(&bytes, edit_tensors, edit_doc)
    }

    /// A document edit that removes the key `key`.
    fn without(key: &str) -> impl FnOnce(&mut serde_json::Value) + '_ {
        move |d| {
            d.as_object_mut().unwrap().remove(key);
        }
    }

    fn tensor_mut<'a>(tensors: &'a mut [RawTensor], name: &str) -> &'a mut RawTensor {
        tensors.iter_mut().find(|t| t.0 == name).unwrap()
    }

    #[test]
    fn f32_round_trip_is_bit_exact() {
        let f = neural_file(Precision::F32);
        let bytes = f.to_bytes().unwrap();
        let g = NifFile::from_bytes(&bytes, mem()).unwrap();
        // Every scene field, then the weights bit for bit (PartialEq on f32 would let −0 = +0).
        assert_eq!(g, f);
        let (ValueField::Net(a), ValueField::Net(b)) = (&f.scene.value, &g.scene.value) else {
            panic!("value network lost");
        };
        let bits = |v: Vec<f32>| v.into_iter().map(f32::to_bits).collect::<Vec<_>>();
        assert_eq!(bits(a.flat_params()), bits(b.flat_params()));
        let (DomainSdf::Net(a), DomainSdf::Net(b)) = (&f.scene.domain, &g.scene.domain) else {
            panic!("domain network lost");
        };
        assert_eq!(bits(a.flat_params()), bits(b.flat_params()));
        assert_eq!(g.scene.norm, f.scene.norm);
        assert_eq!(g.scene.iso.to_bits(), f.scene.iso.to_bits());
        assert_eq!(g.scene.lipschitz.to_bits(), f.scene.lipschitz.to_bits());
        assert_eq!(g.scene.step_delta.to_bits(), f.scene.step_delta.to_bits());
        assert_eq!(g.meta.metrics["psnr_db"], 41.5);
        assert_eq!(g.meta.provenance["created_by"], created_by());
        // The loaded networks evaluate identically.
        let p = [0.1, -0.2, 0.3];
        assert_eq!(g.scene.value_at(p.into()), f.scene.value_at(p.into()));
        assert_eq!(g.scene.sdf_at(p.into()), f.scene.sdf_at(p.into()));
        // Serialising again gives the same bytes.
        assert_eq!(g.to_bytes().unwrap(), bytes);
    }

    #[test]
    fn f16_round_trip_is_within_f16_precision_and_half_the_size() {
        let f32_bytes = neural_file(Precision::F32).to_bytes().unwrap();
        let f = neural_file(Precision::F16);
        let bytes = f.to_bytes().unwrap();
        let g = NifFile::from_bytes(&bytes, mem()).unwrap();
        assert_eq!(g.meta.precision, Precision::F16);
        let (vp, dp) = f.parameters();
        // Two bytes saved per parameter; the headers differ only in a few offset digits.
        let saved = f32_bytes.len() as i64 - bytes.len() as i64;
        assert!(
            (saved - 2 * (vp + dp) as i64).abs() <= 64,
            "saved {saved} bytes"
        );
        let (ValueField::Net(a), ValueField::Net(b)) = (&f.scene.value, &g.scene.value) else {
            panic!("value network lost");
        };
        let (DomainSdf::Net(c), DomainSdf::Net(d)) = (&f.scene.domain, &g.scene.domain) else {
            panic!("domain network lost");
        };
        let pairs = a
            .flat_params()
            .into_iter()
            .zip(b.flat_params())
            .chain(c.flat_params().into_iter().zip(d.flat_params()));
        let mut changed = 0;
        for (i, (x, y)) in pairs.enumerate() {
            // Round to nearest: half an ulp of f16 (2⁻¹¹ relative), or the subnormal spacing.
            let tol = x.abs() * 2f32.powi(-11) + 2f32.powi(-25);
            assert!((x - y).abs() <= tol, "param {i}: {x} → {y}");
            changed += usize::from(x != y);
        }
        assert!(changed > 0, "f16 storage should round some weights");
        assert_eq!(g.scene.norm, f.scene.norm);
        assert_eq!(g.scene.lipschitz, f.scene.lipschitz);
    }

    #[test]
    fn analytic_scene_has_no_tensors() {
        let f = NifFile::new(Scene::tangle(), Precision::F32);
        let bytes = f.to_bytes().unwrap();
        assert!(SafeTensors::deserialize(&bytes).unwrap().is_empty());
        let g = NifFile::from_bytes(&bytes, mem()).unwrap();
        assert_eq!(g, f);
        assert_eq!(g.parameters(), (0, 0));
    }

    #[test]
    fn shell_domain_round_trips() {
        let scene = Scene::analytic(
            AnalyticValue::Gaussian {
                centre: [0.1, 0.0, -0.1],
                sigma: 0.3,
                amplitude: 2.0,
            },
            AnalyticSdf::shell([0.0; 3], 1.0, 0.05),
            0.5,
            17,
        )
        .unwrap();
        let f = NifFile::new(scene, Precision::F16);
        let g = NifFile::from_bytes(&f.to_bytes().unwrap(), mem()).unwrap();
        assert_eq!(g, f);
    }

    /// A domain made of a shape newer than format 3 (alone or inside a CSG tree) is written at
    /// version 4, so that a build that predates the shape refuses the file by its version; other
    /// scenes stay at version 3; a version-3 document holding such a shape (as the build that
    /// added them wrote) still loads.
    #[test]
    fn newer_shapes_are_written_at_the_version_that_has_them() {
        let obox = AnalyticSdf::OrientedBox {
            centre: [0.0; 3],
            axes: [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            half_extents: [0.5, 0.7, 0.9],
        };
        let ocyl = AnalyticSdf::OrientedCylinder {
            centre: [0.0; 3],
            axis: [0.0, 0.6, 0.8],
            radius: 0.4,
            half_length: 0.8,
        };
        let cyl = AnalyticSdf::Cylinder {
            centre: [0.0; 3],
            axis: 2,
            radius: 0.5,
            half_length: 0.9,
        };
        let nested = AnalyticSdf::Difference {
            a: Box::new(AnalyticSdf::unit_cube()),
            b: Box::new(AnalyticSdf::Union {
                a: Box::new(AnalyticSdf::Sphere {
                    centre: [0.0; 3],
                    radius: 0.2,
                }),
                b: Box::new(ocyl.clone()),
            }),
        };
        let old = AnalyticSdf::Difference {
            a: Box::new(AnalyticSdf::unit_cube()),
            b: Box::new(AnalyticSdf::Sphere {
                centre: [0.0; 3],
                radius: 0.2,
            }),
        };
        let file = |sdf: AnalyticSdf| {
            let mut scene = neural_scene();
            scene.domain = DomainSdf::Analytic(sdf);
            NifFile::new(scene, Precision::F32)
        };
        let version = |bytes: &[u8]| {
            let (_, meta) = explode(bytes);
            let doc: serde_json::Value = serde_json::from_str(&meta[METADATA_KEY]).unwrap();
            doc["format_version"].as_u64().unwrap()
        };
        for (sdf, want) in [(obox, 4), (ocyl, 4), (cyl, 4), (nested, 4), (old, 3)] {
            let f = file(sdf);
            let bytes = f.to_bytes().unwrap();
            assert_eq!(version(&bytes), want, "{:?}", f.scene.domain);
            assert_eq!(NifFile::from_bytes(&bytes, mem()).unwrap(), f);
            let as_v3 = edited_bytes(&bytes, |_| {}, |d| d["format_version"] = 3.into());
            assert_eq!(NifFile::from_bytes(&as_v3, mem()).unwrap(), f);
        }
        assert_eq!(version(&neural_file(Precision::F32).to_bytes().unwrap()), 3);
        assert_eq!(write_version(&Scene::tangle()), BASE_WRITE_VERSION);
        assert!(SHAPES_SINCE.iter().all(|&(_, v)| v <= FORMAT_VERSION));
    }

    #[test]
    fn mixed_neural_value_analytic_domain_round_trips() {
        let mut scene = neural_scene();
        scene.domain = DomainSdf::Analytic(AnalyticSdf::unit_cube());
        let f = NifFile::new(scene, Precision::F32);
        let g = NifFile::from_bytes(&f.to_bytes().unwrap(), mem()).unwrap();
        assert_eq!(g, f);
        assert_eq!(g.parameters().1, 0);
        assert!(g.parameters().0 > 0);
    }

    #[test]
    fn metadata_document_has_the_documented_layout() {
        let bytes = neural_file(Precision::F16).to_bytes().unwrap();
        let (tensors, meta) = explode(&bytes);
        assert_eq!(meta.len(), 1);
        let doc: serde_json::Value = serde_json::from_str(&meta["nif"]).unwrap();
        assert_eq!(doc["format_version"], 3);
        assert!(doc.get("quantisation").is_none());
        assert!(doc.get("lipschitz_bricks").is_none());
        assert_eq!(doc["value"]["kind"], "neural");
        assert_eq!(doc["value"]["width"], 9);
        assert_eq!(doc["value"]["fourier"], 3);
        assert_eq!(doc["domain"]["kind"], "neural");
        assert_eq!(doc["domain"]["hidden_layers"], 3);
        assert_eq!(doc["precision"], "f16");
        assert_eq!(doc["normalisation"]["radius"], 2.5);
        let shape = |n: &str| tensors.iter().find(|t| t.0 == n).unwrap().2.clone();
        assert_eq!(shape("value.first.weight"), vec![9, 18]);
        assert_eq!(shape("value.blocks.1.b.weight"), vec![9, 9]);
        assert_eq!(shape("value.out.weight"), vec![1, 9]);
        assert_eq!(shape("value.out.bias"), vec![1]);
        assert_eq!(shape("domain.hidden.0.weight"), vec![7, 3]);
        assert_eq!(shape("domain.hidden.2.weight"), vec![7, 7]);
        assert_eq!(shape("domain.out.weight"), vec![1, 7]);
        assert_eq!(tensors.len(), 2 * (1 + 2 * 2 + 1) + 2 * (3 + 1));
        assert!(tensors.iter().all(|t| t.1 == Dtype::F16));
        let analytic = NifFile::new(Scene::tangle(), Precision::F32)
            .to_bytes()
            .unwrap();
        let (_, meta) = explode(&analytic);
        let doc: serde_json::Value = serde_json::from_str(&meta["nif"]).unwrap();
        assert_eq!(doc["value"]["kind"], "analytic");
        assert_eq!(doc["value"]["field"]["kind"], "tangle");
        assert_eq!(doc["domain"]["sdf"]["kind"], "box");
    }

    #[test]
    fn bytes_estimate_is_close_to_the_real_size() {
        let big = ValueNetSpec {
            fourier: 10,
            width: 64,
            blocks: 4,
            omega0: DEFAULT_OMEGA0,
        };
        let big = NifFile::new(
            Scene {
                value: ValueField::Net(ValueNet::init(big, 1).unwrap()),
                ..Scene::tangle()
            },
            Precision::F32,
        );
        let files = [
            neural_file(Precision::F32),
            neural_file(Precision::F16),
            NifFile::new(Scene::tangle(), Precision::F16),
            big,
            bricks_file(8),
            bricks_file(32),
        ];
        for f in files {
            let v = match &f.scene.value {
                ValueField::Net(n) => Some(n.spec),
                ValueField::Analytic(_) => None,
            };
            let d = match &f.scene.domain {
                DomainSdf::Net(n) => Some(n.spec),
                DomainSdf::Analytic(_) => None,
            };
            let real = f.to_bytes().unwrap().len();
            let est = NifFile::bytes_estimate(
                v.as_ref(),
                d.as_ref(),
                f.meta.precision,
                f.meta.quantisation.as_ref(),
                f.scene.bricks.as_ref().map(LipschitzBricks::per_axis),
            );
            assert!(
                est >= real && est - real < 1024,
                "estimate {est} vs real {real}"
            );
        }
    }

    #[test]
    fn truncated_file_is_rejected() {
        let bytes = neural_file(Precision::F32).to_bytes().unwrap();
        for cut in [0, 5, 20, bytes.len() / 2, bytes.len() - 1] {
            let p = problem(NifFile::from_bytes(&bytes[..cut], mem()));
            assert!(p.contains("truncated"), "cut at {cut}: {p}");
        }
    }

    #[test]
    fn corrupted_files_never_panic() {
        use rand::{Rng, SeedableRng};
        let good = neural_file(Precision::F16).to_bytes().unwrap();
        // Every truncation.
        for cut in 0..good.len() {
            assert!(
                NifFile::from_bytes(&good[..cut], mem()).is_err(),
                "cut {cut}"
            );
        }
        // Random byte flips anywhere, header included: each load returns, Ok or Err.
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut rejected = 0;
        for _ in 0..3000 {
            let mut bytes = good.clone();
            for _ in 0..rng.random_range(1..4) {
                let i = rng.random_range(0..bytes.len());
                bytes[i] = rng.random();
            }
            rejected += usize::from(NifFile::from_bytes(&bytes, mem()).is_err());
        }
        assert!(rejected > 0);
    }

    /// Every single-byte change of a file, anywhere (header, document, tensors), is refused or
    /// loads the very scene it was: none renders a different picture. Without the checksum a
    /// changed weight byte loads as another network.
    #[test]
    fn no_changed_byte_loads_as_another_scene() {
        for f in [neural_file(Precision::F16), quantised_file(3, 8)] {
            let good = f.to_bytes().unwrap();
            // The scene as stored (its weights rounded to f16).
            let f = NifFile::from_bytes(&good, mem()).unwrap();
            for i in 0..good.len() {
                for flip in [0x01_u8, 0x80] {
                    let mut bytes = good.clone();
                    bytes[i] ^= flip;
                    if let Ok(g) = NifFile::from_bytes(&bytes, mem()) {
                        assert_eq!(g, f, "byte {i} ^ {flip:#x} loaded as another file");
                    }
                }
            }
            // A changed weight byte names the file as damaged.
            let (tensors, _) = explode(&good);
            let weights = &tensors
                .iter()
                .find(|t| t.0.starts_with("value."))
                .unwrap()
                .3;
            let at = good
                .windows(weights.len())
                .position(|w| w == weights.as_slice())
                .unwrap();
            let mut bytes = good.clone();
            bytes[at] ^= 0x04;
            let p = problem(NifFile::from_bytes(&bytes, mem()));
            assert!(p.contains("damaged") && p.contains(CHECKSUM_KEY), "{p}");
        }
    }

    /// The checksum is the CRC-32 the module documents, in eight hex digits; the same scene is
    /// the same bytes however often it is written (the metadata map holds two keys, which
    /// safetensors writes in a `HashMap`'s order); a file without one loads, a malformed one is
    /// named.
    #[test]
    fn the_checksum_is_the_documented_crc32() {
        let f = quantised_file(3, 8);
        let bytes = f.to_bytes().unwrap();
        let (tensors, meta) = explode_checked(&bytes);
        let mut sorted: Vec<&RawTensor> = tensors.iter().collect();
        sorted.sort_by(|a, b| a.0.cmp(&b.0));
        let mut by_hand = meta[METADATA_KEY].as_bytes().to_vec();
        for t in sorted {
            by_hand.extend_from_slice(t.0.as_bytes());
            by_hand.extend_from_slice(&t.3);
        }
        assert_eq!(
            meta[CHECKSUM_KEY],
            format!("{:08x}", crc32fast::hash(&by_hand))
        );
        for _ in 0..16 {
            assert_eq!(f.to_bytes().unwrap(), bytes);
        }
        // Without the key: loads unchecked, as a file of an older build.
        let mut unchecked = meta.clone();
        unchecked.remove(CHECKSUM_KEY);
        assert_eq!(
            NifFile::from_bytes(&assemble(&tensors, unchecked), mem()).unwrap(),
            f
        );
        // Recomputed after an edit on purpose: loads the edit.
        let mut doc: serde_json::Value = serde_json::from_str(&meta[METADATA_KEY]).unwrap();
        doc["iso"] = 0.25.into();
        let json = doc.to_string();
        let mut edited = meta.clone();
        edited.insert(
            CHECKSUM_KEY.into(),
            format!(
                "{:08x}",
                checksum(
                    &json,
                    tensors.iter().map(|t| (t.0.as_str(), t.3.as_slice()))
                )
            ),
        );
        edited.insert(METADATA_KEY.into(), json.clone());
        let g = NifFile::from_bytes(&assemble(&tensors, edited.clone()), mem()).unwrap();
        assert_eq!(g.scene.iso, 0.25);
        // Not recomputed: damaged.
        edited.insert(CHECKSUM_KEY.into(), meta[CHECKSUM_KEY].clone());
        let p = problem(NifFile::from_bytes(
            &assemble(&tensors, edited.clone()),
            mem(),
        ));
        assert!(p.contains("damaged: its contents do not match"), "{p}");
        for bad in ["", "1234567", "123456789", "zzzzzzzz", "+1234567"] {
            edited.insert(CHECKSUM_KEY.into(), bad.into());
            let p = problem(NifFile::from_bytes(
                &assemble(&tensors, edited.clone()),
                mem(),
            ));
            assert!(p.contains("not eight hex digits"), "{bad:?}: {p}");
        }
    }

    #[test]
    fn random_bytes_and_png_are_not_safetensors() {
        let mut rng_state = 0x1234_5678_u32;
        let random: Vec<u8> = (0..4096)
            .map(|_| {
                rng_state ^= rng_state << 13;
                rng_state ^= rng_state >> 17;
                rng_state ^= rng_state << 5;
                rng_state as u8
            })
            .collect();
        let p = problem(NifFile::from_bytes(&random, mem()));
        assert!(p.contains("not a safetensors file"), "{p}");
        let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR".to_vec();
        png.resize(200, 0);
        let p = problem(NifFile::from_bytes(&png, mem()));
        assert!(
            p.contains("not a .nif file: it looks like a PNG image"),
            "{p}"
        );
        let p = problem(NifFile::from_bytes(b"{\"method\": \"nif\"}", mem()));
        assert!(
            p.contains("not a .nif file: it looks like JSON text"),
            "{p}"
        );
        // A plausible length, then garbage instead of JSON.
        let mut junk = 16u64.to_le_bytes().to_vec();
        junk.extend_from_slice(b"\xff\xfe not json!!!!!");
        let p = problem(NifFile::from_bytes(&junk, mem()));
        assert!(p.contains("not a safetensors file"), "{p}");
    }

    #[test]
    fn missing_nif_key_is_rejected() {
        let bytes = neural_file(Precision::F32).to_bytes().unwrap();
        let (tensors, meta) = explode(&bytes);
        let mut other = HashMap::new();
        other.insert("format".to_string(), "pt".to_string());
        let p = problem(NifFile::from_bytes(&assemble(&tensors, other), mem()));
        assert!(p.contains("no \"nif\" key") && p.contains("format"), "{p}");
        // No metadata map at all.
        let views: Vec<_> = tensors
            .iter()
            .map(|(n, d, s, b)| (n.as_str(), TensorView::new(*d, s.clone(), b).unwrap()))
            .collect();
        let bare = safetensors::serialize(views, None).unwrap();
        let p = problem(NifFile::from_bytes(&bare, mem()));
        assert!(p.contains("no \"nif\" key"), "{p}");
        // Extra keys beside "nif" are tolerated.
        let mut extra = meta.clone();
        extra.insert("comment".into(), "hello".into());
        NifFile::from_bytes(&assemble(&tensors, extra), mem()).unwrap();
    }

    #[test]
    fn metadata_that_is_not_json_is_rejected() {
        let bytes = neural_file(Precision::F32).to_bytes().unwrap();
        let (tensors, mut meta) = explode(&bytes);
        meta.insert("nif".into(), "{format_version: 1,".into());
        let p = problem(NifFile::from_bytes(
            &assemble(&tensors, meta.clone()),
            mem(),
        ));
        assert!(p.contains("not valid JSON"), "{p}");
        meta.insert("nif".into(), "[1, 2]".into());
        let p = problem(NifFile::from_bytes(&assemble(&tensors, meta), mem()));
        assert!(p.contains("must be a JSON object"), "{p}");
    }

    #[test]
    fn unknown_format_version_is_rejected() {
        let bytes = edited(|_| {}, |d| d["format_version"] = 5.into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(
            p.contains("format_version 5") && p.contains("[1, 2, 3, 4]"),
            "{p}"
        );
        let bytes = edited(|_| {}, |d| d["format_version"] = "one".into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("not supported"), "{p}");
        let bytes = edited(|_| {}, without("format_version"));
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("no format_version"), "{p}");
    }

    #[test]
    fn bad_metadata_fields_are_named() {
        let bytes = edited(|_| {}, without("step_delta"));
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("no step_delta"), "{p}");
        let bytes = edited(|_| {}, |d| d["lipshitz"] = 3.0.into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("lipshitz"), "{p}");
        let bytes = edited(|_| {}, |d| d["value"]["kind"] = "quantum".into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("metadata value") && p.contains("quantum"), "{p}");
        let bytes = edited(|_| {}, |d| d["precision"] = "f64".into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("metadata precision") && p.contains("f64"), "{p}");
        let bytes = edited(|_| {}, |d| d["iso"] = "high".into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("metadata iso"), "{p}");
        let bytes = edited(
            |_| {},
            |d| d["normalisation"]["centre"] = serde_json::json!([1.0]),
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("metadata normalisation"), "{p}");
        // Free-form sections may be left out.
        let bytes = edited(|_| {}, without("training"));
        let f = NifFile::from_bytes(&bytes, mem()).unwrap();
        assert_eq!(f.meta.training, empty_object());
        let bytes = edited(|_| {}, |d| d["metrics"] = 3.into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("metrics"), "{p}");
        let bytes = edited(|_| {}, |d| d["value"]["width"] = 0.into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("value network") && p.contains("width 0"), "{p}");
    }

    #[test]
    fn missing_tensor_is_named() {
        let bytes = edited(|t| t.retain(|t| t.0 != "value.blocks.1.a.bias"), |_| {});
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("missing tensor value.blocks.1.a.bias"), "{p}");
        let bytes = edited(|t| t.retain(|t| !t.0.starts_with("domain.")), |_| {});
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("missing tensor domain.hidden.0.weight"), "{p}");
    }

    #[test]
    fn misshaped_tensor_is_named_with_both_shapes() {
        let bytes = edited(
            |t| {
                let w = tensor_mut(t, "domain.hidden.1.weight");
                // Same number of values, transposed-looking shape.
                w.2 = vec![49, 1];
            },
            |_| {},
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(
            p.contains("domain.hidden.1.weight") && p.contains("[49, 1]") && p.contains("[7, 7]"),
            "{p}"
        );
        // A spec that disagrees with the tensors is a shape mismatch too.
        let bytes = edited(|_| {}, |d| d["value"]["width"] = 10.into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(
            p.contains("value.first.weight") && p.contains("[10, 18]"),
            "{p}"
        );
    }

    #[test]
    fn non_finite_weights_are_named() {
        for (bad, name) in [
            (f32::NAN, "value.blocks.0.b.weight"),
            (f32::INFINITY, "domain.out.bias"),
            (f32::NEG_INFINITY, "value.first.weight"),
        ] {
            let bytes = edited(
                |t| {
                    let w = tensor_mut(t, name);
                    w.3[..4].copy_from_slice(&bad.to_le_bytes());
                },
                |_| {},
            );
            let p = problem(NifFile::from_bytes(&bytes, mem()));
            assert!(p.contains(name) && p.contains("non-finite"), "{p}");
        }
        // f16 infinity too.
        let bytes = neural_file(Precision::F16).to_bytes().unwrap();
        let (mut tensors, meta) = explode(&bytes);
        let w = tensor_mut(&mut tensors, "value.out.weight");
        w.3[..2].copy_from_slice(&f16::INFINITY.to_le_bytes());
        let p = problem(NifFile::from_bytes(&assemble(&tensors, meta), mem()));
        assert!(
            p.contains("value.out.weight") && p.contains("non-finite"),
            "{p}"
        );
    }

    #[test]
    fn unknown_dtype_is_rejected() {
        let bytes = edited(
            |t| {
                let w = tensor_mut(t, "value.out.bias");
                w.1 = Dtype::I32;
            },
            |_| {},
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("value.out.bias") && p.contains("I32"), "{p}");
        let bytes = edited(
            |t| {
                let w = tensor_mut(t, "value.out.weight");
                w.1 = Dtype::F64;
                w.3 = (0..9).flat_map(|i| f64::from(i).to_le_bytes()).collect();
            },
            |_| {},
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("value.out.weight") && p.contains("F64"), "{p}");
        // F16 tensors in a file that says f32.
        let f16 = neural_file(Precision::F16).to_bytes().unwrap();
        let (tensors, mut meta) = explode(&f16);
        let mut doc: serde_json::Value = serde_json::from_str(&meta["nif"]).unwrap();
        doc["precision"] = "f32".into();
        meta.insert("nif".into(), doc.to_string());
        let p = problem(NifFile::from_bytes(&assemble(&tensors, meta), mem()));
        assert!(p.contains("F16") && p.contains("\"f32\""), "{p}");
    }

    #[test]
    fn unexpected_tensor_is_rejected() {
        let bytes = edited(
            |t| t.push(("value.extra".into(), Dtype::F32, vec![1], vec![0; 4])),
            |_| {},
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("unexpected tensor value.extra"), "{p}");
        // An analytic domain with the neural domain's tensors left in.
        let bytes = edited(
            |_| {},
            |d| d["domain"] = serde_json::json!({"kind": "analytic", "sdf": {"kind": "sphere", "centre": [0.0, 0.0, 0.0], "radius": 1.0}}),
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("unexpected tensor domain."), "{p}");
    }

    #[test]
    fn invalid_scene_is_rejected_on_load_and_on_save() {
        let bytes = edited(|_| {}, |d| d["lipschitz"] = (-1.0).into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("Lipschitz"), "{p}");
        let bytes = edited(|_| {}, |d| d["normalisation"]["radius"] = 0.0.into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("normalisation"), "{p}");
        let mut f = neural_file(Precision::F32);
        f.scene.lipschitz = -1.0;
        assert!(matches!(f.to_bytes(), Err(Error::InvalidScene(_))));
    }

    #[test]
    fn unwritable_weights_are_refused() {
        let mut f = neural_file(Precision::F16);
        if let ValueField::Net(n) = &mut f.scene.value {
            n.blocks[0].a.weight[3] = 1.0e6;
        }
        let e = f.to_bytes().unwrap_err().to_string();
        assert!(
            e.contains("value.blocks.0.a.weight") && e.contains("f16"),
            "{e}"
        );
        f.meta.precision = Precision::F32;
        f.to_bytes().unwrap();
        if let DomainSdf::Net(n) = &mut f.scene.domain {
            n.out.bias[0] = f32::NAN;
        }
        let e = f.to_bytes().unwrap_err().to_string();
        assert!(e.contains("domain.out.bias"), "{e}");
    }

    #[test]
    fn write_is_atomic_and_leaves_no_temp_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.nif");
        let f = neural_file(Precision::F32);
        f.write(&path).unwrap();
        assert_eq!(NifFile::read(&path).unwrap(), f);
        // Overwrite in place with a different scene.
        let g = NifFile::new(Scene::tangle(), Precision::F32);
        g.write(&path).unwrap();
        assert_eq!(NifFile::read(&path).unwrap(), g);
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("scene.nif")]);
        // A failed write (invalid scene) leaves the old file intact and nothing else.
        let mut bad = f.clone();
        bad.scene.step_delta = 0.0;
        assert!(bad.write(&path).is_err());
        assert_eq!(NifFile::read(&path).unwrap(), g);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn write_into_missing_directory_errors_cleanly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no/such/dir/scene.nif");
        match NifFile::new(Scene::tangle(), Precision::F32).write(&path) {
            Err(Error::Io { path: p, .. }) => assert_eq!(p, path),
            other => panic!("expected an I/O error, got {other:?}"),
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        match NifFile::read(&path) {
            Err(Error::Io { path: p, .. }) => assert_eq!(p, path),
            other => panic!("expected an I/O error, got {other:?}"),
        }
    }

    /// The neural file with every hidden layer's weights snapped to `levels` f16 values, and
    /// quantisation at `bits` recorded.
    fn quantised_file(bits: u32, levels: usize) -> NifFile {
        let mut f = neural_file(Precision::F16);
        let (v, d) = match (&f.scene.value, &f.scene.domain) {
            (ValueField::Net(v), DomainSdf::Net(d)) => (v.spec, d.spec),
            _ => panic!("networks"),
        };
        let q = Quantisation::hidden(bits, Some(&v), Some(&d));
        let snap = |w: &mut [f32]| {
            let (lo, hi) = w
                .iter()
                .fold((f32::MAX, f32::MIN), |a, &x| (a.0.min(x), a.1.max(x)));
            let step = (hi - lo) / (levels - 1) as f32;
            for x in w.iter_mut() {
                *x = Precision::F16.round(lo + ((*x - lo) / step).round() * step);
            }
        };
        if let ValueField::Net(n) = &mut f.scene.value {
            for b in &mut n.blocks {
                snap(&mut b.a.weight);
                snap(&mut b.b.weight);
            }
        }
        if let DomainSdf::Net(n) = &mut f.scene.domain {
            for h in &mut n.hidden[1..] {
                snap(&mut h.weight);
            }
        }
        // What f16 storage does to everything else, so the round trip is exact.
        for l in f.scene_layers_mut() {
            l.bias
                .iter_mut()
                .for_each(|b| *b = Precision::F16.round(*b));
            l.weight
                .iter_mut()
                .for_each(|w| *w = Precision::F16.round(*w));
        }
        f.meta.quantisation = Some(q);
        f
    }

    impl NifFile {
        fn scene_layers_mut(&mut self) -> Vec<&mut Dense> {
            let mut out: Vec<&mut Dense> = Vec::new();
            if let ValueField::Net(n) = &mut self.scene.value {
                out.extend(n.layers_mut());
            }
            if let DomainSdf::Net(n) = &mut self.scene.domain {
                out.extend(n.layers_mut());
            }
            out
        }
    }

    #[test]
    fn quantised_round_trip_is_exact_and_smaller() {
        let f = quantised_file(3, 8);
        let q = f.meta.quantisation.clone().unwrap();
        assert_eq!(
            q.layers,
            [
                "value.blocks.0.a",
                "value.blocks.0.b",
                "value.blocks.1.a",
                "value.blocks.1.b",
                "domain.hidden.1",
                "domain.hidden.2"
            ]
        );
        let bytes = f.to_bytes().unwrap();
        let g = NifFile::from_bytes(&bytes, mem()).unwrap();
        assert_eq!(g, f);
        assert_eq!(
            g.to_bytes().unwrap(),
            bytes,
            "a re-written file is the same bytes"
        );
        let (tensors, meta) = explode(&bytes);
        let doc: serde_json::Value = serde_json::from_str(&meta["nif"]).unwrap();
        assert_eq!(doc["quantisation"]["bits"], 3);
        let sizes: Vec<usize> =
            serde_json::from_value(doc["quantisation"]["codebook_sizes"].clone()).unwrap();
        assert_eq!(sizes.len(), 6);
        assert!(sizes.iter().all(|&k| (1..=8).contains(&k)), "{sizes:?}");
        let t = |n: &str| tensors.iter().find(|t| t.0 == n).cloned();
        // The packed layout: float weights of the first and last layers, then one tensor each
        // for the biases, the codebooks and the indices.
        let mut names: Vec<&str> = tensors.iter().map(|t| t.0.as_str()).collect();
        names.sort_unstable();
        assert_eq!(
            names,
            [
                "domain.biases",
                "domain.codebooks",
                "domain.hidden.0.weight",
                "domain.indices",
                "domain.out.weight",
                "value.biases",
                "value.codebooks",
                "value.first.weight",
                "value.indices",
                "value.out.weight"
            ]
        );
        // 4 matrices of 81 weights at 3 bits: 243 bits in 31 bytes each.
        let idx = t("value.indices").unwrap();
        assert_eq!((idx.1, idx.2.clone()), (Dtype::U8, vec![4 * 31]));
        let cb = t("value.codebooks").unwrap();
        assert_eq!(
            (cb.1, cb.2.clone()),
            (Dtype::F16, vec![sizes[..4].iter().sum()])
        );
        assert_eq!(t("value.biases").unwrap().2, vec![9 * 5 + 1]);
        assert_eq!(t("domain.indices").unwrap().2, vec![2 * 19]);
        // Every index decodes to its weight: a few decoded by hand, of the second layer.
        let ValueField::Net(n) = &f.scene.value else {
            panic!()
        };
        let codebook: Vec<f32> =
            cb.3.chunks(2)
                .map(|b| f16::from_le_bytes([b[0], b[1]]).to_f32())
                .collect();
        let (c0, i0) = (sizes[0], 31);
        for i in [0, 1, 2, 40, 80] {
            let bit = |j: usize| usize::from(idx.3[i0 + j / 8] >> (j % 8) & 1);
            let index = (0..3).fold(0, |a, b| a | bit(3 * i + b) << b);
            assert_eq!(codebook[c0 + index], n.blocks[0].b.weight[i], "weight {i}");
        }
        // Less tensor data than f16 storage of the same weights: 31 bytes of indices and at most
        // 16 of codebook for a 9×9 matrix's 162; and fewer tensors, so a smaller file.
        let mut plain = f.clone();
        plain.meta.quantisation = None;
        let (pv, pd) = plain.tensor_bytes().unwrap();
        let (qv, qd) = f.tensor_bytes().unwrap();
        assert!(
            qv + 4 * (162 - 31 - 16) <= pv && qd < pd,
            "{qv} {qd} against {pv} {pd}"
        );
        assert!(bytes.len() + 400 < plain.to_bytes().unwrap().len());
        // The estimate is an upper bound of the real size, and close.
        let (vs, ds) = match (&f.scene.value, &f.scene.domain) {
            (ValueField::Net(v), DomainSdf::Net(d)) => (v.spec, d.spec),
            _ => panic!(),
        };
        let est = NifFile::bytes_estimate(Some(&vs), Some(&ds), Precision::F16, Some(&q), None);
        assert!(
            est >= bytes.len() && est - bytes.len() < 1024,
            "{est} vs {}",
            bytes.len()
        );
        // A network with no quantised layer keeps the per-layer tensors.
        let mut only_value = f.clone();
        only_value
            .meta
            .quantisation
            .as_mut()
            .unwrap()
            .layers
            .truncate(4);
        if let DomainSdf::Net(n) = &mut only_value.scene.domain {
            n.hidden[1].weight[0] = Precision::F16.round(0.3);
        }
        let (tensors, _) = explode(&only_value.to_bytes().unwrap());
        assert!(tensors.iter().any(|t| t.0 == "domain.hidden.1.bias"));
        assert!(tensors.iter().all(|t| t.0 != "domain.indices"));
    }

    #[test]
    fn unquantised_weights_are_refused_with_the_layer_named() {
        let mut f = quantised_file(3, 8);
        if let ValueField::Net(n) = &mut f.scene.value {
            n.blocks[1].b.weight[5] = 0.123;
        }
        let e = f.to_bytes().unwrap_err().to_string();
        assert!(
            e.contains("value.blocks.1.b") && e.contains("distinct"),
            "{e}"
        );
        // More levels than 2^bits.
        let e = quantised_file(2, 8).to_bytes().unwrap_err().to_string();
        assert!(e.contains("2-bit codebook"), "{e}");
        // A codebook value f16 cannot hold, in an f16 file.
        let mut f = quantised_file(3, 8);
        if let ValueField::Net(n) = &mut f.scene.value {
            let w = n.blocks[0].a.weight[0];
            n.blocks[0]
                .a
                .weight
                .iter_mut()
                .filter(|x| **x == w)
                .for_each(|x| *x = 0.1);
        }
        let e = f.to_bytes().unwrap_err().to_string();
        assert!(e.contains("not exact at f16"), "{e}");
        // A layer that does not exist, layers out of order, and bad bit widths.
        let mut f = quantised_file(3, 8);
        f.meta
            .quantisation
            .as_mut()
            .unwrap()
            .layers
            .push("value.blocks.7.a".into());
        let e = f.to_bytes().unwrap_err().to_string();
        assert!(e.contains("value.blocks.7.a"), "{e}");
        let mut f = quantised_file(3, 8);
        f.meta.quantisation.as_mut().unwrap().layers.swap(0, 5);
        let e = f.to_bytes().unwrap_err().to_string();
        assert!(e.contains("networks' order"), "{e}");
        for bits in [0, 13] {
            let mut f = quantised_file(3, 8);
            f.meta.quantisation.as_mut().unwrap().bits = bits;
            let e = f.to_bytes().unwrap_err().to_string();
            assert!(e.contains("bits"), "{e}");
        }
    }

    /// A good quantised file with its tensors and metadata document edited.
    fn edited_quantised(
        edit_tensors: impl FnOnce(&mut Vec<RawTensor>),
        edit_doc: impl FnOnce(&mut serde_json::Value),
    ) -> Vec<u8> {
        let bytes = quantised_file(3, 8).to_bytes().unwrap();
        edited_bytes(&bytes, edit_tensors, edit_doc)
    }

    #[test]
    fn bad_quantised_tensors_are_named() {
        let (idx, cb) = ("value.indices", "value.codebooks");
        // An index past its codebook: the first codebook cut to its first entry.
        let good = quantised_file(3, 8).to_bytes().unwrap();
        let (_, meta) = explode(&good);
        let doc: serde_json::Value = serde_json::from_str(&meta["nif"]).unwrap();
        let k0 = doc["quantisation"]["codebook_sizes"][0].as_u64().unwrap() as usize;
        let bytes = edited_quantised(
            |t| {
                let c = tensor_mut(t, cb);
                c.3.drain(2..2 * k0);
                c.2 = vec![c.3.len() / 2];
            },
            |d| d["quantisation"]["codebook_sizes"][0] = 1.into(),
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(
            p.contains(idx) && p.contains("value.blocks.0.a") && p.contains("1-entry"),
            "{p}"
        );
        // A codebook out of order.
        let bytes = edited_quantised(
            |t| {
                let c = tensor_mut(t, cb);
                c.3.swap(0, 2);
                c.3.swap(1, 3);
            },
            |_| {},
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(
            p.contains("value.blocks.0.a") && p.contains("strictly increasing"),
            "{p}"
        );
        // Indices of the wrong size, and set padding bits.
        let bytes = edited_quantised(
            |t| {
                let i = tensor_mut(t, idx);
                i.2 = vec![4 * 31 + 1];
                i.3.push(0);
            },
            |_| {},
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains(idx) && p.contains("U8 [124]"), "{p}");
        let bytes = edited_quantised(|t| tensor_mut(t, idx).3[30] |= 0x80, |_| {});
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(
            p.contains("after the last index of layer value.blocks.0.a"),
            "{p}"
        );
        // A plain weight tensor left beside the packed ones is unexpected; a missing one named.
        let bytes = edited_quantised(
            |t| {
                t.push((
                    "value.blocks.0.b.weight".into(),
                    Dtype::F16,
                    vec![9, 9],
                    vec![0; 162],
                ))
            },
            |_| {},
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(
            p.contains("unexpected tensor value.blocks.0.b.weight"),
            "{p}"
        );
        let bytes = edited_quantised(|t| t.retain(|t| t.0 != cb), |_| {});
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains(&format!("missing tensor {cb}")), "{p}");
        // The metadata: an unknown layer, sizes that do not fit, a misspelt key, quantisation in
        // a version-1 document.
        let bytes = edited_quantised(
            |_| {},
            |d| d["quantisation"]["layers"][0] = "value.blocks.9.a".into(),
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("value.blocks.9.a"), "{p}");
        let bytes = edited_quantised(
            |_| {},
            |d| d["quantisation"]["codebook_sizes"][0] = 9.into(),
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("codebook of 9 entries"), "{p}");
        let bytes = edited_quantised(
            |_| {},
            |d| {
                d["quantisation"]["codebook_sizes"]
                    .as_array_mut()
                    .unwrap()
                    .pop();
            },
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("5 codebook sizes for 6 layers"), "{p}");
        let bytes = edited_quantised(|_| {}, |d| d["quantisation"]["bitz"] = 3.into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(
            p.contains("metadata quantisation") && p.contains("bitz"),
            "{p}"
        );
        let bytes = edited_quantised(|_| {}, |d| d["format_version"] = 1.into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("not part of format_version 1"), "{p}");
    }

    #[test]
    fn quantised_files_never_panic_when_corrupted() {
        loads_without_panic(&quantised_file(3, 8).to_bytes().unwrap(), 5, 1);
    }

    /// `good` with 1 to `most_flips` random bytes changed, 2000 times, returns from loading (Ok
    /// or Err), and every 7th truncation is refused.
    fn loads_without_panic(good: &[u8], seed: u64, most_flips: usize) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        for _ in 0..2000 {
            let mut bytes = good.to_vec();
            for _ in 0..rng.random_range(1..=most_flips) {
                let i = rng.random_range(0..bytes.len());
                bytes[i] = rng.random();
            }
            let _ = NifFile::from_bytes(&bytes, mem());
        }
        for cut in (0..good.len()).step_by(7) {
            assert!(
                NifFile::from_bytes(&good[..cut], mem()).is_err(),
                "cut {cut}"
            );
        }
    }

    /// A version-1 file written by the build before format version 2 (`nif demo`, main at
    /// 6fc51e0) still loads, and writes again as version 3 with the same network.
    #[test]
    fn version_1_files_still_load() {
        let v1 = include_bytes!("../tests/data/v1-demo.nif");
        let f = NifFile::from_bytes(v1, mem()).unwrap();
        let ValueField::Net(n) = &f.scene.value else {
            panic!("a value network");
        };
        assert_eq!((n.spec.width, n.spec.blocks, n.spec.fourier), (6, 3, 10));
        assert_eq!(f.meta.precision, Precision::F32);
        assert_eq!(f.meta.quantisation, None);
        assert_eq!(f.parameters(), (625, 0));
        assert!(f.scene.value_at([0.1, 0.2, -0.3].into()).is_finite());
        let again = f.to_bytes().unwrap();
        let (_, meta) = explode(&again);
        assert!(meta["nif"].contains("\"format_version\":3"));
        assert_eq!(NifFile::from_bytes(&again, mem()).unwrap(), f);
    }

    #[test]
    fn error_names_the_path() {
        let e = NifFile::from_bytes(b"nonsense", Path::new("/data/x.nif")).unwrap_err();
        assert!(e.to_string().starts_with("/data/x.nif: "), "{e}");
    }

    /// Pseudo-random bounds over six orders of magnitude, with zeros, for `per_axis`³ bricks.
    fn brick_bounds(per_axis: u32) -> Vec<f32> {
        (0..(per_axis as usize).pow(3))
            .map(|i| {
                let u = ((i * 2_654_435_761) % 10_007) as f32 / 10_007.0;
                if i % 17 == 5 {
                    0.0
                } else {
                    40.0 * 10f32.powf(-6.0 * u)
                }
            })
            .collect()
    }

    /// The neural file with `per_axis`³ Lipschitz bricks.
    fn bricks_file(per_axis: u32) -> NifFile {
        let mut f = neural_file(Precision::F32);
        f.scene.bricks = Some(LipschitzBricks::new(per_axis, brick_bounds(per_axis)).unwrap());
        f
    }

    /// Encoding rounds up, to the tightest code: never below the bound, at most one code
    /// (2^(1/16)) above it unless below the smallest code.
    #[test]
    fn brick_codes_round_bounds_up_and_tightly() {
        let mut bounds = brick_bounds(16);
        bounds.extend([1e-30, f32::MIN_POSITIVE, 39.999_996, 40.0, 0.0, 1.0, 1.0e-3]);
        let (max, codes) = encode_brick_bounds(&bounds);
        assert_eq!(max, 40.0);
        let step = 2f32.powf(1.0 / BRICK_CODES_PER_OCTAVE as f32);
        let floor = decode_brick_bound(max, BRICK_ZERO - 1);
        for (i, (&b, &q)) in bounds.iter().zip(&codes).enumerate() {
            let d = decode_brick_bound(max, q);
            assert!(d >= b, "bound {i}: {b} stored as {d} (code {q})");
            assert_eq!(b == 0.0, q == BRICK_ZERO, "bound {i}: {b} has code {q}");
            if b > floor {
                assert!(d <= b * step * 1.000_001, "bound {i}: {b} stored as {d}");
                assert!(
                    decode_brick_bound(max, q + 1) < b,
                    "bound {i}: code {q} not tightest"
                );
            } else if b > 0.0 {
                assert_eq!(q, BRICK_ZERO - 1, "bound {i}: {b}");
            }
        }
        assert_eq!(decode_brick_bound(max, 0), max);
        assert_eq!(decode_brick_bound(max, 16), 20.0);
        // Decoded codes encode to themselves: a file read and written again is the same bytes.
        let decoded: Vec<f32> = codes.iter().map(|&q| decode_brick_bound(max, q)).collect();
        assert_eq!(encode_brick_bounds(&decoded), (max, codes));
        // Every bound zero: max 0, every code zero's.
        assert_eq!(encode_brick_bounds(&[0.0; 8]), (0.0, vec![BRICK_ZERO; 8]));
    }

    #[test]
    fn bricks_round_trip_rounded_up_in_one_byte_each() {
        for n in [1, 8, 16] {
            let f = bricks_file(n);
            let bytes = f.to_bytes().unwrap();
            let plain = neural_file(Precision::F32).to_bytes().unwrap().len();
            let added = bytes.len() - plain;
            assert!(
                added >= (n as usize).pow(3) && added <= bricks_bytes(n),
                "{n}³ bricks add {added} bytes"
            );
            let g = NifFile::from_bytes(&bytes, mem()).unwrap();
            let (a, b) = (
                f.scene.bricks.as_ref().unwrap(),
                g.scene.bricks.as_ref().unwrap(),
            );
            assert_eq!(b.per_axis(), n);
            assert_eq!(b, &stored_bricks(a).unwrap());
            for (i, (x, y)) in a.bounds().iter().zip(b.bounds()).enumerate() {
                assert!(y >= x, "brick {i}: {x} loaded as {y}");
            }
            assert_eq!(g.scene.value, f.scene.value);
            // Read and written again: the same bytes.
            assert_eq!(g.to_bytes().unwrap(), bytes);
            let (tensors, meta) = explode(&bytes);
            let t = tensors.iter().find(|t| t.0 == BRICKS_TENSOR).unwrap();
            assert_eq!((t.1, t.2.clone()), (Dtype::U8, vec![n as usize; 3]));
            let doc: serde_json::Value = serde_json::from_str(&meta[METADATA_KEY]).unwrap();
            assert_eq!(doc["lipschitz_bricks"]["per_axis"], n);
            assert_eq!(doc["lipschitz_bricks"]["max"], 40.0);
        }
    }

    /// A version-2 file written by main at 4b6e16c (before format version 3; `nif compress
    /// hydrogen.vti --width 5 --blocks 1 --steps 300 --fine-tune-steps 100 --bits 6 --fourier 2
    /// --threads 1`) loads as before, without bricks, and writes again as version 3.
    #[test]
    fn version_2_files_still_load() {
        let v2 = include_bytes!("../tests/data/v2-hydrogen-q6.nif");
        let (_, meta) = explode(v2);
        assert!(meta["nif"].contains("\"format_version\":2"));
        let f = NifFile::from_bytes(v2, mem()).unwrap();
        let ValueField::Net(n) = &f.scene.value else {
            panic!("a value network");
        };
        assert_eq!((n.spec.width, n.spec.blocks, n.spec.fourier), (5, 1, 2));
        assert_eq!(f.meta.precision, Precision::F16);
        assert_eq!(f.meta.quantisation.as_ref().map(|q| q.bits), Some(6));
        assert_eq!(f.parameters(), (131, 0));
        assert_eq!(f.scene.bricks, None);
        assert!(f.scene.value_at([0.1, 0.2, -0.3].into()).is_finite());
        let again = f.to_bytes().unwrap();
        let (_, meta) = explode(&again);
        assert!(meta["nif"].contains("\"format_version\":3"));
        assert!(!meta["nif"].contains("lipschitz_bricks"));
        assert_eq!(NifFile::from_bytes(&again, mem()).unwrap(), f);
    }

    /// `bricks_file(4)` with its tensors and metadata document edited.
    fn edited_bricks(
        edit_tensors: impl FnOnce(&mut Vec<RawTensor>),
        edit_doc: impl FnOnce(&mut serde_json::Value),
    ) -> Vec<u8> {
        let bytes = bricks_file(4).to_bytes().unwrap();
        edited_bytes(&bytes, edit_tensors, edit_doc)
    }

    #[test]
    fn bad_bricks_are_named() {
        let load = |b: Vec<u8>| problem(NifFile::from_bytes(&b, mem()));
        let section = |f: fn(&mut serde_json::Value)| {
            load(edited_bricks(|_| {}, |d| f(&mut d["lipschitz_bricks"])))
        };
        let p = section(|s| s["per_axis"] = 0.into());
        assert!(
            p.contains("lipschitz_bricks") && p.contains("per_axis 0"),
            "{p}"
        );
        let p = section(|s| s["per_axis"] = 65.into());
        assert!(p.contains("per_axis 65"), "{p}");
        let p = section(|s| s["per_axis"] = (-4).into());
        assert!(p.contains("lipschitz_bricks"), "{p}");
        // A per_axis that disagrees with the tensor.
        let p = section(|s| s["per_axis"] = 5.into());
        assert!(
            p.contains(BRICKS_TENSOR) && p.contains("U8 [5, 5, 5]"),
            "{p}"
        );
        let p = section(|s| s["max"] = (-1.0).into());
        assert!(p.contains("max -1 must be finite"), "{p}");
        // Beyond f32: infinite.
        let p = section(|s| s["max"] = 1e39.into());
        assert!(p.contains("lipschitz_bricks"), "{p}");
        let p = section(|s| s["max"] = "big".into());
        assert!(p.contains("lipschitz_bricks"), "{p}");
        let p = section(|s| s["steps"] = 3.into());
        assert!(p.contains("lipschitz_bricks") && p.contains("steps"), "{p}");
        let p = section(|s| {
            s.as_object_mut().unwrap().remove("max");
        });
        assert!(p.contains("max"), "{p}");
        // max 0 while the codes say otherwise, and codes with no 0 (max is not the largest).
        let p = section(|s| s["max"] = 0.0.into());
        assert!(p.contains("max 0"), "{p}");
        let p = load(edited_bricks(
            |t| {
                for q in &mut tensor_mut(t, BRICKS_TENSOR).3 {
                    *q = (*q).max(1);
                }
            },
            |_| {},
        ));
        assert!(p.contains("no brick has code 0"), "{p}");
        // The tensor: missing, wrong dtype, wrong shape, present without the section.
        let p = load(edited_bricks(
            |t| t.retain(|t| t.0 != BRICKS_TENSOR),
            |_| {},
        ));
        assert!(
            p.contains(&format!("missing tensor {BRICKS_TENSOR}")),
            "{p}"
        );
        let p = load(edited_bricks(
            |t| {
                let b = tensor_mut(t, BRICKS_TENSOR);
                b.1 = Dtype::I8;
            },
            |_| {},
        ));
        assert!(p.contains("I8") && p.contains("U8 [4, 4, 4]"), "{p}");
        let p = load(edited_bricks(
            |t| tensor_mut(t, BRICKS_TENSOR).2 = vec![16, 4],
            |_| {},
        ));
        assert!(p.contains("[16, 4]"), "{p}");
        let p = load(edited_bricks(|_| {}, without("lipschitz_bricks")));
        assert!(
            p.contains(&format!("unexpected tensor {BRICKS_TENSOR}")),
            "{p}"
        );
        // The section in a version-2 document is an unknown key there.
        let p = load(edited_bricks(|_| {}, |d| d["format_version"] = 2.into()));
        assert!(
            p.contains("\"lipschitz_bricks\" is not part of format_version 2"),
            "{p}"
        );
    }

    #[test]
    fn files_with_bricks_never_panic_when_corrupted() {
        loads_without_panic(&bricks_file(4).to_bytes().unwrap(), 12, 3);
    }
}
