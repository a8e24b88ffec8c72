//! `baseboost inspect-weights PATH`: what a `.pth` / `.safetensors` file holds and which network it
//! fits.

use std::path::PathBuf;

use anyhow::Context;
use burn::tensor::Device;
use model::weights;

/// Arguments of `inspect-weights`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A `.pth` (PyTorch) or `.safetensors` file, or a Monodepth2 weights folder.
    pub path: PathBuf,
    /// Print only the summary, not every tensor.
    #[arg(long)]
    pub summary: bool,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let files: Vec<PathBuf> = if args.path.is_dir() {
        let mut v: Vec<PathBuf> = std::fs::read_dir(&args.path)
            .with_context(|| format!("reading {}", args.path.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .is_some_and(|e| e == "pth" || e == "safetensors")
            })
            .collect();
        v.sort();
        v
    } else {
        vec![args.path.clone()]
    };
    if files.is_empty() {
        anyhow::bail!("{}: no .pth or .safetensors files", args.path.display());
    }
    // Identification builds small modules; the CPU device is always compiled in for it.
    let device = crate::backend::Backend::compiled()
        .first()
        .copied()
        .context("no backend compiled in")?
        .device()?;
    for file in files {
        inspect_one(&file, &device, args.summary)?;
    }
    Ok(())
}

fn inspect_one(file: &std::path::Path, device: &Device, summary: bool) -> anyhow::Result<()> {
    let tensors = weights::inspect(file)?;
    let elements: usize = tensors
        .iter()
        .map(|t| t.shape.iter().product::<usize>())
        .sum();
    println!(
        "{}: {} tensors, {} elements",
        file.display(),
        tensors.len(),
        elements
    );
    if !summary {
        for t in &tensors {
            println!("  {:<52} {:<8} {:?}", t.key, t.dtype, t.shape);
        }
    }
    let is_pth = file.extension().is_none_or(|e| e != "safetensors");
    if is_pth {
        match weights::identify_pth(file, device)? {
            Some(what) => println!("  fits: {what}"),
            None => println!("  fits: none of BaseBoost's ResNet networks (keys or shapes differ)"),
        }
    }
    Ok(())
}
