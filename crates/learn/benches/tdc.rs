//! TDC pass over a 2,500-node tree on the plain-f32 path: pair evaluations per second.
//!
//! The committed TDC (`models/tdc`) on real states: the nodes are BELT's 2,500 goal samples
//! (`models/goals.json`, states of D_π) and the goal cycles through them, so the pair logits
//! are those a plan sees. Reported throughput is in pairs (elements) per second; `serial`
//! forces one thread.

use std::hint::black_box;

use belt_core::{NUM_BINS, TemporalDistance};
use belt_learn::Tdc;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

mod common;
use common::{goal_states, models};
fn bench(c: &mut Criterion) {
    let mut tdc = Tdc::load(models().join("tdc")).unwrap();
    let states = goal_states();
    let mut g = c.benchmark_group("tdc");
    let mut k = 0usize;
    g.bench_function("insert", |b| {
        b.iter(|| {
            k = (k + 1) % states.len();
            tdc.insert(black_box(&states[k])).unwrap();
            if tdc.len() > 10_000 {
                tdc.clear();
            }
        })
    });
    tdc.clear();
    for s in &states {
        tdc.insert(s).unwrap();
    }
    let n = states.len();
    let mut out = vec![[0f32; NUM_BINS]; n];
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function(format!("predict_{n}_parallel"), |b| {
        b.iter(|| {
            k = (k + 1) % n;
            tdc.predict(black_box(&states[k]), &mut out).unwrap();
            black_box(&out);
        })
    });
    tdc.set_parallel_threshold(usize::MAX);
    g.bench_function(format!("predict_{n}_serial"), |b| {
        b.iter(|| {
            k = (k + 1) % n;
            tdc.predict(black_box(&states[k]), &mut out).unwrap();
            black_box(&out);
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
