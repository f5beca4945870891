//! What memory the machine can still give, for the checks that refuse work that cannot fit
//! (a CPU frame, a dataset to compress) before allocating it, with an error that names the need.

/// The memory the system can still give (Linux: `MemAvailable` of `/proc/meminfo`; `None`
/// elsewhere or when it cannot be read).
pub fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// `bytes` as GiB with one decimal, for messages.
pub fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / f64::from(1u32 << 30))
}
