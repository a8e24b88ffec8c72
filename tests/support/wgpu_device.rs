//! The wgpu device of the wgpu tests, or a clear failure: a machine without a Vulkan driver
//! (lavapipe comes with Debian's `mesa-vulkan-drivers`) gets a message saying so instead of a
//! crash deep inside wgpu, and a driver that never answers fails after a timeout instead of
//! hanging the test run. Included by each crate's wgpu tests with `#[path]`.

use std::path::Path;
use std::time::Duration;

use burn::prelude::*;

const HOW: &str = "the wgpu tests need a Vulkan driver; without a GPU install lavapipe: \
                   `apt-get install -y mesa-vulkan-drivers libvulkan1` (what .ci/run does)";

/// How long the first kernel may take (lavapipe compiles it on the CPU).
const FIRST_OP_TIMEOUT: Duration = Duration::from_secs(600);

/// Why Vulkan cannot work here, if that can be told without starting it.
fn vulkan_missing() -> Option<String> {
    let loader = [
        "/usr/lib/x86_64-linux-gnu/libvulkan.so.1",
        "/usr/lib/aarch64-linux-gnu/libvulkan.so.1",
        "/usr/lib64/libvulkan.so.1",
        "/usr/lib/libvulkan.so.1",
        "/usr/local/lib/libvulkan.so.1",
    ];
    if std::env::var_os("LD_LIBRARY_PATH").is_none()
        && !loader.iter().any(|p| Path::new(p).exists())
    {
        return Some(format!("no Vulkan loader (libvulkan.so.1) found; {HOW}"));
    }
    let icd_env = ["VK_ICD_FILENAMES", "VK_DRIVER_FILES"]
        .iter()
        .any(|v| std::env::var_os(v).is_some());
    let icd_dirs = [
        "/usr/share/vulkan/icd.d",
        "/etc/vulkan/icd.d",
        "/usr/local/share/vulkan/icd.d",
    ];
    let has_icd = icd_dirs.iter().any(|d| {
        std::fs::read_dir(d).is_ok_and(|mut e| {
            e.any(|f| f.is_ok_and(|f| f.path().extension().is_some_and(|x| x == "json")))
        })
    });
    if !icd_env && !has_icd {
        return Some(format!(
            "no Vulkan driver manifest (icd.d/*.json) found; {HOW}"
        ));
    }
    None
}

/// A wgpu device that has run one operation.
pub fn wgpu_device() -> Device {
    if let Some(why) = vulkan_missing() {
        panic!("{why}");
    }
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let started = std::panic::catch_unwind(|| {
            let device = Device::wgpu(Default::default());
            let x = Tensor::<1>::from_floats([1.0, 2.0], &device);
            let _ = (x * 2.0).into_data();
            device
        });
        let _ = tx.send(started.map_err(|e| {
            e.downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into())
        }));
    });
    match rx.recv_timeout(FIRST_OP_TIMEOUT) {
        Ok(Ok(device)) => device,
        Ok(Err(why)) => panic!("wgpu did not start ({why}); {HOW}"),
        Err(_) => panic!(
            "wgpu's first operation did not finish in {} s; is the Vulkan driver working? {HOW}",
            FIRST_OP_TIMEOUT.as_secs()
        ),
    }
}
