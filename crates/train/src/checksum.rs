//! SHA-256 sums of a folder's files, in `sha256sum`'s own format (`SHA256SUMS`, so
//! `sha256sum -c SHA256SUMS` checks them by hand too). Checkpoints and the final weights of a
//! run carry one; a file whose bytes changed after it was written (a flipped bit, a truncation)
//! is found before it is loaded.

use std::io::Read;
use std::path::Path;

use sha2::{Digest, Sha256};

use crate::error::{Result, TrainError};

/// The sums file of a folder.
pub const SUMS: &str = "SHA256SUMS";

/// The hex SHA-256 of a file, read in 1 MiB pieces.
fn sha256(path: &Path) -> Result<String> {
    let mut file = std::fs::File::open(path).map_err(|e| TrainError::io(path, e))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buf).map_err(|e| TrainError::io(path, e))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

/// Writes `dir/SHA256SUMS` with the sums of `names` (files in `dir`), through a temporary file
/// renamed into place.
pub(crate) fn write_sums(dir: &Path, names: &[&str]) -> Result<()> {
    let mut text = String::new();
    for name in names {
        text.push_str(&format!("{}  {name}\n", sha256(&dir.join(name))?));
    }
    let tmp = dir.join(format!(".{SUMS}.tmp"));
    std::fs::write(&tmp, text).map_err(|e| TrainError::io(&tmp, e))?;
    let path = dir.join(SUMS);
    std::fs::rename(&tmp, &path).map_err(|e| TrainError::io(&path, e))
}

/// Checks `dir/name` against its line in `dir/SHA256SUMS`. A folder without the file (written
/// before checksums existed) passes with a warning; a file the sums do not list passes too
/// (only what was summed is claimed).
pub fn verify(dir: &Path, name: &str) -> Result<()> {
    let sums_path = dir.join(SUMS);
    let text = match std::fs::read_to_string(&sums_path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            tracing::warn!(folder = %dir.display(), "no {SUMS}: {name} is loaded unchecked");
            return Ok(());
        }
        Err(e) => return Err(TrainError::io(&sums_path, e)),
    };
    let Some(expected) = text.lines().find_map(|l| {
        let (sum, file) = l.split_once("  ")?;
        (file == name).then(|| sum.to_string())
    }) else {
        return Ok(());
    };
    let path = dir.join(name);
    let found = sha256(&path)?;
    if found != expected {
        return Err(TrainError::Corrupt {
            path,
            expected,
            found,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_bit_is_found_and_the_rest_pass() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("a.bin"), vec![7u8; 3000]).unwrap();
        std::fs::write(d.join("b.bin"), b"abc").unwrap();
        write_sums(d, &["a.bin", "b.bin"]).unwrap();
        // sha256sum's own value for "abc".
        let sums = std::fs::read_to_string(d.join(SUMS)).unwrap();
        assert!(
            sums.contains(
                "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad  b.bin"
            ),
            "{sums}"
        );
        verify(d, "a.bin").unwrap();
        verify(d, "b.bin").unwrap();
        verify(d, "unlisted.bin").unwrap();
        let mut a = std::fs::read(d.join("a.bin")).unwrap();
        a[1234] ^= 0x10;
        std::fs::write(d.join("a.bin"), &a).unwrap();
        let e = verify(d, "a.bin").unwrap_err();
        assert!(matches!(e, TrainError::Corrupt { .. }), "{e}");
        assert!(e.to_string().contains("a.bin"), "{e}");
        verify(d, "b.bin").unwrap();
    }
}
