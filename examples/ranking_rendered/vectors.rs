//! Small vector helpers on pooled features (f64, one `d`-vector per token).

/// The index of the smallest value.
pub fn argmin(xs: &[f64]) -> usize {
    (0..xs.len())
        .min_by(|&a, &b| xs[a].total_cmp(&xs[b]))
        .expect("candidates")
}

/// Population standard deviation.
pub fn std_dev(xs: &[f64]) -> f64 {
    let m = xs.iter().sum::<f64>() / xs.len().max(1) as f64;
    (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / xs.len().max(1) as f64).sqrt()
}

/// The unit-norm mean of a frame's `n x d` tokens.
pub fn unit_pool(f: &[f32], d: usize) -> Vec<f64> {
    unit(pooled_sum(f, d))
}

/// The sum of a frame's `d`-vectors (the pooled vector up to its length).
pub fn pooled_sum(f: &[f32], d: usize) -> Vec<f64> {
    let mut m = vec![0f64; d];
    for t in f.chunks(d) {
        m.iter_mut().zip(t).for_each(|(s, &x)| *s += f64::from(x));
    }
    m
}

/// `v` scaled to unit length.
pub fn unit(v: Vec<f64>) -> Vec<f64> {
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-12;
    v.into_iter().map(|x| x / norm).collect()
}

pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The mean of `xs`.
pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// `1 - cos(p - c, g - c)`, or with `projection` minus the length of `p - c`
/// along the unit direction of `g - c`.
pub fn centred_cost(p: &[f64], g: &[f64], centre: Option<&Vec<f64>>, projection: bool) -> f64 {
    let zero = vec![0.0; p.len()];
    let c = centre.unwrap_or(&zero);
    let a: Vec<f64> = p.iter().zip(c).map(|(x, m)| x - m).collect();
    let b: Vec<f64> = g.iter().zip(c).map(|(x, m)| x - m).collect();
    let dot = a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>();
    let nb = b.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-12;
    if projection {
        return -dot / nb;
    }
    let na = a.iter().map(|x| x * x).sum::<f64>().sqrt() + 1e-12;
    1.0 - dot / (na * nb)
}
