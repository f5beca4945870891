//! The `.nif` weight file: safetensors tensors plus a JSON metadata document (DESIGN.md,
//! "Weight files"). Written by the helper that owns this module.
