//! `baseboost completions SHELL` and `baseboost man`: shell completion scripts and roff manual
//! pages, generated from the same clap definitions the parser uses, so they never drift.

use std::path::PathBuf;

use anyhow::Context;

/// Arguments of `completions`.
#[derive(clap::Args, Debug)]
pub struct CompletionsArgs {
    /// The shell: bash, zsh, fish, elvish or powershell.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

/// Arguments of `man`.
#[derive(clap::Args, Debug)]
pub struct ManArgs {
    /// Write `baseboost.1` and one `baseboost-<command>.1` per command into this folder
    /// (made if missing) instead of printing `baseboost.1`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace pages already in `--out`.
    #[arg(long, requires = "out")]
    pub overwrite: bool,
}

/// Prints the completion script of `args.shell` for `command` to stdout.
pub fn completions(args: CompletionsArgs, mut command: clap::Command) -> anyhow::Result<()> {
    let name = command.get_name().to_string();
    clap_complete::generate(args.shell, &mut command, name, &mut std::io::stdout());
    Ok(())
}

/// Prints the manual page of `command`, or writes one page per subcommand into `args.out`.
pub fn man(args: ManArgs, command: clap::Command) -> anyhow::Result<()> {
    let Some(dir) = args.out else {
        return clap_mangen::Man::new(command)
            .render(&mut std::io::stdout())
            .context("writing the manual page");
    };
    crate::output::check_dir(&dir, &[])?;
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let existing = std::fs::read_dir(&dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| {
            let n = p.file_name().map(|n| n.to_string_lossy().into_owned());
            n.is_some_and(|n| n.starts_with("baseboost") && n.ends_with(".1"))
        });
    if let (Some(page), false) = (existing, args.overwrite) {
        anyhow::bail!(
            "{}: a manual page is already there; pass --overwrite to replace the pages",
            page.display()
        );
    }
    clap_mangen::generate_to(command, &dir)
        .with_context(|| format!("writing manual pages into {}", dir.display()))?;
    println!("manual pages in {}", dir.display());
    Ok(())
}
