//! What memory the machine can still give, for the checks that refuse work that cannot fit
//! (a CPU frame, a dataset to compress) before allocating it, with an error that names the need.

/// The memory this process can still be given: the least of the system's (Linux:
/// `MemAvailable` of `/proc/meminfo`), its control group's room (cgroup v2 `memory.max` less
/// `memory.current`, or v1's limit less usage: a container's or a batch job's limit, which the
/// system's figure does not show) and its address-space limit's room (`ulimit -v`: the limit of
/// `/proc/self/limits` less `VmSize`). `None` elsewhere or when none can be read.
pub fn available_memory() -> Option<u64> {
    least_room(|p| std::fs::read_to_string(p).ok())
}

/// [`available_memory`] from the files as `read` gives them (a path to its text).
fn least_room(read: impl Fn(&str) -> Option<String>) -> Option<u64> {
    let system = read("/proc/meminfo").and_then(|s| mem_available(&s));
    let cgroup = room(
        read("/sys/fs/cgroup/memory.max"),
        read("/sys/fs/cgroup/memory.current"),
    )
    .or_else(|| {
        room(
            read("/sys/fs/cgroup/memory/memory.limit_in_bytes"),
            read("/sys/fs/cgroup/memory/memory.usage_in_bytes"),
        )
    });
    let address = read("/proc/self/limits").and_then(|limits| {
        address_space_room(&limits, &read("/proc/self/status").unwrap_or_default())
    });
    [system, cgroup, address].into_iter().flatten().min()
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
fn mem_available(info: &str) -> Option<u64> {
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// A limit less what is used, both in bytes as a control group's files hold them (`max`, or a
/// number); `None` without a limit.
fn room(limit: Option<String>, used: Option<String>) -> Option<u64> {
    let limit: u64 = limit?.trim().parse().ok()?;
    let used: u64 = used.and_then(|u| u.trim().parse().ok()).unwrap_or(0);
    Some(limit.saturating_sub(used))
}

/// The soft `Max address space` of a `/proc/self/limits` text less the `VmSize` of a
/// `/proc/self/status` text; `None` when unlimited.
fn address_space_room(limits: &str, status: &str) -> Option<u64> {
    let line = limits
        .lines()
        .find(|l| l.starts_with("Max address space"))?;
    let soft: u64 = line
        .trim_start_matches("Max address space")
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    let vm_kib: u64 = status
        .lines()
        .find(|l| l.starts_with("VmSize:"))
        .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        .unwrap_or(0);
    Some(soft.saturating_sub(vm_kib.saturating_mul(1024)))
}

/// `bytes` as GiB with one decimal, for messages.
pub fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / f64::from(1u32 << 30))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_least_room_of_system_control_group_and_address_space() {
        assert_eq!(
            mem_available("MemTotal: 100 kB\nMemAvailable:   2048 kB\n"),
            Some(2 << 20)
        );
        assert_eq!(mem_available("MemTotal: 100 kB\n"), None);
        assert_eq!(room(Some("max\n".into()), Some("5\n".into())), None);
        assert_eq!(
            room(Some("1000000\n".into()), Some("250000\n".into())),
            Some(750_000)
        );
        assert_eq!(room(Some("10".into()), Some("20".into())), Some(0));
        let limits = "Limit                     Soft Limit           Hard Limit           Units\n\
                      Max address space         2048000000           unlimited            bytes\n";
        assert_eq!(
            address_space_room(limits, "VmSize:\t  1000 kB\n"),
            Some(2_048_000_000 - 1_024_000)
        );
        let unlimited =
            "Max address space         unlimited            unlimited            bytes\n";
        assert_eq!(address_space_room(unlimited, "VmSize: 1 kB\n"), None);
        // The least of the three, from one snapshot of the files (the live files change between
        // two reads, so comparing `available_memory` with a second read of them is a race).
        let files = |meminfo: &'static str, cgroup: bool, limits: &'static str| {
            move |path: &str| -> Option<String> {
                Some(
                    match path {
                        "/proc/meminfo" => meminfo,
                        "/sys/fs/cgroup/memory.max" if cgroup => "2147483648\n",
                        "/sys/fs/cgroup/memory.current" if cgroup => "536870912\n",
                        "/proc/self/limits" => limits,
                        "/proc/self/status" => "VmSize:\t 1048576 kB\n",
                        _ => return None,
                    }
                    .to_string(),
                )
            }
        };
        let meminfo = "MemTotal: 16777216 kB\nMemAvailable: 8388608 kB\n";
        let capped = "Max address space         4294967296           unlimited            bytes\n";
        assert_eq!(least_room(files(meminfo, false, unlimited)), Some(8 << 30));
        assert_eq!(least_room(files(meminfo, true, unlimited)), Some(3 << 29));
        assert_eq!(least_room(files(meminfo, false, capped)), Some(3 << 30));
        assert_eq!(least_room(files(meminfo, true, capped)), Some(3 << 29));
        assert_eq!(least_room(files("", false, unlimited)), None);
        assert!(available_memory().is_some() || !cfg!(target_os = "linux"));
    }
}
