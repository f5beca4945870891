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
//! The safetensors metadata map holds one key, `"nif"`, whose value is a JSON document:
//!
//! ```json
//! { "format_version": 1,
//!   "value":  {"kind": "neural", "fourier": 10, "width": 17, "blocks": 2, "omega0": 30.0},
//!   "domain": {"kind": "analytic", "sdf": {"kind": "box", "centre": [0,0,0], "half_extents": [1,1,1]}},
//!   "normalisation": {"centre": [0,0,0], "radius": 1.7, "vmin": -0.75, "vmax": 0.0},
//!   "iso": -0.4, "lipschitz": 16.0, "step_delta": 0.0045,
//!   "precision": "f32",
//!   "provenance": {"source": "tangle.vti", "samples": 16777216, "created_by": "nif 0.1.0"},
//!   "training": {}, "metrics": {"psnr_db": 48.6} }
//! ```
//!
//! Choices made here, where `docs/DESIGN.md` is silent:
//! - Loading is strict. Every tensor is checked for presence, dtype, shape and finiteness; a tensor
//!   the architecture does not name, an unknown top-level metadata key (a misspelt key must not be
//!   silently ignored), or a tensor whose dtype disagrees with `"precision"` is an error. Free-form
//!   data belongs in `provenance`, `training` and `metrics`, which must be JSON objects.
//! - Extra keys in the safetensors metadata map besides `"nif"` are ignored, so other tools may
//!   annotate the file.
//! - Writing validates the scene first and refuses to write a file it could not read back (a NaN
//!   weight, or an f32 weight that overflows f16).
//! - [`NifFile::write`] is atomic: a temporary file in the target's directory, fsync, rename.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use half::f16;
use safetensors::tensor::{Dtype, SafeTensorError, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use crate::fields::{AnalyticSdf, AnalyticValue};
use crate::nets::{Dense, DomainNet, DomainNetSpec, LayerLayout, ValueNet, ValueNetSpec};
use crate::scene::{DomainSdf, Normalisation, Scene, ValueField};
use crate::{Error, Result};

/// The version of the metadata document this build writes, and the only one it reads.
pub const FORMAT_VERSION: u32 = 1;

/// The key of the safetensors metadata map that holds the nif JSON document.
pub const METADATA_KEY: &str = "nif";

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
    /// How the weights are stored.
    pub precision: Precision,
}

impl Metadata {
    /// Metadata with the given precision, `provenance = {"created_by": "nif <version>"}` and
    /// empty `training` and `metrics`.
    pub fn new(precision: Precision) -> Self {
        Self {
            provenance: serde_json::json!({ "created_by": created_by() }),
            training: empty_object(),
            metrics: empty_object(),
            precision,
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
    provenance: serde_json::Value,
    training: serde_json::Value,
    metrics: serde_json::Value,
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
    match version.as_u64() {
        Some(v) if v == u64::from(FORMAT_VERSION) => {}
        _ => {
            return Err(bad.err(format!(
                "format_version {version} is not supported; this build of nif reads version \
                 {FORMAT_VERSION} only (a newer nif may read it)"
            )));
        }
    }
    fn take<T: serde::de::DeserializeOwned>(
        map: &mut serde_json::Map<String, serde_json::Value>,
        key: &str,
        bad: &Problem<'_>,
    ) -> Result<T> {
        let v = map
            .remove(key)
            .ok_or_else(|| bad.err(format!("the metadata has no {key}")))?;
        serde_json::from_value(v).map_err(|e| bad.err(format!("metadata {key}: {e}")))
    }
    fn free_form(
        map: &mut serde_json::Map<String, serde_json::Value>,
        key: &str,
        bad: &Problem<'_>,
    ) -> Result<serde_json::Value> {
        match map.remove(key) {
            None => Ok(empty_object()),
            Some(v) if v.is_object() => Ok(v),
            Some(v) => Err(bad.err(format!("metadata {key} must be a JSON object, not {v}"))),
        }
    }
    let header = Header {
        format_version: FORMAT_VERSION,
        value: take(&mut map, "value", bad)?,
        domain: take(&mut map, "domain", bad)?,
        normalisation: take(&mut map, "normalisation", bad)?,
        iso: take(&mut map, "iso", bad)?,
        lipschitz: take(&mut map, "lipschitz", bad)?,
        step_delta: take(&mut map, "step_delta", bad)?,
        precision: take(&mut map, "precision", bad)?,
        provenance: free_form(&mut map, "provenance", bad)?,
        training: free_form(&mut map, "training", bad)?,
        metrics: free_form(&mut map, "metrics", bad)?,
    };
    if let Some(key) = map.keys().next() {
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
    Ok(OwnedTensor { name, shape, data })
}

fn encode_layers<'a>(
    slots: &[LayerSlot],
    layers: impl Iterator<Item = &'a Dense>,
    precision: Precision,
    out: &mut Vec<OwnedTensor>,
) -> Result<()> {
    for (slot, layer) in slots.iter().zip(layers) {
        let want = &slot.layer;
        if layer.inputs != want.inputs
            || layer.outputs != want.outputs
            || layer.weight.len() != want.macs()
            || layer.bias.len() != want.outputs
        {
            return Err(Error::InvalidNetwork(format!(
                "layer {} is {}→{} with {} weights and {} biases, but its network's spec says \
                 {}→{}",
                slot.prefix,
                layer.inputs,
                layer.outputs,
                layer.weight.len(),
                layer.bias.len(),
                want.inputs,
                want.outputs
            )));
        }
        out.push(encode_tensor(
            slot.weight_name(),
            slot.weight_shape(),
            &layer.weight,
            precision,
        )?);
        out.push(encode_tensor(
            slot.bias_name(),
            vec![want.outputs],
            &layer.bias,
            precision,
        )?);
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
    bad: &'a Problem<'a>,
}

impl TensorReader<'_, '_> {
    fn read(&self, name: &str, shape: &[usize], what: &str) -> Result<Vec<f32>> {
        let view = self.tensors.tensor(name).map_err(|_| {
            self.bad.err(format!(
                "missing tensor {name} (the metadata describes {what})"
            ))
        })?;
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
        if view.shape() != shape {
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
        let expected: usize = shape.iter().product();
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

    fn layer(&self, slot: &LayerSlot, what: &str) -> Result<Dense> {
        let (inputs, outputs) = (slot.layer.inputs, slot.layer.outputs);
        let weight = self.read(&slot.weight_name(), &slot.weight_shape(), what)?;
        let bias = self.read(&slot.bias_name(), &[outputs], what)?;
        Ok(Dense {
            inputs,
            outputs,
            weight,
            bias,
        })
    }
}

/// Turns a safetensors parse error into a message that says what is wrong with the file.
fn describe_container_error(bytes: &[u8], e: &SafeTensorError) -> String {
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

impl NifFile {
    /// A file for `scene` with default metadata at `precision`.
    pub fn new(scene: Scene, precision: Precision) -> Self {
        Self {
            scene,
            meta: Metadata::new(precision),
        }
    }

    /// Serialises the scene and metadata, storing weights at `self.meta.precision`. Fails (rather
    /// than writing a file that would not load) on an invalid scene, a non-finite weight, a weight
    /// that overflows f16, or free-form metadata that is not a JSON object.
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
        let value = match &scene.value {
            ValueField::Analytic(field) => ValueHeader::Analytic {
                field: field.clone(),
            },
            ValueField::Net(net) => {
                let slots = value_slots(&net.spec);
                check_layer_count(&slots, net.layers().count(), "value")?;
                encode_layers(&slots, net.layers(), precision, &mut tensors)?;
                ValueHeader::Neural(net.spec)
            }
        };
        let domain = match &scene.domain {
            DomainSdf::Analytic(sdf) => DomainHeader::Analytic { sdf: sdf.clone() },
            DomainSdf::Net(net) => {
                let slots = domain_slots(&net.spec);
                check_layer_count(&slots, net.layers().count(), "domain")?;
                encode_layers(&slots, net.layers(), precision, &mut tensors)?;
                DomainHeader::Neural(net.spec)
            }
        };
        scene.validate()?;
        let header = Header {
            format_version: FORMAT_VERSION,
            value,
            domain,
            normalisation: scene.norm,
            iso: scene.iso,
            lipschitz: scene.lipschitz,
            step_delta: scene.step_delta,
            precision,
            provenance: self.meta.provenance.clone(),
            training: self.meta.training.clone(),
            metrics: self.meta.metrics.clone(),
        };
        let json = serde_json::to_string(&header)
            .map_err(|e| Error::InvalidScene(format!("cannot encode weight-file metadata: {e}")))?;
        let views = tensors
            .iter()
            .map(|t| {
                TensorView::new(precision.dtype(), t.shape.clone(), &t.data)
                    .map(|v| (t.name.as_str(), v))
            })
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|e| Error::InvalidNetwork(format!("cannot lay out tensors: {e}")))?;
        let info = HashMap::from([(METADATA_KEY.to_string(), json)]);
        safetensors::serialize(views, Some(info))
            .map_err(|e| Error::InvalidNetwork(format!("cannot serialise tensors: {e}")))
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
        let doc: serde_json::Value = serde_json::from_str(json).map_err(|e| {
            bad.err(format!(
                "the \"{METADATA_KEY}\" metadata is not valid JSON: {e}"
            ))
        })?;
        let header = parse_header(doc, &bad)?;

        // Check the architectures before reading tensors, so a silly spec is reported as such
        // and nothing is allocated from it.
        let mut expected: HashSet<String> = HashSet::new();
        let reader = TensorReader {
            tensors: &tensors,
            precision: header.precision,
            bad: &bad,
        };
        let value = match header.value {
            ValueHeader::Analytic { field } => ValueField::Analytic(field),
            ValueHeader::Neural(spec) => {
                spec.validate()
                    .map_err(|e| bad.err(format!("value network: {e}")))?;
                let what = format!(
                    "a value network of width {}, {} blocks, {} inputs",
                    spec.width,
                    spec.blocks,
                    spec.inputs()
                );
                let slots = value_slots(&spec);
                let mut layers = Vec::with_capacity(slots.len());
                for slot in &slots {
                    layers.push(reader.layer(slot, &what)?);
                    expected.insert(slot.weight_name());
                    expected.insert(slot.bias_name());
                }
                ValueField::Net(
                    ValueNet::from_layers(spec, layers)
                        .map_err(|e| bad.err(format!("value network: {e}")))?,
                )
            }
        };
        let domain = match header.domain {
            DomainHeader::Analytic { sdf } => DomainSdf::Analytic(sdf),
            DomainHeader::Neural(spec) => {
                spec.validate()
                    .map_err(|e| bad.err(format!("domain network: {e}")))?;
                let what = format!(
                    "a domain network of {} hidden layers of width {}",
                    spec.hidden_layers, spec.width
                );
                let slots = domain_slots(&spec);
                let mut layers = Vec::with_capacity(slots.len());
                for slot in &slots {
                    layers.push(reader.layer(slot, &what)?);
                    expected.insert(slot.weight_name());
                    expected.insert(slot.bias_name());
                }
                DomainSdf::Net(
                    DomainNet::from_layers(spec, layers)
                        .map_err(|e| bad.err(format!("domain network: {e}")))?,
                )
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
            source,
        })
    }

    /// Reads and validates a weight file (see [`Self::from_bytes`]).
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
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
    /// byte budget: the parameters at `precision`, [`TENSOR_HEADER_ESTIMATE`] per tensor and
    /// [`HEADER_ESTIMATE`] for the metadata document (`None` = an analytic role). It errs high by
    /// up to a few hundred bytes unless the free-form metadata is large; the exact size is
    /// `to_bytes()?.len()`.
    pub fn bytes_estimate(
        value: Option<&ValueNetSpec>,
        domain: Option<&DomainNetSpec>,
        precision: Precision,
    ) -> usize {
        // Two tensors (weights, biases) per layer.
        let v = value.map_or((0, 0), |s| (s.parameters(), 2 * s.layers().len()));
        let d = domain.map_or((0, 0), |s| (s.parameters(), 2 * s.layers().len()));
        (v.0 + d.0) * precision.bytes() + (v.1 + d.1) * TENSOR_HEADER_ESTIMATE + HEADER_ESTIMATE
    }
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

    /// Decomposes a safetensors file into its tensors and metadata map.
    fn explode(bytes: &[u8]) -> (Vec<RawTensor>, HashMap<String, String>) {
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

    /// A good neural file with its tensors and metadata document edited.
    fn edited(
        edit_tensors: impl FnOnce(&mut Vec<RawTensor>),
        edit_doc: impl FnOnce(&mut serde_json::Value),
    ) -> Vec<u8> {
        let bytes = neural_file(Precision::F32).to_bytes().unwrap();
        let (mut tensors, mut meta) = explode(&bytes);
        edit_tensors(&mut tensors);
        let mut doc: serde_json::Value = serde_json::from_str(&meta[METADATA_KEY]).unwrap();
        edit_doc(&mut doc);
        meta.insert(METADATA_KEY.into(), doc.to_string());
        assemble(&tensors, meta)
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
        assert_eq!(doc["format_version"], 1);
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
            let est = NifFile::bytes_estimate(v.as_ref(), d.as_ref(), f.meta.precision);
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
        assert!(p.contains("not a safetensors file"), "{p}");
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
        let bytes = edited(|_| {}, |d| d["format_version"] = 2.into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(
            p.contains("format_version 2") && p.contains("version 1"),
            "{p}"
        );
        let bytes = edited(|_| {}, |d| d["format_version"] = "one".into());
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("not supported"), "{p}");
        let bytes = edited(
            |_| {},
            |d| {
                d.as_object_mut().unwrap().remove("format_version");
            },
        );
        let p = problem(NifFile::from_bytes(&bytes, mem()));
        assert!(p.contains("no format_version"), "{p}");
    }

    #[test]
    fn bad_metadata_fields_are_named() {
        let bytes = edited(
            |_| {},
            |d| {
                d.as_object_mut().unwrap().remove("step_delta");
            },
        );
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
        let bytes = edited(
            |_| {},
            |d| {
                d.as_object_mut().unwrap().remove("training");
            },
        );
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

    #[test]
    fn error_names_the_path() {
        let e = NifFile::from_bytes(b"nonsense", Path::new("/data/x.nif")).unwrap_err();
        assert!(e.to_string().starts_with("/data/x.nif: "), "{e}");
    }
}
