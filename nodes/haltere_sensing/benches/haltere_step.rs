//! Speed of the haltere core (issue 2 targets):
//! * one simulated second of the pair, (3-12), dt = 5e-5 s: < 2 ms on one core;
//! * one 41×41 error map: < 0.5 s on two cores.
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use haltere_sensing::error_map::{compute, ErrorMapSpec};
use haltere_sensing::{HalterePair, HaltereParams, Model};
use nalgebra::Vector3;
use std::hint::black_box;

fn pair_one_second(c: &mut Criterion) {
    let mut g = c.benchmark_group("pair_one_sim_second");
    let steps = (1.0 / HaltereParams::default().dt).round() as u64;
    g.throughput(Throughput::Elements(2 * steps)); // haltere-steps
    g.sample_size(20);
    for model in Model::ALL {
        let params = HaltereParams {
            model,
            ..Default::default()
        };
        g.bench_function(model.name(), |b| {
            b.iter_batched(
                || HalterePair::new(params).unwrap(),
                |mut pair| {
                    let w = Vector3::new(3.0, -5.0, 7.0);
                    for _ in 0..steps {
                        black_box(pair.step_constant(black_box(&w)));
                    }
                    pair
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

fn error_map(c: &mut Criterion) {
    let mut g = c.benchmark_group("error_map_41x41");
    g.sample_size(10);
    g.bench_function("roll_5", |b| {
        let spec = ErrorMapSpec {
            roll: 5.0,
            ..Default::default()
        };
        b.iter(|| compute(black_box(&spec), || {}).unwrap())
    });
    g.finish();
}

criterion_group!(benches, pair_one_second, error_map);
criterion_main!(benches);
