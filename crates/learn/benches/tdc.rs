//! TDC pass over a 2,500-node tree on the plain-f32 path: pair evaluations per second.
//!
//! Network: the default sizes (towers 23 → 256 → 256 → 64, pair head 128 → 10) on the
//! playground's 23 state entries; weights from a 1-step training run on random data.
//! Reported throughput is in pairs (elements) per second; `serial` forces one thread.

use std::hint::black_box;
use std::ops::ControlFlow;

use belt_core::{NUM_BINS, TemporalDistance};
use belt_learn::{LayoutInfo, PlayMeta, PlayWriter, Tdc, TdcConfig, train_tdc};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

const S: usize = 23;
const NODES: usize = 2_500;

fn trained(root: &std::path::Path) -> Tdc {
    let data = root.join("data");
    let meta = PlayMeta {
        layout: LayoutInfo {
            version: 1,
            hash: "bench".into(),
            names: (0..S).map(|i| format!("s{i}")).collect(),
        },
        action_low: vec![-1.0],
        action_high: vec![1.0],
        env_version: "bench".into(),
        seed: 0,
        control_hz: 30.0,
        generator: None,
    };
    let mut w = PlayWriter::create(&data, meta).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for _ in 0..4 {
        w.begin_episode();
        for _ in 0..300 {
            let s: Vec<f32> = (0..S).map(|_| rng.random_range(-1.0..1.0)).collect();
            w.push_step(&s, &[0.0]).unwrap();
        }
    }
    w.finish().unwrap();
    let cfg = TdcConfig {
        steps: 1,
        batch: 8,
        ..TdcConfig::default()
    };
    let rep = train_tdc(&cfg, &[data.as_path()], &root.join("out"), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    Tdc::load(rep.tdc_dir).unwrap()
}

fn bench(c: &mut Criterion) {
    let tmp = tempfile::tempdir().unwrap();
    let mut tdc = trained(tmp.path());
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let obs = |rng: &mut ChaCha8Rng| -> Vec<f32> {
        (0..S).map(|_| rng.random_range(-1.0..1.0)).collect()
    };
    let mut g = c.benchmark_group("tdc");
    g.bench_function("insert", |b| {
        let x = obs(&mut rng);
        b.iter(|| {
            tdc.insert(black_box(&x)).unwrap();
            if tdc.len() > 10_000 {
                tdc.clear();
            }
        })
    });
    tdc.clear();
    for _ in 0..NODES {
        tdc.insert(&obs(&mut rng)).unwrap();
    }
    let goal = obs(&mut rng);
    let mut out = vec![[0f32; NUM_BINS]; NODES];
    g.throughput(Throughput::Elements(NODES as u64));
    g.bench_function("predict_2500_parallel", |b| {
        b.iter(|| tdc.predict(black_box(&goal), &mut out).unwrap())
    });
    tdc.set_parallel_threshold(usize::MAX);
    g.bench_function("predict_2500_serial", |b| {
        b.iter(|| tdc.predict(black_box(&goal), &mut out).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
