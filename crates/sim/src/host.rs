//! What the host machine leaves this process: the one part of the simulation crate that
//! reads the system (never `env`, whose runs are functions of their inputs alone).

/// The memory this process may still take: the least of the machine's available
/// memory, what its address-space limit (`ulimit -v`, RLIMIT_AS) leaves beyond what it
/// has mapped, and what its cgroup's `memory.max` leaves beyond `memory.current`. (With
/// MemAvailable alone, a job past `ulimit -v` aborted the process mid-sweep.)
pub fn available_memory() -> Option<u64> {
    let kib_field = |text: &str, name: &str| -> Option<u64> {
        let line = text.lines().find(|l| l.starts_with(name))?;
        line.split_whitespace()
            .nth(1)?
            .parse::<u64>()
            .ok()
            .map(|k| k * 1024)
    };
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
    let mut available = kib_field(&meminfo, "MemAvailable:")?;
    if let (Ok(limits), Ok(status)) = (
        std::fs::read_to_string("/proc/self/limits"),
        std::fs::read_to_string("/proc/self/status"),
    ) {
        let soft = limits
            .lines()
            .find(|l| l.starts_with("Max address space"))
            .and_then(|l| l.split_whitespace().nth(3))
            .and_then(|v| v.parse::<u64>().ok());
        if let (Some(limit), Some(mapped)) = (soft, kib_field(&status, "VmSize:")) {
            available = available.min(limit.saturating_sub(mapped));
        }
    }
    if let Some(dir) = std::fs::read_to_string("/proc/self/cgroup")
        .ok()
        .and_then(|text| {
            text.lines()
                .find_map(|l| l.strip_prefix("0::").map(str::to_string))
        })
    {
        let dir = std::path::Path::new("/sys/fs/cgroup").join(dir.trim_start_matches('/'));
        let read = |name: &str| {
            std::fs::read_to_string(dir.join(name))
                .ok()
                .and_then(|v| v.trim().parse::<u64>().ok())
        };
        if let (Some(max), Some(current)) = (read("memory.max"), read("memory.current")) {
            available = available.min(max.saturating_sub(current));
        }
    }
    Some(available)
}
