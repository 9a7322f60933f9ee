//! Adam over the trainable variables of a `VarStore`, with state that can be saved and restored
//! exactly (tch's `nn::Optimizer` does not expose its moments, so resuming with it would not be exact).

use ksgn_run::{Result, RunError};
use std::path::Path;
use tch::{nn::VarStore, Device, Kind, Tensor};

/// Adam (Kingma & Ba) with bias correction, no weight decay.
pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Number of steps taken (t in the bias correction).
    pub step: u64,
    /// Trainable variables by name, sorted by name (the saved state is keyed by these names).
    params: Vec<(String, Tensor)>,
    /// First and second moments, same shapes as `params`.
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

impl Adam {
    pub fn new(vs: &VarStore, lr: f64) -> Adam {
        let mut params: Vec<(String, Tensor)> = vs.variables().into_iter().filter(|(_, t)| t.requires_grad()).collect();
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let m = params.iter().map(|(_, p)| p.zeros_like().detach()).collect();
        let v = params.iter().map(|(_, p)| p.zeros_like().detach()).collect();
        Adam { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, step: 0, params, m, v }
    }

    pub fn n_parameters(&self) -> usize {
        self.params.iter().map(|(_, p)| p.numel()).sum()
    }

    pub fn zero_grad(&mut self) {
        for (_, p) in &mut self.params {
            p.zero_grad();
        }
    }

    /// One update from the gradients currently stored on the variables. A variable without a
    /// gradient tensor (never used in a backward pass since the store was created) counts as a
    /// zero gradient, exactly like one whose gradient was zeroed but unused in this scene (e.g. the
    /// predicate head on a scene without edges): the update then does not depend on whether the
    /// run was resumed.
    ///
    /// CPU f32 contiguous variables are updated by [`fused_update`], one pass over p, g, m and v
    /// (the tensor-op chain of [`Adam::step_reference`] makes ~8 passes and allocations per
    /// variable); any other variable (a CUDA store) takes the tensor-op chain. Both compute the
    /// same f32 operations in the same order (the square root rounds differently, see
    /// [`update_elements`]).
    pub fn step(&mut self) {
        self.step_with(true);
    }

    /// The same update as [`Adam::step`] through per-tensor elementwise ops only: what `step`
    /// does on devices other than the CPU, and the reference the fused loop is tested and
    /// benchmarked against.
    pub fn step_reference(&mut self) {
        self.step_with(false);
    }

    /// One update; returns how many variables went through the fused loop.
    fn step_with(&mut self, allow_fused: bool) -> usize {
        self.step += 1;
        let s = StepScalars::new(self.beta1, self.beta2, self.lr, self.eps, self.step);
        // The fused loop splits large variables among as many threads as libtorch may use, so a
        // `--threads 1` run stays on one core.
        let threads = (tch::get_num_threads().max(1) as usize).min(rayon::current_num_threads());
        let mut fused = 0;
        tch::no_grad(|| {
            for ((_, p), (m, v)) in self.params.iter_mut().zip(self.m.iter_mut().zip(self.v.iter_mut())) {
                let g = p.grad();
                if allow_fused && with_cpu_f32_buffers(p, &g, m, v, |p, g, m, v| fused_update(p, g, m, v, &s, threads))
                {
                    fused += 1;
                } else {
                    reference_update(p, &g, m, v, &s);
                }
            }
        });
        fused
    }

    /// Restores the moments written by [`Adam::save`] and the step count.
    pub fn load(&mut self, path: &Path, step: u64) -> Result<()> {
        // The layout check first: libtorch's reader names neither the file nor the byte.
        ksgn_plumbing::check_safetensors_file(path)?;
        let tensors = Tensor::read_safetensors(path)
            .map_err(|e| RunError::torch(format!("reading optimizer state {}", path.display()), e))?;
        let map: std::collections::HashMap<String, Tensor> = tensors.into_iter().collect();
        if map.len() != 2 * self.params.len() {
            return Err(RunError::Format {
                path: path.into(),
                msg: format!("{} tensors, expected {} (2 per trainable variable)", map.len(), 2 * self.params.len()),
            });
        }
        for ((name, p), (m, v)) in self.params.iter().zip(self.m.iter_mut().zip(self.v.iter_mut())) {
            for (prefix, dst) in [("m", &mut *m), ("v", &mut *v)] {
                let key = format!("{prefix}.{name}");
                let src = map
                    .get(&key)
                    .ok_or_else(|| RunError::Format { path: path.into(), msg: format!("missing tensor '{key}'") })?;
                if src.size() != p.size() {
                    return Err(RunError::Format {
                        path: path.into(),
                        msg: format!("'{key}' has shape {:?}, the variable {:?}", src.size(), p.size()),
                    });
                }
                tch::no_grad(|| dst.copy_(src));
            }
        }
        self.step = step;
        Ok(())
    }
}

impl ksgn_run::checkpoint::OptimizerState for Adam {
    /// Writes the moments to a safetensors file (`m.<name>`, `v.<name>`); the step count is
    /// stored by the caller (checkpoint state).
    fn save(&self, path: &Path) -> ksgn_run::Result<()> {
        let mut named: Vec<(String, &Tensor)> = Vec::with_capacity(2 * self.params.len());
        for ((name, _), (m, v)) in self.params.iter().zip(self.m.iter().zip(self.v.iter())) {
            named.push((format!("m.{name}"), m));
            named.push((format!("v.{name}"), v));
        }
        Tensor::write_safetensors(&named, path)
            .map_err(|e| RunError::torch(format!("writing optimizer state {}", path.display()), e))
    }
}

/// The scalars of one update (f64; the tensor ops round them to f32 as operands of f32 tensors,
/// and so does [`update_elements`]).
#[derive(Debug, Clone, Copy)]
struct StepScalars {
    beta1: f64,
    beta2: f64,
    eps: f64,
    /// Bias corrections 1 − β₁ᵗ and 1 − β₂ᵗ.
    bc1: f64,
    bc2: f64,
    lr: f64,
}

impl StepScalars {
    fn new(beta1: f64, beta2: f64, lr: f64, eps: f64, step: u64) -> StepScalars {
        let t = step as i32;
        StepScalars { beta1, beta2, eps, bc1: 1.0 - beta1.powi(t), bc2: 1.0 - beta2.powi(t), lr }
    }
}

/// The update as a chain of tensor ops (any device and dtype): the implementation before the
/// fused loop, unchanged.
fn reference_update(p: &mut Tensor, g: &Tensor, m: &mut Tensor, v: &mut Tensor, s: &StepScalars) {
    let StepScalars { beta1: b1, beta2: b2, eps, bc1, bc2, lr } = *s;
    let g = if g.defined() { g.shallow_clone() } else { p.zeros_like() };
    let _ = m.g_mul_scalar_(b1);
    let _ = m.g_add_(&(&g * (1.0 - b1)));
    let _ = v.g_mul_scalar_(b2);
    let _ = v.g_add_(&(&g * &g * (1.0 - b2)));
    let denom = (&*v / bc2).sqrt() + eps;
    let _ = p.g_sub_(&(&*m / denom * (lr / bc1)));
}

/// Variables smaller than this are updated on the calling thread (splitting them costs more
/// than it saves).
const PARALLEL_MIN_ELEMENTS: usize = 1 << 16;

/// The update in one pass: reads p, g, m, v once and writes p, m, v. `g = None` is a zero
/// gradient. Elements are independent, so the result does not depend on `threads`.
fn fused_update(p: &mut [f32], g: Option<&[f32]>, m: &mut [f32], v: &mut [f32], s: &StepScalars, threads: usize) {
    use rayon::prelude::*;
    let n = p.len();
    if threads <= 1 || n < PARALLEL_MIN_ELEMENTS {
        return update_elements(p, g, m, v, s);
    }
    // Whole cache lines per chunk (16 f32 = 64 bytes).
    let chunk = n.div_ceil(threads).div_ceil(16) * 16;
    p.par_chunks_mut(chunk)
        .zip(m.par_chunks_mut(chunk))
        .zip(v.par_chunks_mut(chunk))
        .enumerate()
        .for_each(|(i, ((p, m), v))| update_elements(p, g.map(|g| &g[i * chunk..i * chunk + p.len()]), m, v, s));
}

/// The elementwise body of [`fused_update`], in the order of [`reference_update`]'s ops (Rust
/// does not contract `a * b + c` into an FMA, so each op rounds as libtorch's does). The one
/// difference: `f32::sqrt` is correctly rounded, libtorch's vectorised f32 `sqrt` is not (1 ulp
/// off in about 17 % of elements, measured), so the parameters differ in the last bits.
fn update_elements(p: &mut [f32], g: Option<&[f32]>, m: &mut [f32], v: &mut [f32], s: &StepScalars) {
    // The scalars as libtorch rounds each operand: `1 - β` and `lr / bc1` in f64, then to f32.
    let (b1, c1) = (s.beta1 as f32, (1.0 - s.beta1) as f32);
    let (b2, c2) = (s.beta2 as f32, (1.0 - s.beta2) as f32);
    let (bc2, eps, step_size) = (s.bc2 as f32, s.eps as f32, (s.lr / s.bc1) as f32);
    let one = |p: &mut f32, g: f32, m: &mut f32, v: &mut f32| {
        *m = *m * b1 + g * c1;
        *v = *v * b2 + g * g * c2;
        let denom = (*v / bc2).sqrt() + eps;
        *p -= *m / denom * step_size;
    };
    match g {
        Some(g) => {
            p.iter_mut().zip(g).zip(m.iter_mut().zip(v.iter_mut())).for_each(|((p, &g), (m, v))| one(p, g, m, v))
        }
        None => p.iter_mut().zip(m.iter_mut().zip(v.iter_mut())).for_each(|(p, (m, v))| one(p, 0.0, m, v)),
    }
}

/// Runs `f` on the f32 buffers of a variable, its gradient (`None` when undefined), and its two
/// moments, if all are CPU, f32, contiguous, non-empty, of the variable's element count and
/// pairwise disjoint; returns whether it ran. The only `unsafe` of the fused update.
///
/// The variable's buffer is written behind autograd's back (no version-counter bump), which is
/// sound here because the update runs under `no_grad` after the backward pass that used it.
fn with_cpu_f32_buffers(
    p: &mut Tensor,
    g: &Tensor,
    m: &mut Tensor,
    v: &mut Tensor,
    f: impl FnOnce(&mut [f32], Option<&[f32]>, &mut [f32], &mut [f32]),
) -> bool {
    let n = p.numel();
    let buffer = |t: &Tensor| -> Option<*mut f32> {
        let ptr = t.data_ptr() as *mut f32;
        (t.device() == Device::Cpu
            && t.kind() == Kind::Float
            && t.is_contiguous()
            && t.numel() == n
            && !ptr.is_null()
            && ptr.is_aligned())
        .then_some(ptr)
    };
    if n == 0 {
        return false;
    }
    let (Some(pp), Some(mp), Some(vp)) = (buffer(p), buffer(m), buffer(v)) else { return false };
    let gp = if g.defined() {
        match buffer(g) {
            Some(gp) => Some(gp),
            None => return false,
        }
    } else {
        None
    };
    let ranges: Vec<(usize, usize)> =
        [Some(pp), Some(mp), Some(vp), gp].into_iter().flatten().map(|q| (q as usize, q as usize + 4 * n)).collect();
    let disjoint = ranges.iter().enumerate().all(|(i, a)| ranges[i + 1..].iter().all(|b| a.1 <= b.0 || b.1 <= a.0));
    if !disjoint {
        return false;
    }
    // SAFETY: each pointer is a non-null, aligned start of `n` contiguous f32 elements owned by
    // its CPU tensor (checked above), which outlives this call; the four ranges are disjoint, so
    // the mutable slices alias nothing; the tensors are borrowed (p, m, v mutably) for the call
    // and no other thread touches them during the optimizer step.
    let (p, g, m, v) = unsafe {
        (
            std::slice::from_raw_parts_mut(pp, n),
            gp.map(|gp| std::slice::from_raw_parts(gp as *const f32, n)),
            std::slice::from_raw_parts_mut(mp, n),
            std::slice::from_raw_parts_mut(vp, n),
        )
    };
    f(p, g, m, v);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksgn_run::checkpoint::OptimizerState;
    use tch::{nn, Device, Kind};

    fn quadratic_loss(vs: &VarStore) -> Tensor {
        let w = vs.variables()["w"].shallow_clone();
        (&w - 3.0).square().sum(Kind::Float)
    }

    /// Matches the closed form of the first Adam step (|Δ| = lr for every coordinate) and converges.
    #[test]
    fn adam_first_step_and_convergence() {
        let _guard = crate::testing::torch_lock(); // libtorch's RNG is process-global
        let vs = VarStore::new(Device::Cpu);
        let _w = vs.root().zeros("w", &[4]);
        let mut opt = Adam::new(&vs, 0.1);
        opt.zero_grad();
        quadratic_loss(&vs).backward();
        opt.step();
        let w: Vec<f32> = Vec::try_from(vs.variables()["w"].shallow_clone()).unwrap();
        for x in w {
            assert!((x - 0.1).abs() < 1e-5, "{x}");
        }
        for _ in 0..500 {
            opt.zero_grad();
            quadratic_loss(&vs).backward();
            opt.step();
        }
        assert!(quadratic_loss(&vs).double_value(&[]) < 1e-2);
    }

    /// Save + load of the moments continues bit-identically.
    #[test]
    fn adam_state_round_trip_is_exact() {
        let _guard = crate::testing::torch_lock(); // libtorch's RNG is process-global
        let dir = tempfile::tempdir().unwrap();
        let run = |split: Option<usize>| -> Vec<f32> {
            let mut vs = VarStore::new(Device::Cpu);
            let _w = vs.root().var("w", &[3], nn::Init::Const(0.5));
            let mut opt = Adam::new(&vs, 0.05);
            for i in 0..20 {
                if Some(i) == split {
                    let (wp, op) = (dir.path().join("w.safetensors"), dir.path().join("o.safetensors"));
                    vs.save(&wp).unwrap();
                    opt.save(&op).unwrap();
                    let step = opt.step;
                    vs = VarStore::new(Device::Cpu);
                    let _w = vs.root().var("w", &[3], nn::Init::Const(0.0));
                    vs.load(&wp).unwrap();
                    opt = Adam::new(&vs, 0.05);
                    opt.load(&op, step).unwrap();
                }
                opt.zero_grad();
                quadratic_loss(&vs).backward();
                opt.step();
            }
            Vec::try_from(vs.variables()["w"].shallow_clone()).unwrap()
        };
        assert_eq!(run(None), run(Some(7)));
    }

    /// Agreement relative to the tensor's scale: |a − b| ≤ tol · max|b| for every element (an
    /// element that crossed zero is judged against its tensor, not against its own tiny value).
    fn assert_close(what: &str, a: &Tensor, b: &Tensor, tol: f64) {
        let (a, b): (Vec<f32>, Vec<f32>) =
            (Vec::try_from(a.flatten(0, -1)).unwrap(), Vec::try_from(b.flatten(0, -1)).unwrap());
        assert_eq!(a.len(), b.len(), "{what}");
        let scale = b.iter().fold(0f64, |s, &y| s.max(y.abs() as f64));
        for (i, (&x, &y)) in a.iter().zip(&b).enumerate() {
            assert!(((x - y) as f64).abs() <= tol * scale, "{what}[{i}]: fused {x}, reference {y}, scale {scale}");
        }
    }

    /// The fused loop and the tensor-op chain agree to 1e-6 relative over 100 steps of random
    /// gradients, on a small model with a variable large enough for the parallel split and one
    /// that never gets a gradient (non-zero moments, so its update is not trivially zero).
    #[test]
    fn fused_update_matches_the_tensor_op_reference_over_100_steps() {
        let _guard = crate::testing::torch_lock(); // libtorch's RNG is process-global
        let build = || {
            tch::manual_seed(11);
            let vs = VarStore::new(Device::Cpu);
            let root = vs.root();
            let _ = (&root / "layer").randn("weight", &[300, 240], 0.0, 0.1); // 72,000 ≥ PARALLEL_MIN_ELEMENTS
            let _ = (&root / "layer").randn("bias", &[240], 0.0, 0.1);
            let _ = (&root / "head").randn("weight", &[7, 13], 0.0, 0.1);
            let _ = root.randn("unused", &[5, 3], 0.0, 0.1);
            let mut opt = Adam::new(&vs, 1e-3);
            tch::manual_seed(12);
            for (m, v) in opt.m.iter_mut().zip(opt.v.iter_mut()) {
                tch::no_grad(|| {
                    m.copy_(&(m.randn_like() * 0.01));
                    v.copy_(&(v.rand_like() * 1e-4));
                });
            }
            (vs, opt)
        };
        let ((vs_f, mut fused), (vs_r, mut reference)) = (build(), build());
        const { assert!(300 * 240 >= PARALLEL_MIN_ELEMENTS) };
        tch::manual_seed(13);
        for step in 0..100 {
            // The same random gradient for both, through a backward pass (so the gradients are
            // the tensors autograd makes); `unused` never enters one.
            let targets: Vec<(String, Tensor)> = vs_f
                .variables()
                .into_iter()
                .filter(|(name, _)| name != "unused")
                .map(|(name, p)| (name, p.randn_like() * (1.0 + step as f64)))
                .collect();
            for (vs, opt) in [(&vs_f, &mut fused), (&vs_r, &mut reference)] {
                opt.zero_grad();
                let vars = vs.variables();
                let loss = targets.iter().map(|(name, r)| (&vars[name] * r).sum(Kind::Float)).sum::<Tensor>();
                loss.backward();
            }
            assert!(!vs_f.variables()["unused"].grad().defined());
            assert_eq!(fused.step_with(true), 4, "every CPU f32 variable takes the fused loop");
            assert_eq!(reference.step_with(false), 0);
        }
        for (i, (name, p)) in fused.params.iter().enumerate() {
            assert_close(name, p, &reference.params[i].1, 1e-6);
            assert_close(&format!("m.{name}"), &fused.m[i], &reference.m[i], 1e-6);
            assert_close(&format!("v.{name}"), &fused.v[i], &reference.v[i], 1e-6);
        }
        let moved = (&fused.params[3].1 - &vs_f.variables()["unused"]).abs().max().double_value(&[]);
        assert_eq!(moved, 0.0, "params hold the store's tensors");
    }

    /// Splitting a variable among threads changes nothing (each element is updated alone).
    #[test]
    fn fused_update_does_not_depend_on_the_thread_split() {
        let _guard = crate::testing::torch_lock(); // libtorch's RNG is process-global
        let n = 3 * PARALLEL_MIN_ELEMENTS + 5;
        let s = StepScalars::new(0.9, 0.999, 1e-2, 1e-8, 3);
        let g: Vec<f32> = (0..n).map(|i| ((i * 7919 % 1000) as f32 - 500.0) * 1e-3).collect();
        let run = |threads: usize, g: Option<&[f32]>| {
            let (mut p, mut m, mut v) = (vec![0.5f32; n], vec![0.01f32; n], vec![1e-4f32; n]);
            fused_update(&mut p, g, &mut m, &mut v, &s, threads);
            (p, m, v)
        };
        assert_eq!(run(1, Some(&g)), run(3, Some(&g)));
        assert_eq!(run(1, None), run(4, None));
        assert_ne!(run(1, Some(&g)).0, vec![0.5f32; n], "the update moved the parameters");
    }

    /// A tensor the loop cannot read as CPU f32 contiguous goes to the tensor-op chain.
    #[test]
    fn non_contiguous_or_non_f32_variables_are_not_fused() {
        let _guard = crate::testing::torch_lock(); // libtorch's RNG is process-global
        let mut p = Tensor::zeros([4, 6], (Kind::Float, Device::Cpu)).transpose(0, 1);
        let (mut m, mut v) = (p.zeros_like(), p.zeros_like());
        assert!(!with_cpu_f32_buffers(&mut p, &Tensor::new(), &mut m, &mut v, |_, _, _, _| {}));
        let mut p = Tensor::zeros([4], (Kind::Double, Device::Cpu));
        let (mut m, mut v) = (p.zeros_like(), p.zeros_like());
        assert!(!with_cpu_f32_buffers(&mut p, &Tensor::new(), &mut m, &mut v, |_, _, _, _| {}));
        let mut p = Tensor::zeros([4], (Kind::Float, Device::Cpu));
        let (mut m, mut v) = (p.zeros_like(), p.zeros_like());
        let wrong_size = Tensor::zeros([5], (Kind::Float, Device::Cpu));
        assert!(!with_cpu_f32_buffers(&mut p, &wrong_size, &mut m, &mut v, |_, _, _, _| {}));
        let mut aliased = p.shallow_clone();
        assert!(!with_cpu_f32_buffers(&mut p, &Tensor::new(), &mut aliased, &mut v, |_, _, _, _| {}));
        assert!(with_cpu_f32_buffers(&mut p, &Tensor::new(), &mut m, &mut v, |_, _, _, _| {}));
    }
}
