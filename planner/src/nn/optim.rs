//! AdamW with global gradient-norm clipping, whose state can be saved and
//! restored so that a resumed run continues exactly (candle's own AdamW keeps
//! its moments private). Defaults from the paper's appendix B: betas (0.9,
//! 0.999), weight decay 0.01, clip 1.0.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};
use serde::{Deserialize, Serialize};

/// Optimiser settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdamWConfig {
    /// beta1 (paper: 0.9).
    pub beta1: f64,
    /// beta2 (paper: 0.999).
    pub beta2: f64,
    /// Epsilon.
    pub eps: f64,
    /// Decoupled weight decay (paper: 0.01).
    pub weight_decay: f64,
    /// Global gradient-norm clip (paper: 1.0); 0 disables.
    pub clip_norm: f64,
}

impl Default for AdamWConfig {
    fn default() -> Self {
        AdamWConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.01,
            clip_norm: 1.0,
        }
    }
}

/// AdamW over named variables.
pub struct AdamW {
    cfg: AdamWConfig,
    vars: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    t: usize,
    /// Per variable: whether weight decay applies (all by default).
    decays: Vec<bool>,
}

impl AdamW {
    /// An optimiser for `vars` (name, variable), sorted by name for a stable order.
    pub fn new(mut vars: Vec<(String, Var)>, cfg: AdamWConfig) -> Result<Self> {
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let m = vars
            .iter()
            .map(|(_, v)| v.as_tensor().zeros_like())
            .collect::<Result<Vec<_>>>()?;
        let v = vars
            .iter()
            .map(|(_, v)| v.as_tensor().zeros_like())
            .collect::<Result<Vec<_>>>()?;
        let decays = vec![true; vars.len()];
        Ok(AdamW {
            cfg,
            vars,
            m,
            v,
            t: 0,
            decays,
        })
    }

    /// Exempts the variables whose name and tensor satisfy `exempt` from
    /// weight decay (DINO: biases and layer-norm parameters).
    pub fn without_decay_for(mut self, exempt: impl Fn(&str, &Tensor) -> bool) -> Self {
        for (i, (name, var)) in self.vars.iter().enumerate() {
            self.decays[i] = !exempt(name, var.as_tensor());
        }
        self
    }

    /// Changes the weight decay (for a schedule).
    pub fn set_weight_decay(&mut self, weight_decay: f64) {
        self.cfg.weight_decay = weight_decay;
    }

    /// Steps taken.
    pub fn steps(&self) -> usize {
        self.t
    }

    /// One update with learning rate `lr`; returns the gradient norm before clipping.
    pub fn step(&mut self, grads: &GradStore, lr: f64) -> Result<f64> {
        let gs: Vec<Option<Tensor>> = self
            .vars
            .iter()
            .map(|(_, v)| grads.get(v.as_tensor()).cloned())
            .collect();
        let mut sq = 0f64;
        for g in gs.iter().flatten() {
            sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
        let norm = sq.sqrt();
        let scale = if self.cfg.clip_norm > 0.0 && norm > self.cfg.clip_norm {
            self.cfg.clip_norm / norm
        } else {
            1.0
        };
        self.t += 1;
        let (b1, b2) = (self.cfg.beta1, self.cfg.beta2);
        let c1 = 1.0 - b1.powi(self.t as i32);
        let c2 = 1.0 - b2.powi(self.t as i32);
        for (i, g) in gs.into_iter().enumerate() {
            let Some(g) = g else { continue };
            let g = (g * scale)?;
            self.m[i] = ((&self.m[i] * b1)? + (&g * (1.0 - b1))?)?;
            self.v[i] = ((&self.v[i] * b2)? + (g.sqr()? * (1.0 - b2))?)?;
            let var = &self.vars[i].1;
            let wd = if self.decays[i] {
                self.cfg.weight_decay
            } else {
                0.0
            };
            let decayed = (var.as_tensor() * (1.0 - lr * wd))?;
            let update = ((&self.m[i] / c1)? / ((&self.v[i] / c2)?.sqrt()? + self.cfg.eps)?)?;
            var.set(&(decayed - (update * lr)?)?)?;
        }
        Ok(norm)
    }

    /// The moments, for a checkpoint.
    pub fn state(&self) -> HashMap<String, Tensor> {
        let mut s = HashMap::new();
        for (i, (name, _)) in self.vars.iter().enumerate() {
            s.insert(format!("m.{name}"), self.m[i].clone());
            s.insert(format!("v.{name}"), self.v[i].clone());
        }
        s
    }

    /// Restores moments and the step count from a checkpoint.
    pub fn load_state(&mut self, state: &HashMap<String, Tensor>, steps: usize) -> Result<()> {
        for (i, (name, _)) in self.vars.iter().enumerate() {
            if let (Some(m), Some(v)) = (
                state.get(&format!("m.{name}")),
                state.get(&format!("v.{name}")),
            ) {
                self.m[i] = m.clone();
                self.v[i] = v.clone();
            } else {
                candle_core::bail!("optimiser state lacks the moments of {name}");
            }
        }
        self.t = steps;
        Ok(())
    }
}
