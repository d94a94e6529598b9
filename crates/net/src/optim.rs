//! AdamW with a one-cycle learning-rate schedule, written on tensors so that its state (the
//! moment estimates) goes into checkpoints and a resumed run continues bit for bit
//! (tch's own optimizers keep their state inside libtorch, out of reach of a checkpoint).
use std::f64::consts::PI;
use tch::{nn::VarStore, Kind, Tensor};

/// One-cycle schedule (PyTorch's OneCycleLR, cosine annealing, two phases): from
/// `max_lr / div` up to `max_lr` over the first `pct_start` of the steps, then down to
/// `max_lr / (div * final_div)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OneCycle {
    pub max_lr: f64,
    pub total_steps: u64,
    pub pct_start: f64,
    pub div: f64,
    pub final_div: f64,
}

impl OneCycle {
    pub const fn new(max_lr: f64, total_steps: u64, pct_start: f64) -> Self {
        OneCycle {
            max_lr,
            total_steps,
            pct_start,
            div: 25.0,
            final_div: 1e4,
        }
    }

    pub fn lr(&self, step: u64) -> f64 {
        let cos =
            |a: f64, b: f64, t: f64| b + (a - b) * 0.5 * (1.0 + (PI * t.clamp(0.0, 1.0)).cos());
        let start = self.max_lr / self.div;
        let end = start / self.final_div;
        let up = (self.pct_start * self.total_steps as f64).max(1.0);
        let s = step as f64;
        if s <= up {
            cos(start, self.max_lr, s / up)
        } else {
            let down = (self.total_steps as f64 - up).max(1.0);
            cos(self.max_lr, end, (s - up) / down)
        }
    }
}

/// The learning-rate multiple of the encoder blocks' residual scales (`*.scale`,
/// `NetConfig::block_scale`). A scale is one factor per channel and a grown block's starts at
/// 0: Adam moves a parameter by about the learning rate per step, so at a fine-tuning rate of
/// 1e-4 a new block could reach no more than 0.1 in a thousand steps.
pub const SCALE_LR_MULTIPLIER: f64 = 20.0;

/// AdamW (decoupled weight decay) over a var store's trainable variables, in name order.
#[derive(Debug)]
pub struct AdamW {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
    /// Steps taken (for bias correction).
    pub step: u64,
    params: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

impl AdamW {
    pub fn new(vs: &VarStore, weight_decay: f64) -> Self {
        let mut params: Vec<(String, Tensor)> = vs
            .variables()
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .collect();
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let m = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let v = params.iter().map(|(_, p)| p.zeros_like()).collect();
        AdamW {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay,
            step: 0,
            params,
            m,
            v,
        }
    }

    pub fn zero_grad(&mut self) {
        for (_, p) in self.params.iter_mut() {
            p.zero_grad();
        }
    }

    /// Scales gradients so that their global L2 norm is at most `max`; returns the norm before.
    pub fn clip_grad_norm(&mut self, max: f64) -> f64 {
        tch::no_grad(|| {
            let norms: Vec<Tensor> = self
                .params
                .iter()
                .map(|(_, p)| p.grad())
                .filter(|g| g.defined())
                .map(|g| g.square().sum(Kind::Double))
                .collect();
            if norms.is_empty() {
                return 0.0;
            }
            let total = Tensor::stack(&norms, 0)
                .sum(Kind::Double)
                .sqrt()
                .double_value(&[]);
            if total.is_finite() && total > max {
                let c = max / (total + 1e-6);
                for (_, p) in &self.params {
                    let mut g = p.grad();
                    if g.defined() {
                        let _ = g.g_mul_scalar_(c);
                    }
                }
            }
            total
        })
    }

    pub fn step(&mut self, lr: f64) {
        self.step += 1;
        let t = self.step as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        tch::no_grad(|| {
            for (((name, p), m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let lr = match name.ends_with(".scale") {
                    true => lr * SCALE_LR_MULTIPLIER,
                    false => lr,
                };
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.g_mul_scalar_(self.beta1);
                let _ = m.g_add_(&(&g * (1.0 - self.beta1)));
                let _ = v.g_mul_scalar_(self.beta2);
                let _ = v.g_add_(&(g.square() * (1.0 - self.beta2)));
                let _ = p.g_mul_scalar_(1.0 - lr * self.weight_decay);
                let denom = (&*v / bc2).sqrt() + self.eps;
                let _ = p.g_add_(&(&*m / &denom * (-lr / bc1)));
            }
        })
    }

    /// The moment tensors by name, for a checkpoint.
    pub fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = vec![];
        for ((name, _), (m, v)) in self.params.iter().zip(self.m.iter().zip(&self.v)) {
            out.push((format!("optim.m.{name}"), m.shallow_clone()));
            out.push((format!("optim.v.{name}"), v.shallow_clone()));
        }
        out
    }

    /// Restores the moments saved by [`AdamW::state`]; every one must be present and match.
    pub fn load_state(
        &mut self,
        tensors: &std::collections::HashMap<String, Tensor>,
        step: u64,
    ) -> Result<(), String> {
        tch::no_grad(|| {
            for ((name, p), (m, v)) in self.params.iter().zip(self.m.iter_mut().zip(&mut self.v)) {
                for (key, dst) in [
                    (format!("optim.m.{name}"), &mut *m),
                    (format!("optim.v.{name}"), &mut *v),
                ] {
                    let src = tensors.get(&key).ok_or_else(|| format!("missing {key}"))?;
                    if src.size() != p.size() {
                        return Err(format!(
                            "{key}: shape {:?}, expected {:?}",
                            src.size(),
                            p.size()
                        ));
                    }
                    dst.copy_(src);
                }
            }
            Ok(())
        })?;
        self.step = step;
        Ok(())
    }
}
