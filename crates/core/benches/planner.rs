//! Planner benchmarks: loop overhead per iteration, selector cost against tree size, and the
//! maze TDC's batched pass in pairs per second.
//!
//! `make bench` (or `cargo bench -p belt-core`). Figures are per machine; compare ratios.

use belt_core::maze::{Lamp, MazeState, MazeTdc, World};
use belt_core::*;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

/// The cheapest possible domain, so that the measured time is the planner's own: a task is a
/// number, an edge adds it (end state only), success never happens.
struct Scalar;
impl TaskSampler for Scalar {
    type Task = f32;
    fn sample(&mut self, rng: &mut PlanRng) -> f32 {
        rng.random::<f32>()
    }
}
struct Add;
impl Propagator<[f32; 1], f32> for Add {
    fn propagate(
        &mut self,
        from: &[f32; 1],
        t: &f32,
        _: u32,
        _: &mut PlanRng,
    ) -> Result<Edge<[f32; 1]>, BoxError> {
        Ok(Edge::end_only([from[0] + t]))
    }
}
struct Never;
impl SuccessDetector<[f32; 1]> for Never {
    type Progress = ();
    fn start(&self, _: &[f32; 1]) {}
    fn advance(&self, _: &(), _: &[f32; 1], _: &[[f32; 1]]) {}
    fn is_success(&self, _: &()) -> bool {
        false
    }
}

fn iteration_overhead(c: &mut Criterion) {
    const SAMPLES: usize = 10_000;
    let mut g = c.benchmark_group("planner");
    g.throughput(Throughput::Elements(SAMPLES as u64));
    g.bench_function("iteration_overhead_10k", |b| {
        let cfg = PlannerConfig {
            samples: SAMPLES,
            ..PlannerConfig::default()
        };
        let mut belt = Belt::new(cfg, Scalar, Add, Uniform::new(), Never).unwrap();
        let mut rng = PlanRng::seed_from_u64(0);
        b.iter(|| black_box(belt.plan([0.0f32], &mut rng).unwrap().stats.nodes));
    });
    g.finish();
}

/// Plausible maze observations: positions anywhere, lamp sets that the chain can produce.
fn maze_states(n: usize, rng: &mut PlanRng) -> Vec<MazeState> {
    let masks = [
        0u8, 0b00001, 0b00011, 0b00111, 0b01111, 0b11111, 0b00010, 0b10011,
    ];
    (0..n)
        .map(|_| {
            let mut s = MazeState::at(rng.random_range(0.1..9.9), rng.random_range(0.1..9.9));
            let m = masks[rng.random_range(0..masks.len())];
            for l in Lamp::ALL {
                if m & l.bit() != 0 {
                    s.0[l.obs_index()] = 1.0;
                }
            }
            s
        })
        .collect()
}

fn selector_scaling(c: &mut Criterion) {
    let world = Arc::new(World::default());
    let mut g = c.benchmark_group("select");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    for n in [1_000usize, 10_000, 100_000] {
        let mut rng = PlanRng::seed_from_u64(n as u64);
        let nodes = maze_states(n, &mut rng);
        let goals = maze_states(64, &mut rng);
        let selectors: Vec<Box<dyn Selector>> = vec![
            Box::new(TdcCutoff::new(MazeTdc::new(world.clone()), 64.0).unwrap()),
            Box::new(NearestL2::new()),
            Box::new(Uniform::new()),
        ];
        for mut sel in selectors {
            for (i, s) in nodes.iter().enumerate() {
                sel.insert(NodeId(i as u32), &s.0, i as u64).unwrap();
            }
            let name = sel.name();
            let mut k = 0usize;
            // One selection per iteration. The TDC-cutoff selector visits the nodes in cost
            // order and stops past the cheapest eligible one, so its time is not n pairs'.
            g.throughput(Throughput::Elements(1));
            g.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
                b.iter(|| {
                    k = (k + 1) % goals.len();
                    black_box(sel.select(Some(&goals[k].0), &mut rng).unwrap())
                })
            });
        }
    }
    g.finish();
}

/// The maze TDC's batched pass: every node's class probabilities towards one goal (parallel
/// from 2,048 nodes), the pass the selector falls back on for models without an ordered one.
fn tdc_batched(c: &mut Criterion) {
    let world = Arc::new(World::default());
    let mut g = c.benchmark_group("maze_tdc_batched");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    for n in [1_000usize, 10_000, 100_000] {
        let mut rng = PlanRng::seed_from_u64(n as u64);
        let mut tdc = MazeTdc::new(world.clone());
        for s in maze_states(n, &mut rng) {
            tdc.insert(&s.0).unwrap();
        }
        let goals = maze_states(64, &mut rng);
        let mut out = vec![[0.0f32; NUM_BINS]; n];
        let mut k = 0usize;
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                k = (k + 1) % goals.len();
                tdc.predict(&goals[k].0, &mut out).unwrap();
                black_box(&out);
            })
        });
    }
    g.finish();
}

criterion_group!(benches, iteration_overhead, selector_scaling, tdc_batched);
criterion_main!(benches);
