//! Adam over the trainable variables of a `VarStore`, with state that can be saved and restored
//! exactly (tch's `nn::Optimizer` does not expose its moments, so resuming with it would not be exact).

use ksgn_run::{Result, RunError};
use std::path::Path;
use tch::{nn::VarStore, Tensor};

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
    pub fn step(&mut self) {
        self.step += 1;
        let t = self.step as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        let (b1, b2, lr, eps) = (self.beta1, self.beta2, self.lr, self.eps);
        tch::no_grad(|| {
            for ((_, p), (m, v)) in self.params.iter_mut().zip(self.m.iter_mut().zip(self.v.iter_mut())) {
                let g = p.grad();
                let g = if g.defined() { g } else { p.zeros_like() };
                let _ = m.g_mul_scalar_(b1);
                let _ = m.g_add_(&(&g * (1.0 - b1)));
                let _ = v.g_mul_scalar_(b2);
                let _ = v.g_add_(&(&g * &g * (1.0 - b2)));
                let denom = (&*v / bc2).sqrt() + eps;
                let _ = p.g_sub_(&(&*m / denom * (lr / bc1)));
            }
        });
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
}
