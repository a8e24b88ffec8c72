//! Run-time backend selection: `--backend flex|ndarray|wgpu` maps to an explicit burn `Device`.
//!
//! `Device::default()` is never used because it prefers wgpu whenever wgpu is compiled in.

use anyhow::bail;
use burn::tensor::Device;

/// A backend compiled into this binary, chosen by name on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// burn-flex: SIMD + threads on the CPU (the default).
    Flex,
    /// burn-ndarray: deprecated upstream, forward only in practice (no bilinear backward).
    Ndarray,
    /// burn-wgpu (WGSL); lavapipe on machines without a GPU.
    Wgpu,
}

impl Backend {
    /// Every backend this binary was compiled with, in order of preference.
    pub fn compiled() -> Vec<Backend> {
        let mut v = Vec::new();
        if cfg!(feature = "flex") {
            v.push(Backend::Flex);
        }
        if cfg!(feature = "ndarray") {
            v.push(Backend::Ndarray);
        }
        if cfg!(feature = "wgpu") {
            v.push(Backend::Wgpu);
        }
        v
    }

    /// The lower-case name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Flex => "flex",
            Backend::Ndarray => "ndarray",
            Backend::Wgpu => "wgpu",
        }
    }

    /// The plain (inference) device of this backend; an error if it was not compiled in.
    pub fn device(self) -> anyhow::Result<Device> {
        match self {
            #[cfg(feature = "flex")]
            Backend::Flex => Ok(Device::flex()),
            // Deprecated upstream, but the design card's CPU backend for forward parity.
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            Backend::Ndarray => Ok(Device::ndarray()),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => Ok(Device::wgpu(Default::default())),
            #[allow(unreachable_patterns)]
            other => bail!(
                "backend `{}` is not compiled into this binary; rebuild with `--features {}`",
                other.name(),
                other.name()
            ),
        }
    }

    /// The autodiff (training) device of this backend.
    pub fn autodiff_device(self) -> anyhow::Result<Device> {
        Ok(self.device()?.autodiff())
    }
}
