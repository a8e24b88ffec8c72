use burn::prelude::*;
use model::depth_model::{Backbone, DepthModel};
use std::time::Instant;
fn med<F: FnMut()>(mut f: F) -> f64 {
    f();
    let mut v: Vec<f64> = (0..3)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[1]
}
fn main() {
    let ad = Device::flex().autodiff();
    let net = DepthModel::init(Backbone::Resnet18, 64, &ad);
    let pose = model::pose_net::PoseNetConfig::new().init(&ad);
    for b in [std::env::args().nth(1).unwrap().parse::<usize>().unwrap()] {
        let x = Tensor::<4>::random(
            [b, 3, 192, 640],
            burn::tensor::Distribution::Uniform(0.0, 1.0),
            &ad,
        );
        let mut tf = 0.0;
        let t = med(|| {
            let s = Instant::now();
            let d = net.forward(x.clone());
            let l = d
                .into_iter()
                .map(|d| d.mean())
                .reduce(|a, b| a + b)
                .unwrap();
            tf = s.elapsed().as_secs_f64() * 1e3;
            let _ = l.backward();
        });
        println!("depth b{b}: fwd {tf:.0} fwd+bwd {t:.0} ms");
        let p = Tensor::<4>::random(
            [b, 6, 192, 640],
            burn::tensor::Distribution::Uniform(0.0, 1.0),
            &ad,
        );
        let t = med(|| {
            let s = Instant::now();
            let (a, tr) = pose.forward(p.clone());
            let l = a.mean() + tr.mean();
            tf = s.elapsed().as_secs_f64() * 1e3;
            let _ = l.backward();
        });
        println!("pose b{b}: fwd {tf:.0} fwd+bwd {t:.0} ms");
    }
}
