//! Benchmarks of `shaper`: the per-sample cost of the streaming shaper in the 1 kHz loop, against
//! the same shaper done as a dense FIR over the sampled impulse train.
//!
//! Run: `cargo bench --bench shaper -- --warm-up-time 1 --measurement-time 3`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use shaper::{buffer_len, Impulses, ShaperBank, ShaperType, Split, StreamingShaper};

const RATE: f64 = 1000.0;

fn zvd() -> Impulses {
    ShaperType::Zvd.design(9.62, 0.1).unwrap()
}

fn streaming(imp: Impulses) -> StreamingShaper<Vec<f64>> {
    let mut s = StreamingShaper::new(
        vec![0.0; buffer_len(imp.duration(), RATE)],
        RATE,
        Split::Linear,
        imp,
    )
    .unwrap();
    s.reset(0.0);
    s
}

/// A reference that keeps moving (a 0.5 Hz triangle, from a table so that making it costs next to
/// nothing), so that no step takes the settled shortcut.
struct Triangle {
    table: Vec<f64>,
    i: usize,
}

impl Triangle {
    fn new() -> Self {
        let table = (0..2048)
            .map(|n| 1.0 - (n as f64 - 1024.0).abs() / 1024.0)
            .collect();
        Triangle { table, i: 0 }
    }

    fn next(&mut self) -> f64 {
        self.i = (self.i + 1) & 2047;
        self.table[self.i]
    }
}

/// The same shaper as a dense FIR: every sample of the impulse train is a tap (linear split).
struct DenseFir {
    taps: Vec<f64>,
    ring: Vec<f64>,
    head: usize,
}

impl DenseFir {
    fn new(imp: &Impulses) -> Self {
        let len = (imp.duration() * RATE).ceil() as usize + 1;
        let mut taps = vec![0.0; len];
        for (a, t) in imp.amplitudes().iter().zip(imp.times()) {
            let x = t * RATE;
            let d = x.floor() as usize;
            let f = x - x.floor();
            taps[d] += a * (1.0 - f);
            if f > 0.0 {
                taps[d + 1] += a * f;
            }
        }
        DenseFir {
            ring: vec![0.0; len],
            taps,
            head: 0,
        }
    }

    /// y[n] = sum_k taps[k] x[n - k], over the ring in its two contiguous pieces.
    fn step(&mut self, x: f64) -> f64 {
        let len = self.ring.len();
        self.head = if self.head + 1 == len {
            0
        } else {
            self.head + 1
        };
        self.ring[self.head] = x;
        // ring[head - k] for k = 0..=head, then ring[len - 1 - (k - head - 1)] for the rest.
        let (newer, older) = self.ring.split_at(self.head + 1);
        let first: f64 = self.taps[..=self.head]
            .iter()
            .zip(newer.iter().rev())
            .map(|(w, x)| w * x)
            .sum();
        let rest: f64 = self.taps[self.head + 1..]
            .iter()
            .zip(older.iter().rev())
            .map(|(w, x)| w * x)
            .sum();
        first + rest
    }
}

fn benches(c: &mut Criterion) {
    let imp = zvd();

    let mut one = streaming(imp);
    let mut input = Triangle::new();
    c.bench_function("shaper/zvd_step_1khz", |b| {
        b.iter(|| one.step(black_box(input.next())))
    });

    let mut bank = ShaperBank::new(
        [9.62, 12.0, 20.0, 30.0].map(|wn| streaming(ShaperType::Zvd.design(wn, 0.1).unwrap())),
    );
    let mut input = Triangle::new();
    c.bench_function("shaper/zvd_bank4_step_1khz", |b| {
        b.iter(|| {
            let x = input.next();
            bank.step(black_box(&[x, 0.5 * x, -x, 0.25 * x]))
        })
    });

    let mut fir = DenseFir::new(&imp);
    let mut input = Triangle::new();
    // Same output as the streaming shaper (checked here, outside the timing).
    let mut check = streaming(imp);
    for _ in 0..3000 {
        let x = input.next();
        assert!((fir.step(x) - check.step(x)).abs() < 1e-12);
    }
    let name = format!("shaper/zvd_dense_fir_{}_taps", fir.taps.len());
    c.bench_function(&name, |b| b.iter(|| fir.step(black_box(input.next()))));

    // Live changes: a redesign every 1500 samples (a hand-over and a drain each time), so that
    // the overlapping-designs path is what is timed; reported per sample.
    let designs = [ShaperType::Zvd.design(8.5, 0.1).unwrap(), imp];
    let mut live = streaming(designs[0]);
    let mut input = Triangle::new();
    let mut g = c.benchmark_group("shaper/zvd_live_redesign");
    g.throughput(criterion::Throughput::Elements(1500));
    let mut k = 0;
    g.bench_function("1500_samples", |b| {
        b.iter(|| {
            k += 1;
            live.redesign(designs[k % 2]).unwrap();
            let mut acc = 0.0;
            for _ in 0..1500 {
                acc += live.step(black_box(input.next()));
            }
            acc
        })
    });
    g.finish();
}

criterion_group!(shaper_benches, benches);
criterion_main!(shaper_benches);
