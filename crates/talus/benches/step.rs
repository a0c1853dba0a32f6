//! Criterion benchmarks of one time step (`cargo bench -p talus --bench step`): a settled
//! polydisperse Hertz–Mindlin bed, a dilute gas and LAMMPS's chute deck (as Talus generates
//! it), each on 1 and 2 threads. Criterion reports time per step; particle-steps per
//! second = particles / that time (printed with each group's name). Whole-run figures with
//! stage times and memory come from `talus bench`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use talus::benchmarks::{bed, chute, chute_deck, gas, settle, ChuteModel};
use talus::Simulation;

/// Large arrays in transparent huge pages, as in the `talus` command (see `talus::pages`).
#[global_allocator]
static ALLOC: talus::pages::HugePages = talus::pages::HugePages;

fn bench_sim(c: &mut Criterion, name: &str, make: &dyn Fn() -> Simulation) {
    let mut group = c.benchmark_group(name);
    group.sample_size(10);
    group.measurement_time(std::time::Duration::from_secs(5));
    for threads in [1, 2] {
        let mut sim = make();
        sim.set_threads(threads).unwrap();
        sim.setup().unwrap();
        group.throughput(Throughput::Elements(sim.particles().len() as u64));
        group.bench_function(format!("{threads} thread{}", if threads > 1 { "s" } else { "" }), |b| {
            b.iter(|| sim.step().unwrap())
        });
    }
    group.finish();
}

fn steps(c: &mut Criterion) {
    bench_sim(c, "bed 20k (settled)", &|| {
        let mut s = bed(20_000, 1).unwrap();
        settle(&mut s).unwrap();
        s
    });
    bench_sim(c, "gas 20k", &|| gas(20_000, 1).unwrap());
    let d = chute_deck().unwrap();
    bench_sim(c, "chute 32k hooke", &|| chute(&d, ChuteModel::Hooke).unwrap());
    bench_sim(c, "chute 32k hertz", &|| chute(&d, ChuteModel::HertzMindlin).unwrap());
}

criterion_group!(benches, steps);
criterion_main!(benches);
