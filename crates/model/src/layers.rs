//! Building blocks shared by the models: Xavier-initialised linear layers, the `build_mlp`
//! stack, the PointNet encoder and the 3DSSG classifier head (docs/reference-implementations.md
//! §3.1).

use tch::{nn, Tensor};

/// A linear layer with Xavier-normal weights (gain 1) and zero bias, as the 3DSSG PointNet and
/// classifiers and GB-Net's `MLP` layers are initialised.
pub fn xavier_linear(p: nn::Path, d_in: i64, d_out: i64) -> nn::Linear {
    let stdev = (2.0 / (d_in + d_out) as f64).sqrt();
    nn::linear(
        p,
        d_in,
        d_out,
        nn::LinearConfig {
            ws_init: nn::Init::Randn { mean: 0.0, stdev },
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        },
    )
}

/// A linear layer with PyTorch's default init (kaiming-uniform weight, U(±1/√fan_in) bias), as
/// the GNN layers of the references keep.
pub fn default_linear(p: nn::Path, d_in: i64, d_out: i64) -> nn::Linear {
    nn::linear(p, d_in, d_out, Default::default())
}

/// `build_mlp([d0, …, dn])`: Linear layers with ReLU after every layer except the last
/// (unless `relu_last`). Parameters `p/0`, `p/1`, …  Input `[.., d0]` → `[.., dn]`.
#[derive(Debug)]
pub struct Mlp {
    layers: Vec<nn::Linear>,
    relu_last: bool,
}

impl Mlp {
    /// The device of the weights.
    pub fn device(&self) -> tch::Device {
        self.layers.first().map_or(tch::Device::Cpu, |l| l.ws.device())
    }

    /// `xavier` picks the init: Xavier-normal (true) or PyTorch default (false).
    pub fn new(p: &nn::Path, dims: &[i64], relu_last: bool, xavier: bool) -> Self {
        let layers = dims
            .windows(2)
            .enumerate()
            .map(|(i, w)| if xavier { xavier_linear(p / i, w[0], w[1]) } else { default_linear(p / i, w[0], w[1]) })
            .collect();
        Mlp { layers, relu_last }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        let n = self.layers.len();
        let mut x = x.shallow_clone();
        for (i, l) in self.layers.iter().enumerate() {
            x = x.apply(l);
            if i + 1 < n || self.relu_last {
                x = x.relu();
            }
        }
        x
    }

    /// Multiply-add FLOPs of one row through the stack (2 per weight).
    pub fn flops_per_row(&self) -> i64 {
        self.layers.iter().map(|l| 2 * l.ws.size()[0] * l.ws.size()[1]).sum()
    }
}

/// Points (rows of the per-point MLP) encoded at once by [`PointNet::forward`]: 2¹⁶ rows of the
/// widest layer (256) are 64 MiB.
pub const POINTNET_CHUNK_ROWS: i64 = 1 << 16;

/// PointNetfeat without transforms: a per-point MLP `C_in → w1 → w2 → D_out` with ReLU after
/// every layer, then max over points. The 1×1 convolutions are matrix multiplies on
/// `[N·P, C]` (twice as fast as `conv1d` on CPU, docs/reference-implementations.md §7). The max is
/// taken on the last layer's product before its bias and ReLU: adding a per-channel constant and
/// ReLU are monotone (in floating point too), so `relu(max_p(x_p W) + b) = max_p relu(x_p W + b)`,
/// and the bias, the ReLU and their backward run on `[N, D]` instead of `[N·P, D]`.
#[derive(Debug)]
pub struct PointNet {
    mlp: Mlp,
    pub d_out: i64,
}

impl PointNet {
    /// `widths` = hidden widths (reference `[64, 128]`). Parameters `p/mlp/{0,1,2}`.
    /// The device of the weights.
    pub fn device(&self) -> tch::Device {
        self.mlp.device()
    }

    pub fn new(p: &nn::Path, c_in: i64, widths: &[i64], d_out: i64) -> Self {
        let mut dims = vec![c_in];
        dims.extend_from_slice(widths);
        dims.push(d_out);
        PointNet { mlp: Mlp::new(&(p / "mlp"), &dims, true, true), d_out }
    }

    /// `[N, C, P]` → `[N, D_out]`. N = 0 gives `[0, D_out]`. Large inputs run in chunks of at
    /// most [`POINTNET_CHUNK_ROWS`] points (each set is encoded on its own, so the result is the
    /// same), which bounds the activations of a scene with thousands of edges to tens of MiB.
    pub fn forward(&self, points: &Tensor) -> Tensor {
        let (n, c, p) = points.size3().expect("PointNet input must be [N, C, P]");
        if n == 0 || p == 0 {
            return Tensor::zeros([n, self.d_out], (points.kind(), points.device()));
        }
        let sets_per_chunk = (POINTNET_CHUNK_ROWS / p).max(1);
        let (hidden, last) = self.mlp.layers.split_at(self.mlp.layers.len() - 1);
        let last = &last[0];
        let encode = |x: &Tensor| {
            let m = x.size()[0];
            let mut rows = x.transpose(1, 2).reshape([m * p, c]);
            for l in hidden {
                rows = rows.apply(l).relu();
            }
            // `max_dim` keeps the arg-max, so its backward is one scatter into [M, P, D]; `amax`'s
            // backward compares every entry with the max and divides among ties.
            let (max, _) = rows.matmul(&last.ws.tr()).reshape([m, p, self.d_out]).max_dim(1, false);
            match &last.bs {
                Some(b) => (max + b).relu(),
                None => max.relu(),
            }
        };
        if n <= sets_per_chunk {
            return encode(points);
        }
        let chunks: Vec<Tensor> = points.split(sets_per_chunk, 0).iter().map(encode).collect();
        Tensor::cat(&chunks, 0)
    }

    /// The encoder as it was before the max moved ahead of the last bias and ReLU (`amax` of the
    /// full MLP's output), unchunked: the reference of the tests.
    #[cfg(test)]
    pub(crate) fn forward_unfused(&self, points: &Tensor) -> Tensor {
        let (n, c, p) = points.size3().expect("PointNet input must be [N, C, P]");
        if n == 0 || p == 0 {
            return Tensor::zeros([n, self.d_out], (points.kind(), points.device()));
        }
        let rows = points.transpose(1, 2).reshape([n * p, c]);
        self.mlp.forward(&rows).reshape([n, p, self.d_out]).amax(1i64, false)
    }

    /// Matmul FLOPs of one forward pass on `n` sets of `p` points.
    pub fn flops(&self, n: i64, p: i64) -> i64 {
        n * p * self.mlp.flops_per_row()
    }

    /// The same layers evaluated as `conv1d` (kernel 1) on `[N, C, P]`, as the PyTorch
    /// reference does; only for the benchmark baseline.
    pub fn forward_conv1d(&self, points: &Tensor) -> Tensor {
        let mut x = points.shallow_clone();
        for l in &self.mlp.layers {
            let w = l.ws.unsqueeze(-1);
            x = x.conv1d(&w, l.bs.as_ref(), [1i64], [0i64], [1i64], 1).relu();
        }
        x.amax(2i64, false)
    }
}

/// The 3DSSG classifier head: Linear(D→512), ReLU, Linear(512→256), Dropout(p), ReLU,
/// Linear(256→n_out) (dropout before the second ReLU, docs/reference-implementations.md §3.1).
/// Returns logits.
#[derive(Debug)]
pub struct ClassifierHead {
    l0: nn::Linear,
    l1: nn::Linear,
    l2: nn::Linear,
    dropout: f64,
}

impl ClassifierHead {
    /// `widths` = the two hidden widths (reference `[512, 256]`).
    pub fn new(p: &nn::Path, d_in: i64, widths: [i64; 2], n_out: i64, dropout: f64) -> Self {
        ClassifierHead {
            l0: xavier_linear(p / "0", d_in, widths[0]),
            l1: xavier_linear(p / "1", widths[0], widths[1]),
            l2: xavier_linear(p / "2", widths[1], n_out),
            dropout,
        }
    }

    /// Multiply-add FLOPs of one row through the head (2 per weight).
    pub fn flops_per_row(&self) -> i64 {
        [&self.l0, &self.l1, &self.l2].iter().map(|l| 2 * l.ws.size()[0] * l.ws.size()[1]).sum()
    }

    /// `[M, D]` → `[M, n_out]` logits.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        x.apply(&self.l0).relu().apply(&self.l1).dropout(self.dropout, train).relu().apply(&self.l2)
    }
}

/// Element-wise max of `src [E, D]` into `n` rows by `index [E]`; rows that receive nothing are 0
/// (torch_scatter semantics, docs/reference-implementations.md §3.3).
pub fn scatter_max(src: &Tensor, index: &Tensor, n: i64) -> Tensor {
    let d = src.size()[1];
    let out = Tensor::zeros([n, d], (src.kind(), src.device()));
    if src.size()[0] == 0 {
        return out;
    }
    // include_self = false: rows that receive messages take their max alone; the rest stay 0.
    // `scatter_reduce` (tch names torch's `scatter_reduce.two` `internal_scatter_reduce`), not
    // `index_reduce`: the same values and gradients, tested, without libtorch's "index_reduce()
    // is in beta" warning on every run.
    out.internal_scatter_reduce(0, &index.unsqueeze(1).expand([src.size()[0], d], false), src, "amax", false)
}

/// Sum of `src [E, D]` into `n` rows by `index [E]`.
pub fn scatter_add(src: &Tensor, index: &Tensor, n: i64) -> Tensor {
    let d = src.size()[1];
    Tensor::zeros([n, d], (src.kind(), src.device())).index_add(0, index, src)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `scatter_max` through `scatter_reduce` gives `index_reduce`'s values and gradients bit for
    /// bit (what the committed study was trained with), ties included: post-ReLU messages tie at
    /// 0 and the gradient is shared among the tied entries.
    #[test]
    fn scatter_max_matches_index_reduce_bit_for_bit() {
        tch::manual_seed(3);
        let (e, d, n) = (300i64, 16i64, 40i64);
        let index = Tensor::randint(n - 5, [e], (tch::Kind::Int64, tch::Device::Cpu)); // rows 35.. get nothing
        let base = (Tensor::randn([e, d], (tch::Kind::Float, tch::Device::Cpu)) * 4.0).round() / 4.0; // ties
        let upstream = Tensor::randn([n, d], (tch::Kind::Float, tch::Device::Cpu));
        let run = |f: &dyn Fn(&Tensor) -> Tensor| {
            let src = base.relu().set_requires_grad(true);
            let out = f(&src);
            (out * &upstream).sum(tch::Kind::Float).backward();
            (f(&src.detach()), src.grad())
        };
        let (new, new_grad) = run(&|src| scatter_max(src, &index, n));
        let (old, old_grad) =
            run(&|src| Tensor::zeros([n, d], (src.kind(), src.device())).index_reduce(0, &index, src, "amax", false));
        assert!(new.equal(&old), "values differ");
        assert!(new_grad.equal(&old_grad), "gradients differ");
        assert!(base.relu().eq(0.0).sum(tch::Kind::Int64).int64_value(&[]) > 1000, "the data has ties at 0");
    }

    /// A scene large enough to be encoded in chunks gives what the unchunked `conv1d` evaluation
    /// of the same layers gives.
    #[test]
    fn chunked_pointnet_equals_one_pass() {
        let _rng = crate::test_util::rng_lock();
        tch::manual_seed(5);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let net = PointNet::new(&vs.root(), 4, &[16, 32], 24);
        let p = 256;
        let n = 2 * POINTNET_CHUNK_ROWS / p + 3; // three chunks, the last one short
        let x = Tensor::randn([n, 4, p], (tch::Kind::Float, tch::Device::Cpu));
        let (chunked, whole) = tch::no_grad(|| (net.forward(&x), net.forward_conv1d(&x)));
        assert_eq!(chunked.size(), [n, 24]);
        let diff = (&chunked - &whole).abs().max().double_value(&[]);
        assert!(diff < 1e-4, "max difference {diff}");
    }

    /// The max ahead of the last bias and ReLU gives the encoder's old output (relu, then `amax`)
    /// and the same weight gradients, to f32 rounding. Duplicated points (as the sampler makes for
    /// small objects) tie exactly: `amax` splits their gradient, `max_dim` gives it to one, and
    /// the weight gradient is the same sum.
    #[test]
    fn max_before_the_last_relu_changes_nothing() {
        let _rng = crate::test_util::rng_lock();
        tch::manual_seed(6);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let net = PointNet::new(&vs.root(), 3, &[16, 32], 24);
        let x = Tensor::randn([7, 3, 40], (tch::Kind::Float, tch::Device::Cpu));
        let x = Tensor::cat(&[&x, &x.narrow(2, 0, 8)], 2); // 8 duplicated points per set
        let grads = |out: Tensor| {
            crate::test_util::zero_grads(&vs);
            (&out * &out).sum(tch::Kind::Float).backward();
            let mut g: Vec<(String, Tensor)> =
                vs.variables().into_iter().map(|(name, t)| (name, t.grad().copy())).collect();
            g.sort_by(|a, b| a.0.cmp(&b.0));
            (out.detach(), g)
        };
        let (new, new_grads) = grads(net.forward(&x));
        let (old, old_grads) = grads(net.forward_unfused(&x));
        let diff = (&new - &old).abs().max().double_value(&[]);
        assert!(diff <= 1e-5 * (1.0 + old.abs().max().double_value(&[])), "outputs differ by {diff}");
        for ((name, g_new), (_, g_old)) in new_grads.iter().zip(&old_grads) {
            let scale = 1.0 + g_old.abs().max().double_value(&[]);
            let d = (g_new - g_old).abs().max().double_value(&[]);
            assert!(d <= 1e-5 * scale, "{name}: gradients differ by {d} (scale {scale})");
        }
    }
}
