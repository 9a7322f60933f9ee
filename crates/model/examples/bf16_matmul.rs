//! Times one `n³` matmul in fp32 and in bf16 on libtorch's current threads and prints the rates:
//! whether this CPU has a bf16 GEMM (without one libtorch falls back to a scalar loop, and bf16
//! inference is slower than fp32; `crates/model/src/precision.rs`).
//!
//! ```sh
//! cargo run --release -p ksgn-model --example bf16_matmul -- [N=1024]
//! ```

use tch::Kind;

fn main() {
    let n: i64 = std::env::args().nth(1).map_or(1024, |v| v.parse().expect("N is an integer"));
    for kind in [Kind::Float, Kind::BFloat16] {
        let a = tch::Tensor::randn([n, n], (Kind::Float, tch::Device::Cpu)).to_kind(kind);
        let b = tch::Tensor::randn([n, n], (Kind::Float, tch::Device::Cpu)).to_kind(kind);
        let _ = a.mm(&b);
        let t = std::time::Instant::now();
        let _ = a.mm(&b);
        let s = t.elapsed().as_secs_f64();
        println!("{kind:?} {n}³ matmul: {:.1} ms, {:.1} GFLOP/s", s * 1e3, 2.0 * (n * n * n) as f64 / s / 1e9);
    }
}
