//! Average-pooling a patch grid to a coarser one: what every model input
//! and the `tiny-dino-head` encoder do to an encoder's tokens.

/// Average-pools a `h x w` grid of `d`-vectors to `gh x gw` (bins by integer division).
pub fn pool_grid(
    src: &[f32],
    (h, w): (usize, usize),
    d: usize,
    (gh, gw): (usize, usize),
) -> Vec<f32> {
    let mut out = vec![0f32; gh * gw * d];
    let mut count = vec![0f32; gh * gw];
    for y in 0..h {
        for x in 0..w {
            let (by, bx) = (y * gh / h, x * gw / w);
            let o = (by * gw + bx) * d;
            for k in 0..d {
                out[o + k] += src[(y * w + x) * d + k];
            }
            count[by * gw + bx] += 1.0;
        }
    }
    for (i, c) in count.iter().enumerate() {
        for k in 0..d {
            out[i * d + k] /= c.max(1.0);
        }
    }
    out
}
