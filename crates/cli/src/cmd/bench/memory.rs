//! Resident memory of this process over a stretch of work, from Linux's `/proc/self`: the size
//! before it and the peak during it. Elsewhere every figure is `None`.

/// The kernel's view of this process.
const PROC_SELF: &str = "/proc/self";

/// The resident size (MB) after setting the peak mark to it (`/proc/self/clear_refs`, Linux
/// 4.0 and later); `None` where that is not available.
pub fn start() -> Option<f64> {
    std::fs::write(format!("{PROC_SELF}/clear_refs"), "5").ok()?;
    status_mb("VmRSS")
}

/// The peak resident size (MB) since [`start`].
pub fn peak() -> Option<f64> {
    status_mb("VmHWM")
}

/// Line `key` of `/proc/self/status` (kB there) in MB.
fn status_mb(key: &str) -> Option<f64> {
    let status = std::fs::read_to_string(format!("{PROC_SELF}/status")).ok()?;
    status.lines().find_map(|line| {
        let kb: f64 = line
            .strip_prefix(key)?
            .strip_prefix(':')?
            .split_whitespace()
            .next()?
            .parse()
            .ok()?;
        Some(kb / 1024.0)
    })
}

/// Table cells `before | peak | growth` (MB) of one side; dashes where unmeasured.
pub fn cells(span: Option<(f64, f64)>) -> String {
    match span {
        Some((before, peak)) => format!("{before:.0} | {peak:.0} | {:.0}", peak - before),
        None => "- | - | -".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_covers_an_allocation_made_after_the_start() {
        let Some(before) = start() else {
            return; // Not Linux, or no clear_refs: nothing to measure.
        };
        // 64 MB, every page written so that it is resident.
        let block = vec![1u8; 64 << 20];
        std::hint::black_box(&block);
        let peak = peak().expect("VmHWM beside VmRSS");
        assert!(peak >= before + 60.0, "before {before} MB, peak {peak} MB");
        assert_eq!(cells(Some((10.0, 25.0))), "10 | 25 | 15");
        assert_eq!(cells(None), "- | - | -");
    }
}
