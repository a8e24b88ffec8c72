//! Which build made a run, where and when: written into `results.json` and shown on the report
//! page, so a number can be traced to its code.

use serde::Serialize;

/// `0.1.0 (commit 0123456789ab, clean)`: `--version` and the provenance's `version`.
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("BASEBOOST_COMMIT"),
    ", ",
    env!("BASEBOOST_TREE"),
    ")"
);

/// The build and the invocation of a run.
#[derive(Debug, Clone, Serialize)]
pub struct Provenance {
    /// Package version, commit and tree state ([`VERSION`]).
    pub version: &'static str,
    /// The commit the binary was built from (`unknown` outside a git checkout).
    pub commit: &'static str,
    /// `clean`, `dirty` (tracked files differed from the commit at build time) or `unknown`.
    pub tree: &'static str,
    /// The command line, as given.
    pub command_line: Vec<String>,
    /// The machine's host name (`unknown` where it cannot be read).
    pub host: String,
    /// When the run was invoked, UTC (RFC 3339).
    pub started_utc: String,
}

impl Provenance {
    /// The provenance of this process, stamped now.
    pub fn now() -> Self {
        Self {
            version: VERSION,
            commit: env!("BASEBOOST_COMMIT"),
            tree: env!("BASEBOOST_TREE"),
            command_line: std::env::args().collect(),
            host: host_name(),
            started_utc: rfc3339_utc(std::time::SystemTime::now()),
        }
    }
}

fn host_name() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .or_else(|| {
            let out = std::process::Command::new("hostname").output().ok()?;
            out.status
                .success()
                .then(|| String::from_utf8_lossy(&out.stdout).into_owned())
        })
        .or_else(|| std::env::var("COMPUTERNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// `2026-12-22T08:52:44Z` (whole seconds).
fn rfc3339_utc(t: std::time::SystemTime) -> String {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, UNIX_EPOCH};

    #[test]
    fn utc_dates_read_like_rfc3339() {
        assert_eq!(rfc3339_utc(UNIX_EPOCH), "1970-01-01T00:00:00Z");
        // 2000-02-29 (a leap day of a century year) and 2026-12-22T08:52:44Z.
        let at = |s| rfc3339_utc(UNIX_EPOCH + Duration::from_secs(s));
        assert_eq!(at(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(at(1_797_929_564), "2026-12-22T08:52:44Z");
    }

    #[test]
    fn the_version_names_the_commit() {
        assert!(VERSION.starts_with(env!("CARGO_PKG_VERSION")));
        assert!(VERSION.contains("commit "), "{VERSION}");
    }
}
