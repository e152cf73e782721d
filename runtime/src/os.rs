//! What the processes ask the operating system: memory, time stamps, signals.

/// (RSS, PSS) of a process in KiB, from `/proc/<pid>/smaps_rollup`.
pub fn memory_kib(pid: u32) -> Option<(f64, f64)> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    let field = |name: &str| {
        text.lines().find(|l| l.starts_with(name)).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse::<f64>().ok())
    };
    Some((field("Rss:")?, field("Pss:")?))
}

/// Seconds since the epoch as `YYYYmmdd-HHMMSS` (UTC).
pub fn timestamp() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0) as i64;
    civil(secs)
}

/// `secs` since the epoch as `YYYYmmdd-HHMMSS` (UTC).
fn civil(secs: i64) -> String {
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    // civil-from-days (H. Hinnant)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}-{:02}{:02}{:02}", rem / 3600, (rem % 3600) / 60, rem % 60)
}

/// Sends `sig` to `pid` (a child not reaped yet, or this process).
pub fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) touches no memory of this process.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// The kernel's clock ticks per second (`/proc/<pid>/stat`'s CPU times are in them).
pub fn clock_ticks_per_s() -> f64 {
    // SAFETY: sysconf reads a constant of the system.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 {
        t as f64
    } else {
        100.0
    }
}

/// The page size in KiB (`/proc/<pid>/stat`'s resident set is in pages).
pub fn page_kib() -> u64 {
    // SAFETY: sysconf reads a constant of the system.
    let p = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    if p > 0 {
        p as u64 / 1024
    } else {
        4
    }
}

/// Returns the heap's free memory to the system (glibc's `malloc_trim`).
pub fn trim_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only releases free heap pages; it touches no live allocation.
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_stamps_are_utc_calendar_dates() {
        assert_eq!(civil(0), "19700101-000000");
        assert_eq!(civil(951_782_400 + 3661), "20000229-010101");
        assert_eq!(civil(1_797_465_600), "20261217-000000");
    }

    #[test]
    fn this_process_has_memory() {
        let (rss, pss) = memory_kib(std::process::id()).expect("smaps_rollup of this process");
        assert!(rss > 100.0 && pss > 0.0 && pss <= rss + 1.0, "{rss} {pss}");
    }
}
