//! Refusing, before it is read or compressed, a dataset this machine cannot hold: an error that
//! names the memory needed and the memory available, instead of the process being killed part
//! way through (or the machine swapping for hours).
//!
//! The estimates are `nif compress`'s measured peaks (`bench/step11_memory.sh`, BENCHMARKS.md
//! "Peak memory of `nif compress` per sample"), rounded up:
//! - a grid: its points and values, 16 B a sample, and about 10 B a sample more while it is
//!   prepared and trained;
//! - a mesh: 16 B a point, 4 B per cell node (plus 9 B per cell when the kinds are mixed), and
//!   about 24 B a point while its boundary is extracted (a world-unit copy of the points and
//!   the per-point pass counts), plus the passes' fixed 16 MiB.

use std::path::Path;

use nif_core::memory::{available_memory, gib};

use crate::{Error, Result};

/// Bytes a grid sample takes in the dataset (its point and value).
pub(crate) const GRID_SAMPLE: u64 = 16;
/// Bytes a grid sample takes beyond the dataset while it is compressed.
pub(crate) const GRID_WORK: u64 = 10;
/// Bytes a mesh point takes in the dataset (its point and value).
pub(crate) const MESH_POINT: u64 = 16;
/// Bytes a cell node index takes.
pub(crate) const CELL_NODE: u64 = 4;
/// Bytes a mesh point takes beyond the dataset while it is compressed.
pub(crate) const MESH_WORK: u64 = 24;
/// The fixed part of a mesh's working memory (the bounded passes' buffers).
pub(crate) const MESH_FIXED: u64 = 16 << 20;

/// Fails when `need` bytes (what `what` says) exceed the memory the machine has available.
pub(crate) fn ensure(path: &Path, need: u64, what: &str) -> Result<()> {
    ensure_within(path, need, what, available_memory())
}

/// [`ensure`] against `available` bytes (`None`: unknown, nothing is refused).
pub(crate) fn ensure_within(
    path: &Path,
    need: u64,
    what: &str,
    available: Option<u64>,
) -> Result<()> {
    match available {
        Some(free) if need > free => Err(Error::BadInput(format!(
            "{}: {what} needs about {} of memory and this machine has {} available: free \
             memory, use a machine with more, or compress a subsampled or partitioned copy",
            path.display(),
            gib(need),
            gib(free)
        ))),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_need_beyond_what_is_available_is_refused_naming_both() {
        let p = Path::new("big.vtu");
        let e = ensure_within(p, 40 << 30, "reading this mesh", Some(8 << 30))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("big.vtu") && e.contains("40.0 GiB") && e.contains("8.0 GiB"),
            "{e}"
        );
        assert!(ensure_within(p, 1 << 30, "x", Some(8 << 30)).is_ok());
        assert!(ensure_within(p, u64::MAX, "x", None).is_ok());
    }
}
