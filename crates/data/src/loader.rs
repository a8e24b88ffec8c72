//! A prefetching parallel loader: a background thread decodes and resizes each batch on its own
//! rayon pool and keeps up to `prefetch` batches ready in a bounded channel, so the training step
//! does not wait on decoding. Batches come out in the given order and are deterministic (each
//! sample's randomness depends only on `(seed, epoch, index)`).

use std::sync::Arc;
use std::sync::mpsc::{Receiver, sync_channel};
use std::thread::JoinHandle;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::dataset::{Dataset, FrameRequest, Sample, sample_seed};
use crate::error::{DataError, Result};

/// Loader settings.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct LoaderConfig {
    /// Samples per batch.
    pub batch_size: usize,
    /// Drop a last incomplete batch (MD2 trains with `drop_last=True`).
    pub drop_last: bool,
    /// Batches kept ready ahead of the consumer.
    pub prefetch: usize,
    /// Decoding threads.
    pub workers: usize,
}

impl Default for LoaderConfig {
    fn default() -> Self {
        Self {
            batch_size: 12,
            drop_last: true,
            prefetch: 2,
            workers: 2,
        }
    }
}

/// An epoch's worth of `(sample index, frame request)` in the order they are to be served.
pub type Plan = Vec<(usize, FrameRequest)>;

/// Shuffled sample order for an epoch, deterministic in `(seed, epoch)`.
pub fn shuffled_indices(len: usize, seed: u64, epoch: u64) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..len).collect();
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(sample_seed(
        seed,
        epoch,
        u64::MAX,
    )));
    idx
}

/// Iterator over prefetched batches; dropping it stops the background thread.
pub struct Loader {
    rx: Option<Receiver<Result<Vec<Sample>>>>,
    handle: Option<JoinHandle<()>>,
    num_batches: usize,
}

impl std::fmt::Debug for Loader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Loader")
            .field("num_batches", &self.num_batches)
            .finish()
    }
}

impl Loader {
    /// Starts loading `plan` for `epoch` in the background.
    pub fn spawn(
        dataset: Arc<Dataset>,
        plan: Plan,
        epoch: u64,
        config: &LoaderConfig,
    ) -> Result<Self> {
        if config.batch_size == 0 {
            return Err(DataError::Config("batch_size must be at least 1".into()));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.workers.max(1))
            .thread_name(|i| format!("data-loader-{i}"))
            .build()
            .map_err(|e| DataError::Config(format!("cannot start loader threads: {e}")))?;
        let mut batches: Vec<Plan> = plan.chunks(config.batch_size).map(<[_]>::to_vec).collect();
        if config.drop_last && batches.last().is_some_and(|b| b.len() < config.batch_size) {
            batches.pop();
        }
        let num_batches = batches.len();
        let (tx, rx) = sync_channel(config.prefetch.max(1));
        let handle = std::thread::Builder::new()
            .name("data-loader".into())
            .spawn(move || {
                for batch in batches {
                    let loaded: Result<Vec<Sample>> = pool.install(|| {
                        batch
                            .par_iter()
                            .map(|(i, req)| dataset.sample(*i, req, epoch))
                            .collect()
                    });
                    let failed = loaded.is_err();
                    if tx.send(loaded).is_err() || failed {
                        return;
                    }
                }
            })
            .map_err(|e| DataError::Config(format!("cannot start loader thread: {e}")))?;
        Ok(Self {
            rx: Some(rx),
            handle: Some(handle),
            num_batches,
        })
    }

    /// Number of batches this loader will yield.
    pub fn num_batches(&self) -> usize {
        self.num_batches
    }
}

impl Iterator for Loader {
    type Item = Result<Vec<Sample>>;

    fn next(&mut self) -> Option<Self::Item> {
        self.rx.as_ref()?.recv().ok()
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        // Closing the channel first lets a blocked producer exit.
        self.rx.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
