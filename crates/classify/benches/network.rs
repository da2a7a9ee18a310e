//! Latency of the classifier network on the flex CPU backend, at the paper's input (5×300×300):
//! inference at batch 1 and one Adam training step at batch 8. Threads: flex uses rayon's global
//! pool, so `RAYON_NUM_THREADS=1 cargo bench -p pinch-classify` measures one thread.
//! `pinch bench classifier` times the same calls, and `benches/classifier_torch.py` sets it
//! beside PyTorch on the same shapes in one run.

use burn::prelude::*;
use criterion::{Criterion, criterion_group, criterion_main};
use pinch_classify::train::{optimizer, train_step};
use pinch_classify::{ClassifierNet, NetConfig, TrainConfig};
use std::time::Duration;

fn random_input(batch: usize, side: usize, device: &Device) -> Tensor<4> {
    Tensor::random([batch, 5, side, side], burn::tensor::Distribution::Normal(0.0, 1.0), device)
}

fn inference(c: &mut Criterion) {
    let device = Device::flex();
    let net = ClassifierNet::new(&NetConfig::default(), &device).valid();
    let input = random_input(1, 300, &device);
    c.bench_function("inference batch 1, 5x300x300", |b| {
        b.iter(|| net.forward(input.clone()).into_data());
    });
}

fn training_step(c: &mut Criterion) {
    let device = Device::flex().autodiff();
    let config = TrainConfig::paper();
    let mut net = Some(ClassifierNet::new(&NetConfig::default(), &device));
    let mut adam = optimizer(&config);
    let input = random_input(8, 300, &device);
    let targets = Tensor::<1, Int>::from_data(TensorData::new((0..8i64).collect::<Vec<_>>(), [8]), &device);
    let mut group = c.benchmark_group("training");
    group.sample_size(10).measurement_time(Duration::from_secs(30)).warm_up_time(Duration::from_secs(3));
    group.bench_function("Adam step batch 8, 5x300x300", |b| {
        b.iter(|| {
            let (next, loss) = train_step(
                net.take().expect("a network"),
                &mut adam,
                input.clone(),
                targets.clone(),
                config.learning_rate,
            );
            net = Some(next);
            loss
        });
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(Duration::from_secs(10));
    targets = inference, training_step
}
criterion_main!(benches);
