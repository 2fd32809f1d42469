//! Does the planning cost read the model's predictions better when it
//! weighs each feature direction by how reliably the model predicts it?
//!
//! A trained predictor's K-step predictions of the recorded actions miss
//! the true frames by a residual `r = p - z` whose second moment
//! `S = E[r r^T]` (over the horizon's steps and fixed windows of a split)
//! is far from isotropic: some directions of the feature space it predicts
//! well, others hardly at all. This fits the whitening head
//! `W = ((1 - a) S + a s I)^(-1/2)` (`s` the mean eigenvalue, `a` the
//! shrinkage toward the identity: 1 gives the paper's cost, up to scale)
//! and writes it as a `cost_head` file, so the planner's cost becomes
//! `1 - cos(W x, W goal)`: directions the model cannot predict count less.
//! Not the paper's; measured in docs/table1.md ("Weighing the cost by the
//! model's own error").
//!
//! A control: `BASIS random` keeps the gains (the same spectrum) on a
//! seeded random orthonormal basis instead of the residual's directions, so
//! it tells the residual's directions from any metric as anisotropic.
//!
//! A blend: `MIX m` > 0 stacks the paper's metric under the whitened one,
//! `[c I; W]` (`2D x D`), with `c = m` times the ratio of the whitened to
//! the plain residual's RMS, so that at `m = 1` the two blocks weigh the
//! model's residual alike and the cosine reads both geometries.
//!
//! `cargo run --release --example error_whitening -- MODEL DATA OUT [SHRINK] [POWER] [WINDOWS] [SPLIT] [BASIS] [MIX]`
//! (defaults: shrink 0, power 0.5 (`W = S'^(-power)`: 0.5 whitens), 1024
//! windows, the train split, the residual's basis, no blend).

use std::path::Path;

use candle_core::{Device, Tensor};
use wmnav::record::Split;
use wmnav_learn::error_calibration::model_split_windows;

/// Eigenvalues and eigenvectors (columns of `v`, row-major) of a symmetric
/// `n x n` matrix by cyclic Jacobi rotations.
fn symmetric_eigen(mut a: Vec<f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j].powi(2))
            .sum();
        let diag: f64 = (0..n).map(|i| a[i * n + i].powi(2)).sum();
        if off <= 1e-24 * diag.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                // signum(0) is 1: a zero angle rotates by 45 deg.
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}

/// A seeded random orthonormal basis (columns of a row-major `n x n`
/// matrix): Gram-Schmidt on Gaussian columns.
fn random_orthonormal(n: usize, seed: u64) -> Vec<f64> {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    // Box-Muller.
    let mut normal = move || {
        let (u, v): (f64, f64) = (rng.random(), rng.random());
        (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    let mut cols: Vec<Vec<f64>> = Vec::with_capacity(n);
    while cols.len() < n {
        let mut c: Vec<f64> = (0..n).map(|_| normal()).collect();
        for q in &cols {
            let dot: f64 = c.iter().zip(q).map(|(a, b)| a * b).sum();
            c.iter_mut().zip(q).for_each(|(a, b)| *a -= dot * b);
        }
        let norm = c.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 {
            cols.push(c.into_iter().map(|x| x / norm).collect());
        }
    }
    (0..n * n).map(|k| cols[k % n][k / n]).collect()
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, data, out, rest @ ..] = args.as_slice() else {
        anyhow::bail!(
            "usage: error_whitening MODEL DATA OUT [SHRINK] [POWER] [WINDOWS] [SPLIT] [BASIS] [MIX]"
        );
    };
    let shrink: f64 = rest.first().map_or(Ok(0.0), |s| s.parse())?;
    anyhow::ensure!(
        (0.0..=1.0).contains(&shrink),
        "SHRINK {shrink}: use a value in [0, 1]"
    );
    let power: f64 = rest.get(1).map_or(Ok(0.5), |s| s.parse())?;
    anyhow::ensure!(
        (0.0..=2.0).contains(&power),
        "POWER {power}: use a value in [0, 2]"
    );
    let windows: usize = rest.get(2).map_or(Ok(1024), |s| s.parse())?;
    let split: Split = rest
        .get(3)
        .map_or("train", String::as_str)
        .parse()
        .map_err(|e| anyhow::anyhow!("SPLIT: {e}"))?;
    let random_basis = match rest.get(4).map_or("residual", String::as_str) {
        "residual" => false,
        "random" => true,
        s => anyhow::bail!("BASIS {s:?}: use residual or random"),
    };
    let mix: f64 = rest.get(5).map_or(Ok(0.0), |s| s.parse())?;
    anyhow::ensure!(
        mix.is_finite() && mix >= 0.0,
        "MIX {mix}: use a value >= 0 (0: the whitened head alone)"
    );
    let (model_dir, data_dir) = (Path::new(model), Path::new(data));
    let wm = wmnav_planner::WorldModel::load(model_dir, &Device::Cpu)?;
    let cfg = *wm.config();
    let horizon = wmnav_planner::CemConfig::default().horizon;
    let batch = model_split_windows(&wm, model_dir, data_dir, split, windows, horizon)?;
    let pred = wm
        .predictor
        .rollout(&batch.context, &batch.past, &batch.plan)?;
    let (b, k) = (pred.dim(0)?, pred.dim(1)?);
    let d = cfg.grid.0 * cfg.grid.1 * cfg.feat_dim;
    let r: Vec<f32> = (pred - &batch.targets)?
        .reshape((b * k, d))?
        .flatten_all()?
        .to_vec1()?;
    let rows = b * k;
    let mut s = vec![0.0f64; d * d];
    for row in r.chunks(d) {
        for i in 0..d {
            let ri = f64::from(row[i]);
            for j in 0..d {
                s[i * d + j] += ri * f64::from(row[j]);
            }
        }
    }
    s.iter_mut().for_each(|x| *x /= rows as f64);
    let (vals, mut vecs) = symmetric_eigen(s, d);
    if random_basis {
        vecs = random_orthonormal(d, 0);
    }
    let mean = vals.iter().sum::<f64>() / d as f64;
    let mut sorted = vals.clone();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let top: f64 = sorted.iter().take(d / 8).sum::<f64>() / (mean * d as f64);
    println!(
        "{model} on {data} ({split:?}, {b} windows x {k} steps): residual second moment, mean eigenvalue {mean:.4e}, \
         largest {:.4e}, smallest {:.4e}; the largest eighth of the directions hold {:.0} % of it",
        sorted[0],
        sorted[d - 1],
        100.0 * top
    );
    // W = V diag(((1 - a) l + a s)^(-power)) V^T, scaled so that its mean
    // gain is 1 (the cosine does not read the scale).
    let gain: Vec<f64> = vals
        .iter()
        .map(|&l| {
            ((1.0 - shrink) * l.max(0.0) + shrink * mean)
                .max(1e-12)
                .powf(-power)
        })
        .collect();
    let g_mean = gain.iter().sum::<f64>() / d as f64;
    let rows_out = if mix > 0.0 { 2 * d } else { d };
    let mut w = vec![0.0f32; rows_out * d];
    for i in 0..d {
        for j in 0..d {
            let x: f64 = (0..d)
                .map(|e| vecs[i * d + e] * gain[e] / g_mean * vecs[j * d + e])
                .sum();
            w[i * d + j] = x as f32;
        }
    }
    if mix > 0.0 {
        // The whitened residual's RMS over the plain one's, each gain on the
        // eigenvalue it was computed from (for BASIS random: as if it were
        // applied on the residual's own basis, so both heads get one c).
        let plain: f64 = vals.iter().map(|l| l.max(0.0)).sum();
        let white: f64 = vals
            .iter()
            .zip(&gain)
            .map(|(l, g)| l.max(0.0) * (g / g_mean).powi(2))
            .sum();
        let c = mix * (white / plain.max(1e-300)).sqrt();
        for i in 0..d {
            w[(d + i) * d + i] = c as f32;
        }
        println!("blend: the identity block at {c:.4} (mix {mix})");
    }
    Tensor::from_vec(w, (rows_out, d), &Device::Cpu)?.save_safetensors("w", out)?;
    println!("wrote {out} (w [{rows_out}, {d}], shrink {shrink}, power {power}, mix {mix})");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::symmetric_eigen;

    #[test]
    fn jacobi_diagonalises_a_symmetric_matrix() {
        let n = 3;
        let a = vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 1.0];
        let (vals, v) = symmetric_eigen(a.clone(), n);
        for e in 0..n {
            for i in 0..n {
                let av: f64 = (0..n).map(|j| a[i * n + j] * v[j * n + e]).sum();
                assert!((av - vals[e] * v[i * n + e]).abs() < 1e-9);
            }
        }
    }
}
