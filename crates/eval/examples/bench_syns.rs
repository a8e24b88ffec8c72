//! Times the SYNS metrics (edges + point clouds) on one 376x1242 image, beside the Python
//! reference when `BASEBOOST_PYTHON` names a Python with numpy, scipy, OpenCV and scikit-image.
//!
//! `cargo run --release -p eval --example bench_syns [reps]`

fn main() {
    let reps = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    match eval::bench::run_report(reps) {
        Ok(report) => print!("{report}"),
        Err(e) => {
            eprintln!("bench_syns: {e}");
            std::process::exit(1);
        }
    }
}
