//! The output policy of every command that writes a file the user names: checked before any
//! work, an existing file is refused unless `--overwrite`, a path that is (or links to) one of the
//! command's inputs is always refused, and the file is written to a temporary sibling and renamed
//! into place, so a failure never leaves half a file and a symlink at the path is never followed.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

/// Refuses `out` if it is one of `inputs` or lies anywhere under an input folder (after
/// resolving links; a new file there too: nothing under the data root, the weights folder or
/// any other input is ever an output), or if it exists and `overwrite` is false, or if it is a
/// symbolic link.
pub fn check(out: &Path, overwrite: bool, inputs: &[&Path]) -> anyhow::Result<()> {
    let meta = std::fs::symlink_metadata(out);
    if let Ok(m) = &meta {
        if m.file_type().is_symlink() {
            bail!(
                "{} is a symbolic link; name the file itself, not a link",
                out.display()
            );
        }
        if m.is_dir() {
            bail!("{} is a folder, not a file", out.display());
        }
    }
    refuse_inputs(out, inputs)?;
    if meta.is_ok() && !overwrite {
        bail!("{} exists; pass --overwrite to replace it", out.display());
    }
    Ok(())
}

/// Refuses an output folder `dir` that is a symbolic link, an existing file, one of `inputs`
/// or inside an input folder; a missing folder is fine (it is created later).
pub fn check_dir(dir: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(dir) {
        if meta.file_type().is_symlink() {
            bail!(
                "{} is a symbolic link; name the folder itself, not a link",
                dir.display()
            );
        }
        if !meta.is_dir() {
            bail!("{} exists and is not a folder", dir.display());
        }
    }
    refuse_inputs(dir, inputs)
}

/// Refuses `out` when it is an input or lies under an input folder.
fn refuse_inputs(out: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    let resolved = resolve(out);
    for input in inputs {
        let input_resolved = resolve(input);
        if input_resolved == resolved {
            bail!(
                "{} is also an input of this command; it would be overwritten",
                out.display()
            );
        }
        if input_resolved.is_dir() && resolved.starts_with(&input_resolved) {
            bail!(
                "{} is inside {}, an input of this command; outputs never go into an input \
                 folder",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}

/// [`check`] for an optional output.
pub fn check_opt(out: Option<&Path>, overwrite: bool, inputs: &[&Path]) -> anyhow::Result<()> {
    out.map_or(Ok(()), |p| check(p, overwrite, inputs))
}

/// The absolute, link-free form of `p` where it exists (its parent's where only the parent does),
/// for comparing paths.
fn resolve(p: &Path) -> PathBuf {
    if let Ok(c) = p.canonicalize() {
        return c;
    }
    match (p.parent(), p.file_name()) {
        (Some(parent), Some(name)) => {
            let parent = if parent.as_os_str().is_empty() {
                Path::new(".")
            } else {
                parent
            };
            parent
                .canonicalize()
                .map(|d| d.join(name))
                .unwrap_or_else(|_| p.to_path_buf())
        }
        _ => p.to_path_buf(),
    }
}

/// Writes `bytes` to `out` through a temporary file in the same folder, renamed into place.
pub fn write(out: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    write_with(out, |tmp| {
        std::fs::write(tmp, bytes).with_context(|| format!("writing {}", tmp.display()))
    })
}

/// Writes several files as one: each to a temporary sibling first, and only once all are
/// written (a full disk shows here) are they renamed into place; on a failure every temporary
/// file is removed and no target is touched.
pub fn write_many(files: &[(&Path, Vec<u8>)]) -> anyhow::Result<()> {
    let mut staged: Vec<(PathBuf, &Path)> = Vec::with_capacity(files.len());
    let result = files.iter().try_for_each(|(out, bytes)| {
        let tmp = temporary(out)?;
        staged.push((tmp.clone(), out));
        std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))
    });
    if let Err(e) = result {
        for (tmp, _) in &staged {
            let _ = std::fs::remove_file(tmp);
        }
        return Err(e);
    }
    for (tmp, out) in &staged {
        std::fs::rename(tmp, out)
            .with_context(|| format!("moving {} to {}", tmp.display(), out.display()))?;
    }
    Ok(())
}

/// The temporary sibling a file is written to before it is renamed onto `out`.
fn temporary(out: &Path) -> anyhow::Result<PathBuf> {
    let name = out
        .file_name()
        .with_context(|| format!("{} names no file", out.display()))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp-{}", std::process::id()));
    Ok(out.with_file_name(tmp_name))
}

/// Runs `fill` on a temporary path in `out`'s folder, then renames the result onto `out`; the
/// temporary file is removed when either step fails.
pub fn write_with(
    out: &Path,
    fill: impl FnOnce(&Path) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let tmp = temporary(out)?;
    let result = fill(&tmp).and_then(|()| {
        std::fs::rename(&tmp, out)
            .with_context(|| format!("moving {} to {}", tmp.display(), out.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("baseboost-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("scratch dir");
        d
    }

    #[test]
    fn an_existing_file_needs_overwrite_and_an_input_is_never_replaced() {
        let d = scratch("policy");
        let weights = d.join("encoder.pth");
        std::fs::write(&weights, b"weights").expect("write");
        let new = d.join("report.json");
        check(&new, false, &[&weights]).expect("a new file is fine");
        write(&new, b"{}").expect("written");
        assert_eq!(std::fs::read(&new).expect("read"), b"{}");
        assert!(check(&new, false, &[&weights]).is_err(), "exists");
        check(&new, true, &[&weights]).expect("replaced with --overwrite");
        // The input itself, directly or through `..`, even with --overwrite.
        let via_dots = d.join("sub").join("..").join("encoder.pth");
        std::fs::create_dir_all(d.join("sub")).expect("sub");
        for p in [&weights, &via_dots] {
            let e = check(p, true, &[&weights]).expect_err("an input");
            assert!(e.to_string().contains("input"), "{e}");
        }
        assert_eq!(std::fs::read(&weights).expect("read"), b"weights");
        // A file inside an input folder (a weights folder) is an input too.
        let e = check(&weights, true, &[&d]).expect_err("inside an input folder");
        assert!(e.to_string().contains("input"), "{e}");
        // So is a new file there, or a folder.
        let e = check(&d.join("new.json"), false, &[&d]).expect_err("a new file in an input");
        assert!(e.to_string().contains("inside"), "{e}");
        let e = check_dir(&d.join("sub"), &[&d]).expect_err("a folder in an input");
        assert!(e.to_string().contains("inside"), "{e}");
        check_dir(&scratch("elsewhere"), &[&d]).expect("a folder outside the inputs");
    }

    #[cfg(unix)]
    #[test]
    fn a_link_is_refused_even_dangling() {
        let d = scratch("link");
        let link = d.join("out.json");
        std::os::unix::fs::symlink(d.join("elsewhere.json"), &link).expect("symlink");
        let e = check(&link, true, &[]).expect_err("a link");
        assert!(e.to_string().contains("symbolic link"), "{e}");
        assert!(!d.join("elsewhere.json").exists());
        let dir_link = d.join("out");
        std::os::unix::fs::symlink(&d, &dir_link).expect("symlink");
        let e = check_dir(&dir_link, &[]).expect_err("a folder link");
        assert!(e.to_string().contains("symbolic link"), "{e}");
    }
}
