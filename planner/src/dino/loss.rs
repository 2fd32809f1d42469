//! DINO's loss (Caron et al. 2021, section 3.1, Algorithm 1): the teacher's
//! output is centred (a running mean of its logits is subtracted) and
//! sharpened (a low temperature), the student's softened; the loss is the
//! cross-entropy between the two distributions over every pair of a teacher
//! view and a different student view.

use candle_core::{Result, Tensor, D};

/// Teacher probabilities `softmax((logits - center) / temp)` `[B, K]`:
/// centring and sharpening. Never differentiated (the teacher is not trained
/// by gradients).
pub fn teacher_probs(logits: &Tensor, center: &Tensor, temp: f64) -> Result<Tensor> {
    Ok(candle_nn::ops::softmax(&(logits.broadcast_sub(center)? / temp)?, D::Minus1)?.detach())
}

/// DINOv2's Sinkhorn-Knopp centring (Oquab et al. 2023, section 4; from
/// SwAV): `exp(logits / temp)` rescaled in `iterations` alternations so that
/// every output dimension gets an equal share of the batch and every row sums
/// to one. `logits` `[N, K]` is the whole batch of teacher outputs (all
/// global views); returns probabilities `[N, K]`, never differentiated.
pub fn sinkhorn_probs(logits: &Tensor, temp: f64, iterations: usize) -> Result<Tensor> {
    let (n, k) = logits.dims2()?;
    let x = (logits.detach() / temp)?;
    // Subtracting the global maximum leaves the result unchanged and keeps exp finite.
    let max = x.max_all()?.to_scalar::<f32>()? as f64;
    let mut q = (x - max)?.exp()?;
    q = (&q / q.sum_all()?.to_scalar::<f32>()? as f64)?;
    for _ in 0..iterations {
        q = (q.broadcast_div(&q.sum_keepdim(0)?)? / k as f64)?;
        q = (q.broadcast_div(&q.sum_keepdim(1)?)? / n as f64)?;
    }
    q * n as f64
}

/// The centre's EMA update `c <- m c + (1 - m) mean_rows(teacher logits)` `[1, K]`.
pub fn update_center(center: &Tensor, teacher_logits: &Tensor, momentum: f64) -> Result<Tensor> {
    let mean = teacher_logits.detach().mean_keepdim(0)?;
    (center * momentum)? + (mean * (1.0 - momentum))?
}

/// The cross-entropy `-sum_k p_k log softmax(s / temp)_k`, averaged over the
/// batch, of teacher probabilities `p` and student logits `s` (both `[B, K]`).
pub fn cross_entropy(p: &Tensor, s: &Tensor, temp: f64) -> Result<Tensor> {
    let log_q = candle_nn::ops::log_softmax(&(s / temp)?, D::Minus1)?;
    (p * log_q)?.sum(D::Minus1)?.mean_all()?.neg()
}

/// DINO's multi-crop loss: the mean over pairs (teacher view i, student view
/// j) with i != j of the cross-entropy. Teacher views are the global ones,
/// which are also the first student views.
pub fn dino_loss(teacher: &[Tensor], student: &[Tensor], student_temp: f64) -> Result<Tensor> {
    let mut total: Option<Tensor> = None;
    let mut pairs = 0usize;
    for (i, p) in teacher.iter().enumerate() {
        for (j, s) in student.iter().enumerate() {
            if i == j {
                continue;
            }
            let ce = cross_entropy(p, s, student_temp)?;
            total = Some(match total {
                None => ce,
                Some(t) => (t + ce)?,
            });
            pairs += 1;
        }
    }
    match total {
        Some(t) => t / pairs as f64,
        None => candle_core::bail!("DINO's loss needs two views or more"),
    }
}

/// Mean entropy of the rows of `p` `[B, K]`, and the entropy of their mean:
/// both near log K when the teacher collapses to uniform, both near 0 when it
/// collapses to one dimension; a healthy teacher has a low first and a high second.
pub fn entropies(p: &Tensor) -> Result<(f64, f64)> {
    let h = |q: &Tensor| -> Result<f64> {
        let lq = q.clamp(1e-12, 1.0)?.log()?;
        Ok((q * lq)?
            .sum(D::Minus1)?
            .mean_all()?
            .neg()?
            .to_scalar::<f32>()? as f64)
    };
    Ok((h(p)?, h(&p.mean_keepdim(0)?)?))
}

/// The teacher's EMA update `t <- m t + (1 - m) s` of one tensor.
pub fn ema(teacher: &Tensor, student: &Tensor, momentum: f64) -> Result<Tensor> {
    (teacher * momentum)? + (student.detach() * (1.0 - momentum))?
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn t(v: &[f32], shape: (usize, usize)) -> Tensor {
        Tensor::from_vec(v.to_vec(), shape, &Device::Cpu).unwrap()
    }
    fn values(x: &Tensor) -> Vec<f32> {
        x.flatten_all().unwrap().to_vec1().unwrap()
    }
    fn close(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
    }

    #[test]
    fn ema_by_hand() {
        // 0.75 * 1 + 0.25 * 3 = 1.5; 0.75 * -2 + 0.25 * 2 = -1.
        let out = ema(&t(&[1.0, -2.0], (1, 2)), &t(&[3.0, 2.0], (1, 2)), 0.75).unwrap();
        assert!(close(&values(&out), &[1.5, -1.0]), "{:?}", values(&out));
        // Momentum 1 keeps the teacher.
        let kept = ema(&t(&[1.0, -2.0], (1, 2)), &t(&[3.0, 2.0], (1, 2)), 1.0).unwrap();
        assert!(close(&values(&kept), &[1.0, -2.0]));
    }

    #[test]
    fn centring_by_hand() {
        // Row mean of [[1, 2], [3, 4]] is [2, 3]; 0.9 * [1, 0] + 0.1 * [2, 3] = [1.1, 0.3].
        let c = update_center(
            &t(&[1.0, 0.0], (1, 2)),
            &t(&[1.0, 2.0, 3.0, 4.0], (2, 2)),
            0.9,
        )
        .unwrap();
        assert!(close(&values(&c), &[1.1, 0.3]), "{:?}", values(&c));
        // The centre is subtracted before the softmax: centring [1, 2] by [1, 2] gives uniform.
        let p = teacher_probs(&t(&[1.0, 2.0], (1, 2)), &t(&[1.0, 2.0], (1, 2)), 0.04).unwrap();
        assert!(close(&values(&p), &[0.5, 0.5]));
    }

    #[test]
    fn sinkhorn_balances_the_batch() {
        // Two rows that both prefer dimension 0: plain softmax puts both there;
        // Sinkhorn-Knopp gives each dimension half the batch, rows still sum to one.
        let l = t(&[1.0, 0.0, 0.8, 0.0], (2, 2));
        let q = sinkhorn_probs(&l, 0.5, 50).unwrap();
        let v = values(&q);
        assert!(
            (v[0] + v[1] - 1.0).abs() < 1e-4 && (v[2] + v[3] - 1.0).abs() < 1e-4,
            "{v:?}"
        );
        assert!((v[0] + v[2] - 1.0).abs() < 1e-4, "column shares {v:?}");
        // The row with the stronger preference keeps dimension 0.
        assert!(v[0] > v[2], "{v:?}");
        // By hand, one iteration on [[a, b], [c, b]] with a = e^2, b = 1, c = e^1.6:
        // columns to 1/2 each, then rows to 1/2 each, times N = 2.
        let (a, b, c) = (2f64.exp(), 1.0, 1.6f64.exp());
        let col = [a + c, 2.0 * b];
        let m = [a / col[0], b / col[1], c / col[0], b / col[1]];
        let r = [m[0] + m[1], m[2] + m[3]];
        let want = [m[0] / r[0], m[1] / r[0], m[2] / r[1], m[3] / r[1]];
        let got = values(&sinkhorn_probs(&l, 0.5, 1).unwrap());
        for (g, w) in got.iter().zip(want) {
            assert!((*g as f64 - w).abs() < 1e-5, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn sharpening_by_hand() {
        // softmax([1, 2] / 0.5) = softmax([2, 4]) = [1, e^2] / (1 + e^2).
        let zero = t(&[0.0, 0.0], (1, 2));
        let p = teacher_probs(&t(&[1.0, 2.0], (1, 2)), &zero, 0.5).unwrap();
        let e2 = 2f32.exp();
        assert!(
            close(&values(&p), &[1.0 / (1.0 + e2), e2 / (1.0 + e2)]),
            "{:?}",
            values(&p)
        );
        // A lower temperature gives a lower entropy.
        let sharp = teacher_probs(&t(&[1.0, 2.0], (1, 2)), &zero, 0.1).unwrap();
        let soft = teacher_probs(&t(&[1.0, 2.0], (1, 2)), &zero, 1.0).unwrap();
        assert!(entropies(&sharp).unwrap().0 < entropies(&soft).unwrap().0);
    }

    #[test]
    fn loss_by_hand() {
        // Uniform teacher over 2, student logits [0, 0]: CE = ln 2.
        let p = t(&[0.5, 0.5], (1, 2));
        let ce = cross_entropy(&p, &t(&[0.0, 0.0], (1, 2)), 0.1).unwrap();
        assert!((ce.to_scalar::<f32>().unwrap() - 2f32.ln()).abs() < 1e-6);
        // Teacher [1, 0], student [ln 3, 0] at temp 1: q = [3/4, 1/4], CE = -ln(3/4).
        let p = t(&[1.0, 0.0], (1, 2));
        let ce = cross_entropy(&p, &t(&[3f32.ln(), 0.0], (1, 2)), 1.0).unwrap();
        assert!((ce.to_scalar::<f32>().unwrap() + 0.75f32.ln()).abs() < 1e-6);
        // Two teacher views, three student views: pairs (0,1), (0,2), (1,0), (1,2);
        // with student view 2 matching teacher 0 exactly the mean is over those four.
        let a = t(&[1.0, 0.0], (1, 2));
        let b = t(&[0.0, 1.0], (1, 2));
        let s = |v: [f32; 2]| t(&v, (1, 2));
        let big = 20.0;
        let l = dino_loss(&[a, b], &[s([big, 0.0]), s([0.0, big]), s([big, 0.0])], 1.0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        // (0,1): teacher a vs [0, big] ~ big; (0,2): ~0; (1,0): ~big; (1,2): ~big. Mean 3 big / 4.
        assert!((l - 0.75 * big).abs() < 1e-3, "{l}");
    }
}
