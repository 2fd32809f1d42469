//! The AdaLN predictor's planning rollout on plain `f32` buffers (paper
//! section 3.4: CEM scores every candidate by rolling the predictor out).
//!
//! The same network as [`AdaLnPredictor::advance`] with its KV cache, written
//! for inference: weights packed once ([`PackedLinear`]), layer norm,
//! modulation, RoPE, attention and GELU in loops over preallocated rows, no
//! tensor per op. Candidates are split into chunks that run their whole
//! H-step rollout on one thread each, so the two cores meet once per CEM
//! iteration instead of at every op. Every candidate row is computed the
//! same way whatever chunk, batch or episode it is grouped with, so costs
//! are byte-identical in any batch (tested); they equal the candle path to
//! float rounding (tested, and measured by `wmnav bench plan`).
//!
//! Several episodes' candidates can go through one call ([`FastAdaLn::costs`]
//! with several queries), each with its own shared context and goal: what
//! lockstep evaluation uses.

use candle_core::{Result, Tensor};
use rayon::prelude::*;

use super::adaln_vit::AdaLnPredictor;
use super::config::PredictorConfig;
use super::losses::GoalCost;
use super::packed_linear::PackedLinear;
use super::Predictor;
use crate::cost_head::CostHead;

struct FastBlock {
    ada: PackedLinear,
    qkv: PackedLinear,
    proj: PackedLinear,
    fc1: PackedLinear,
    fc2: PackedLinear,
}

/// The AdaLN predictor packed for planning.
pub struct FastAdaLn {
    cfg: PredictorConfig,
    inp: PackedLinear,
    act1: PackedLinear,
    act2: PackedLinear,
    blocks: Vec<FastBlock>,
    final_ada: PackedLinear,
    out: PackedLinear,
    /// Action standardisation `(mean, 1 / std)`.
    act_norm: Option<([f32; 4], [f32; 4])>,
}

/// One episode's planning request: its context and the candidates to score.
pub struct Query<'a> {
    /// Context features `[C, N, D]`, flat.
    pub context: &'a [f32],
    /// The C - 1 actions between the context frames `[C - 1, 4]`, flat.
    pub past: &'a [f32],
    /// Candidate plans `[B, H, 4]`, flat.
    pub plans: &'a [f32],
    /// Horizon H.
    pub horizon: usize,
}

impl Query<'_> {
    fn candidates(&self) -> usize {
        self.plans.len() / (4 * self.horizon)
    }
}

/// Candidates per chunk (one thread runs a chunk's whole rollout).
const CHUNK: usize = 32;

fn to_vec(t: &Tensor) -> Result<Vec<f32>> {
    t.flatten_all()?.to_vec1::<f32>()
}

fn pack(l: &candle_nn::Linear) -> Result<PackedLinear> {
    let w = l.weight();
    let (o, i) = w.dims2()?;
    let b = l.bias().map(to_vec).transpose()?;
    Ok(PackedLinear::new(&to_vec(w)?, b.as_deref(), o, i))
}

/// Keys and values `[2][N * d]` per (sequence, block, frame).
trait KvStore {
    fn slot(&self, seq: usize, block: usize, frame: usize) -> &[f32];
    fn slot_mut(&mut self, seq: usize, block: usize, frame: usize) -> &mut [f32];
}

/// The C - 1 shared context frames of one episode.
struct SharedKv {
    frames: usize,
    slot: usize,
    data: Vec<f32>,
}

impl KvStore for SharedKv {
    fn slot(&self, _seq: usize, block: usize, frame: usize) -> &[f32] {
        let i = (block * self.frames + frame) * self.slot;
        &self.data[i..i + self.slot]
    }
    fn slot_mut(&mut self, _seq: usize, block: usize, frame: usize) -> &mut [f32] {
        let i = (block * self.frames + frame) * self.slot;
        &mut self.data[i..i + self.slot]
    }
}

/// A chunk's candidates: frames before `c1` from their episode's shared
/// store, later frames their own.
struct CandidateKv<'a> {
    shared: Vec<&'a SharedKv>,
    c1: usize,
    horizon: usize,
    depth: usize,
    slot: usize,
    own: Vec<f32>,
}

impl CandidateKv<'_> {
    fn index(&self, seq: usize, block: usize, frame: usize) -> usize {
        ((seq * self.depth + block) * self.horizon + frame - self.c1) * self.slot
    }
}

impl KvStore for CandidateKv<'_> {
    fn slot(&self, seq: usize, block: usize, frame: usize) -> &[f32] {
        if frame < self.c1 {
            return self.shared[seq].slot(0, block, frame);
        }
        let i = self.index(seq, block, frame);
        &self.own[i..i + self.slot]
    }
    fn slot_mut(&mut self, seq: usize, block: usize, frame: usize) -> &mut [f32] {
        assert!(frame >= self.c1, "shared frames are read-only");
        let i = self.index(seq, block, frame);
        &mut self.own[i..i + self.slot]
    }
}

/// Row buffers of one `advance`.
#[derive(Default)]
struct Scratch {
    x: Vec<f32>,
    h: Vec<f32>,
    qkv: Vec<f32>,
    y: Vec<f32>,
    t: Vec<f32>,
    f1: Vec<f32>,
    a: Vec<f32>,
    c1: Vec<f32>,
    cond: Vec<f32>,
    m: Vec<f32>,
    scores: Vec<f32>,
    keys_t: Vec<f32>,
}

fn sized(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    v.resize(n, 0.0);
    &mut v[..n]
}

#[inline(always)]
fn silu(v: f32) -> f32 {
    v / (1.0 + (-v).exp())
}

/// GELU with the exact erf form, erf by the rational approximation of
/// Eigen and XLA (`generic_fast_erf_float`, within 1e-6 of libm's `erff`,
/// tested): branch-free, so the loop over a row vectorises.
#[inline(always)]
fn gelu_erf(v: f32) -> f32 {
    (erf(v * std::f32::consts::FRAC_1_SQRT_2) + 1.0) * 0.5 * v
}

/// erf of `x` (clamped to [-4, 4], beyond which it is +-1 in f32).
#[inline(always)]
pub fn erf(x: f32) -> f32 {
    let x = x.clamp(-4.0, 4.0);
    let x2 = x * x;
    let mut p = x2 * -2.726_142_3e-10 + 2.770_681_4e-8;
    p = x2 * p + -2.101_024e-6;
    p = x2 * p + -5.692_506_4e-5;
    p = x2 * p + -7.349_906_3e-4;
    p = x2 * p + -2.954_6e-3;
    p = x2 * p + -1.609_603_3e-2;
    let mut q = x2 * -1.456_607_2e-5 + -2.133_740_6e-4;
    q = x2 * q + -1.682_827e-3;
    q = x2 * q + -7.373_329e-3;
    q = x2 * q + -1.426_474e-2;
    x * p / q
}

/// Layer norm without affine parameters of each `d`-row of `x` into `out`,
/// then `out * (1 + scale) + shift` with the modulation row of the row's frame.
#[inline(always)]
fn norm_modulate(
    x: &[f32],
    out: &mut [f32],
    d: usize,
    n: usize,
    m: &[f32],
    k: usize,
    shift: usize,
) {
    let md = k * d;
    for (r, (xr, or)) in x.chunks_exact(d).zip(out.chunks_exact_mut(d)).enumerate() {
        let mrow = &m[(r / n) * md..(r / n + 1) * md];
        let (sh, sc) = (
            &mrow[shift * d..(shift + 1) * d],
            &mrow[(shift + 1) * d..(shift + 2) * d],
        );
        let mean = lane_sum(xr, |v| v) / d as f32;
        let var = lane_sum(xr, |v| (v - mean) * (v - mean)) / d as f32;
        let inv = 1.0 / (var + 1e-6).sqrt();
        for j in 0..d {
            or[j] = (xr[j] - mean) * inv * (1.0 + sc[j]) + sh[j];
        }
    }
}

/// The sum of `f(x)` over `x` in 8 interleaved partial sums (a fixed
/// order, the same on every machine; it vectorises).
#[inline(always)]
fn lane_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut acc = [0f32; 8];
    let c = x.chunks_exact(8);
    let r = c.remainder();
    for ch in c {
        for l in 0..8 {
            acc[l] += f(ch[l]);
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for v in r {
        s += f(*v);
    }
    s
}

/// `x += t * gate` with the gate row of each row's frame.
#[inline(always)]
fn gated_add(x: &mut [f32], t: &[f32], d: usize, n: usize, m: &[f32], k: usize, gate: usize) {
    let md = k * d;
    for (r, (xr, tr)) in x.chunks_exact_mut(d).zip(t.chunks_exact(d)).enumerate() {
        let g = &m[(r / n) * md + gate * d..(r / n) * md + (gate + 1) * d];
        for j in 0..d {
            xr[j] += tr[j] * g[j];
        }
    }
}

/// RoPE tables of one token for the three axes (frame, row, column).
struct RopeTables {
    parts: [usize; 3],
    /// Per token of a frame-major layout: per axis, `(cos, sin)` of width part / 2.
    cos: Vec<f32>,
    sin: Vec<f32>,
    half_total: usize,
}

impl RopeTables {
    /// Tables for frames `q0..q0 + f` of `rows x cols` tokens and head width `hd`
    /// (as `rope::Rope::from_frame`).
    fn new(q0: usize, f: usize, rows: usize, cols: usize, hd: usize) -> Self {
        let third = (hd / 3) & !1;
        let parts = [hd - 2 * third, third, third];
        let inv: Vec<Vec<f32>> = parts
            .iter()
            .map(|&p| {
                (0..p / 2)
                    .map(|i| 1.0 / 10000f32.powf(2.0 * i as f32 / p as f32))
                    .collect()
            })
            .collect();
        let half_total: usize = parts.iter().map(|p| p / 2).sum();
        let (mut cos, mut sin) = (Vec::new(), Vec::new());
        for fr in q0..q0 + f {
            for r in 0..rows {
                for c in 0..cols {
                    for (axis, pos) in [fr as f32, r as f32, c as f32].into_iter().enumerate() {
                        for &w in &inv[axis] {
                            cos.push((pos * w).cos());
                            sin.push((pos * w).sin());
                        }
                    }
                }
            }
        }
        RopeTables {
            parts,
            cos,
            sin,
            half_total,
        }
    }

    /// Rotates one head vector of token `tok` (index in the tables' layout).
    #[inline(always)]
    fn apply(&self, v: &mut [f32], tok: usize) {
        let mut off = 0;
        let mut t = tok * self.half_total;
        for &p in &self.parts {
            let half = p / 2;
            if p >= 2 {
                for i in 0..half {
                    let (x1, x2) = (v[off + i], v[off + i + half]);
                    let (c, s) = (self.cos[t + i], self.sin[t + i]);
                    v[off + i] = x1 * c - x2 * s;
                    v[off + i + half] = x1 * s + x2 * c;
                }
            }
            t += half;
            off += p;
        }
    }
}

impl FastAdaLn {
    /// Packs a predictor's weights.
    pub fn new(p: &AdaLnPredictor) -> Result<Self> {
        let l = p.layers();
        let blocks = l
            .blocks
            .iter()
            .map(|b| {
                Ok(FastBlock {
                    ada: pack(b[0])?,
                    qkv: pack(b[1])?,
                    proj: pack(b[2])?,
                    fc1: pack(b[3])?,
                    fc2: pack(b[4])?,
                })
            })
            .collect::<Result<_>>()?;
        let cfg = *p.config();
        Ok(FastAdaLn {
            inp: pack(l.inp)?,
            act1: pack(l.act1)?,
            act2: pack(l.act2)?,
            final_ada: pack(l.final_ada)?,
            out: pack(l.out)?,
            blocks,
            act_norm: cfg.action_norm.map(|n| (n.mean, n.std.map(|s| 1.0 / s))),
            cfg,
        })
    }

    /// The predictor's shape.
    pub fn config(&self) -> &PredictorConfig {
        &self.cfg
    }

    /// Feeds `f` new frames per sequence (`feats [B, F, N, D]`, the action
    /// after each `acts [B, F, 4]`) at absolute frames `q0..q0 + f`, keys and
    /// values of earlier frames from `kv` (this call's are written there);
    /// the prediction of the frame after each into `out [B, F, N, D]`.
    #[allow(clippy::too_many_arguments, unsafe_code)]
    fn advance(
        &self,
        s: &mut Scratch,
        feats: &[f32],
        acts: &[f32],
        b: usize,
        f: usize,
        q0: usize,
        kv: &mut dyn KvStore,
        out: &mut [f32],
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the features were detected at run time.
            return unsafe { self.advance_avx512(s, feats, acts, b, f, q0, kv, out) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the features were detected at run time.
            return unsafe { self.advance_avx2(s, feats, acts, b, f, q0, kv, out) };
        }
        self.advance_body(s, feats, acts, b, f, q0, kv, out)
    }

    /// [`advance`](Self::advance) compiled for AVX2 + FMA (CPUs without
    /// AVX-512: most laptops and AMD servers).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    fn advance_avx2(
        &self,
        s: &mut Scratch,
        feats: &[f32],
        acts: &[f32],
        b: usize,
        f: usize,
        q0: usize,
        kv: &mut dyn KvStore,
        out: &mut [f32],
    ) {
        self.advance_body(s, feats, acts, b, f, q0, kv, out)
    }

    /// [`advance`](Self::advance) compiled for AVX-512 (the loops vectorise;
    /// no operation changes: Rust never fuses a multiply and an add itself).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,fma,avx2")]
    #[allow(clippy::too_many_arguments)]
    fn advance_avx512(
        &self,
        s: &mut Scratch,
        feats: &[f32],
        acts: &[f32],
        b: usize,
        f: usize,
        q0: usize,
        kv: &mut dyn KvStore,
        out: &mut [f32],
    ) {
        self.advance_body(s, feats, acts, b, f, q0, kv, out)
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn advance_body(
        &self,
        s: &mut Scratch,
        feats: &[f32],
        acts: &[f32],
        b: usize,
        f: usize,
        q0: usize,
        kv: &mut dyn KvStore,
        out: &mut [f32],
    ) {
        let cfg = &self.cfg;
        let (d, fd, n) = (cfg.dim, cfg.feat_dim, cfg.tokens());
        let (heads, window) = (cfg.heads, cfg.context);
        let hd = d / heads;
        let rows = b * f * n;
        let seqs = b * f;
        let scale = (hd as f64).powf(-0.5) as f32;

        // Action conditioning, one row per (sequence, frame).
        let a = sized(&mut s.a, seqs * 4);
        a.copy_from_slice(&acts[..seqs * 4]);
        if let Some((mean, inv)) = &self.act_norm {
            for r in a.chunks_exact_mut(4) {
                for j in 0..4 {
                    r[j] = (r[j] - mean[j]) * inv[j];
                }
            }
        }
        let c1 = sized(&mut s.c1, seqs * d);
        self.act1.forward(a, seqs, c1);
        c1.iter_mut().for_each(|v| *v = silu(*v));
        let cond = sized(&mut s.cond, seqs * d);
        self.act2.forward(c1, seqs, cond);
        cond.iter_mut().for_each(|v| *v = silu(*v));

        let x = sized(&mut s.x, rows * d);
        self.inp.forward(feats, rows, x);
        let rope = RopeTables::new(q0, f, cfg.grid.0, cfg.grid.1, hd);
        for (bi, blk) in self.blocks.iter().enumerate() {
            let m = sized(&mut s.m, seqs * 6 * d);
            blk.ada.forward(&s.cond, seqs, m);
            let h = sized(&mut s.h, rows * d);
            norm_modulate(&s.x, h, d, n, &s.m, 6, 0);
            let qkv = sized(&mut s.qkv, rows * 3 * d);
            blk.qkv.forward(&s.h, rows, qkv);
            // RoPE on q and k; keys and values of the new frames to the store.
            for seq in 0..b {
                for fi in 0..f {
                    let slot = kv.slot_mut(seq, bi, q0 + fi);
                    for t in 0..n {
                        let row = ((seq * f + fi) * n + t) * 3 * d;
                        let tok = fi * n + t;
                        for hh in 0..heads {
                            let q = &mut qkv[row + hh * hd..row + (hh + 1) * hd];
                            rope.apply(q, tok);
                            let k = &mut qkv[row + d + hh * hd..row + d + (hh + 1) * hd];
                            rope.apply(k, tok);
                        }
                        slot[t * d..(t + 1) * d].copy_from_slice(&qkv[row + d..row + 2 * d]);
                        slot[n * d + t * d..n * d + (t + 1) * d]
                            .copy_from_slice(&qkv[row + 2 * d..row + 3 * d]);
                    }
                }
            }
            // Attention of each new token over the frames in its window.
            let y = sized(&mut s.y, rows * d);
            let kv: &dyn KvStore = kv;
            for seq in 0..b {
                for fi in 0..f {
                    let qf = q0 + fi;
                    let first = (qf + 1).saturating_sub(window);
                    let slots: Vec<&[f32]> = (first..=qf).map(|kf| kv.slot(seq, bi, kf)).collect();
                    let keys = slots.len() * n;
                    // Keys of each head transposed `[hd][keys]`, so a query's
                    // scores are one vector FMA over the keys per head element.
                    let kt = sized(&mut s.keys_t, heads * hd * keys);
                    for (j, slot) in slots.iter().enumerate() {
                        for tk in 0..n {
                            let col = j * n + tk;
                            for (e, v) in slot[tk * d..(tk + 1) * d].iter().enumerate() {
                                kt[e * keys + col] = *v;
                            }
                        }
                    }
                    let scores = sized(&mut s.scores, keys);
                    for t in 0..n {
                        let row = (seq * f + fi) * n + t;
                        for hh in 0..heads {
                            let q = &qkv[row * 3 * d + hh * hd..row * 3 * d + (hh + 1) * hd];
                            scores.fill(0.0);
                            for (i, qi) in q.iter().enumerate() {
                                let krow = &kt[(hh * hd + i) * keys..(hh * hd + i + 1) * keys];
                                for (sc, kv) in scores.iter_mut().zip(krow) {
                                    *sc += qi * kv;
                                }
                            }
                            let mut max = f32::NEG_INFINITY;
                            for sc in scores.iter_mut() {
                                *sc *= scale;
                                max = max.max(*sc);
                            }
                            let mut sum = 0.0;
                            for v in scores.iter_mut() {
                                *v = (*v - max).exp();
                                sum += *v;
                            }
                            let out = &mut y[row * d + hh * hd..row * d + (hh + 1) * hd];
                            out.fill(0.0);
                            for (j, slot) in slots.iter().enumerate() {
                                for tk in 0..n {
                                    let w = scores[j * n + tk] / sum;
                                    let v = &slot
                                        [n * d + tk * d + hh * hd..n * d + tk * d + (hh + 1) * hd];
                                    for (o, vv) in out.iter_mut().zip(v) {
                                        *o += w * vv;
                                    }
                                }
                            }
                        }
                    }
                }
            }
            let t = sized(&mut s.t, rows * d);
            blk.proj.forward(&s.y, rows, t);
            gated_add(&mut s.x, &s.t, d, n, &s.m, 6, 2);
            let h = sized(&mut s.h, rows * d);
            norm_modulate(&s.x, h, d, n, &s.m, 6, 3);
            let f1 = sized(&mut s.f1, rows * cfg.mlp_ratio * d);
            blk.fc1.forward(&s.h, rows, f1);
            f1.iter_mut().for_each(|v| *v = gelu_erf(*v));
            let t = sized(&mut s.t, rows * d);
            blk.fc2.forward(&s.f1, rows, t);
            gated_add(&mut s.x, &s.t, d, n, &s.m, 6, 5);
        }
        let m = sized(&mut s.m, seqs * 2 * d);
        self.final_ada.forward(&s.cond, seqs, m);
        let h = sized(&mut s.h, rows * d);
        norm_modulate(&s.x, h, d, n, &s.m, 2, 0);
        self.out.forward(&s.h, rows, &mut out[..rows * fd]);
        if cfg.delta {
            for (o, i) in out[..rows * fd].iter_mut().zip(feats) {
                *o += i;
            }
        }
    }

    /// The shared context of one query: its first C - 1 frames' keys and values.
    fn shared(&self, q: &Query<'_>) -> SharedKv {
        let cfg = &self.cfg;
        let (n, d, fd, c) = (cfg.tokens(), cfg.dim, cfg.feat_dim, cfg.context);
        let mut kv = SharedKv {
            frames: c - 1,
            slot: 2 * n * d,
            data: vec![0.0; cfg.depth * (c - 1) * 2 * n * d],
        };
        if c > 1 {
            let mut out = vec![0.0; (c - 1) * n * fd];
            self.advance(
                &mut Scratch::default(),
                &q.context[..(c - 1) * n * fd],
                &q.past[..(c - 1) * 4],
                1,
                c - 1,
                0,
                &mut kv,
                &mut out,
            );
        }
        kv
    }

    /// Rolls out every candidate of every query (all with one horizon);
    /// returns per query one value per candidate from `score(query,
    /// prediction)` (of the last prediction, or the mean over the H
    /// predictions where `every_step(query)`) and, when `keep_all`, every
    /// prediction `[B, H, N, D]`.
    fn run<S: Fn(usize, &[f32]) -> f64 + Sync, E: Fn(usize) -> bool + Sync>(
        &self,
        queries: &[Query<'_>],
        keep_all: bool,
        every_step: E,
        score: S,
    ) -> (Vec<Vec<f64>>, Vec<Vec<f32>>) {
        let cfg = &self.cfg;
        let (n, d, fd, c) = (cfg.tokens(), cfg.dim, cfg.feat_dim, cfg.context);
        let shared: Vec<SharedKv> = queries.par_iter().map(|q| self.shared(q)).collect();
        let all: Vec<(usize, usize)> = queries
            .iter()
            .enumerate()
            .flat_map(|(qi, q)| (0..q.candidates()).map(move |ci| (qi, ci)))
            .collect();
        let per = n * fd;
        let h = queries.first().map_or(0, |q| q.horizon);
        assert!(
            queries.iter().all(|q| q.horizon == h && h > 0),
            "queries planned together share one horizon"
        );
        let chunks: Vec<(Vec<f64>, Vec<f32>)> = all
            .par_chunks(CHUNK)
            .map(|chunk| {
                let b = chunk.len();
                let mut kv = CandidateKv {
                    shared: chunk.iter().map(|&(qi, _)| &shared[qi]).collect(),
                    c1: c - 1,
                    horizon: h,
                    depth: cfg.depth,
                    slot: 2 * n * d,
                    own: vec![0.0; b * cfg.depth * h * 2 * n * d],
                };
                let mut s = Scratch::default();
                let mut feats = vec![0f32; b * per];
                for (i, &(qi, _)) in chunk.iter().enumerate() {
                    feats[i * per..(i + 1) * per]
                        .copy_from_slice(&queries[qi].context[(c - 1) * per..c * per]);
                }
                let mut out = vec![0f32; b * per];
                let mut acts = vec![0f32; b * 4];
                let mut kept = Vec::new();
                let mut sums = vec![0f64; b];
                for k in 0..h {
                    for (i, &(qi, ci)) in chunk.iter().enumerate() {
                        let q = &queries[qi];
                        let a = (ci * h + k) * 4;
                        acts[i * 4..(i + 1) * 4].copy_from_slice(&q.plans[a..a + 4]);
                    }
                    self.advance(&mut s, &feats, &acts, b, 1, c - 1 + k, &mut kv, &mut out);
                    if keep_all {
                        kept.extend_from_slice(&out);
                    }
                    std::mem::swap(&mut feats, &mut out);
                    for (i, &(qi, _)) in chunk.iter().enumerate() {
                        if every_step(qi) {
                            sums[i] += score(qi, &feats[i * per..(i + 1) * per]);
                        }
                    }
                }
                let scores = chunk
                    .iter()
                    .enumerate()
                    .map(|(i, &(qi, _))| {
                        if every_step(qi) {
                            sums[i] / h as f64
                        } else {
                            score(qi, &feats[i * per..(i + 1) * per])
                        }
                    })
                    .collect();
                (scores, kept)
            })
            .collect();
        let mut scores: Vec<Vec<f64>> = queries
            .iter()
            .map(|q| Vec::with_capacity(q.candidates()))
            .collect();
        let mut preds: Vec<Vec<f32>> = queries.iter().map(|_| Vec::new()).collect();
        let mut it = all.iter();
        for (cs, kept) in chunks {
            let b = cs.len();
            let steps = if keep_all { kept.len() / (b * per) } else { 0 };
            for (i, sc) in cs.into_iter().enumerate() {
                let &(qi, _) = it.next().expect("one score per candidate");
                scores[qi].push(sc);
                for k in 0..steps {
                    let at = (k * b + i) * per;
                    preds[qi].extend_from_slice(&kept[at..at + per]);
                }
            }
        }
        (scores, preds)
    }

    /// The H predictions of every candidate of every query, `[B, H, N, D]` flat per query.
    pub fn rollouts(&self, queries: &[Query<'_>]) -> Vec<Vec<f32>> {
        self.run(queries, true, |_| false, |_, _| 0.0).1
    }

    /// The planning cost `1 - cos(pool(last prediction), pool(goal))` of
    /// every candidate of every query; `goals[q]` is `[N, D]`.
    pub fn costs(&self, queries: &[Query<'_>], goals: &[&[f32]]) -> Vec<Vec<f64>> {
        self.costs_of(queries, goals, &vec![GoalCost::Final; queries.len()])
    }

    /// As [`FastAdaLn::costs`], each query with its own [`GoalCost`].
    pub fn costs_of(
        &self,
        queries: &[Query<'_>],
        goals: &[&[f32]],
        kinds: &[GoalCost],
    ) -> Vec<Vec<f64>> {
        self.costs_with(
            queries,
            goals,
            kinds,
            &vec![None; queries.len()],
            &vec![1.0; queries.len()],
        )
    }

    /// As [`FastAdaLn::costs_of`], each query scored with its own learned
    /// metric where it has one ([`CostHead`]), else the pooled cosine, and
    /// each prediction's change from the query's last context frame
    /// stretched by the query's `scales` entry before it is scored
    /// (`z + s (x - z)`; 1: the prediction as it is; see
    /// `latent_planner::PlanRequest::change_scale`).
    pub fn costs_with(
        &self,
        queries: &[Query<'_>],
        goals: &[&[f32]],
        kinds: &[GoalCost],
        heads: &[Option<&CostHead>],
        scales: &[f32],
    ) -> Vec<Vec<f64>> {
        let (n, fd) = (self.cfg.tokens(), self.cfg.feat_dim);
        let embedded: Vec<Vec<f32>> = goals
            .iter()
            .zip(heads)
            .map(|(g, h)| match h {
                Some(h) => h.embed(g),
                None => pool(g, n, fd),
            })
            .collect();
        let every = |qi: usize| kinds[qi] == GoalCost::Mean;
        let frame = n * fd;
        self.run(queries, false, every, |qi, last| {
            let stretched: Vec<f32>;
            let last = if scales[qi] == 1.0 {
                last
            } else {
                let ctx = queries[qi].context;
                let z = &ctx[ctx.len() - frame..];
                stretched = last
                    .iter()
                    .zip(z)
                    .map(|(x, z)| z + scales[qi] * (x - z))
                    .collect();
                &stretched
            };
            score_one(last, heads[qi], &embedded[qi], n, fd)
        })
        .0
    }
}

/// One prediction's cost against its embedded goal: the cost head's where
/// the query has one, else `1 - cos` of the pooled vectors.
fn score_one(last: &[f32], head: Option<&CostHead>, goal: &[f32], n: usize, fd: usize) -> f64 {
    match head {
        Some(h) => h.cost(last, goal),
        None => {
            let p = pool(last, n, fd);
            let c: f32 = p.iter().zip(goal).map(|(a, b)| a * b).sum();
            f64::from(1.0 - c)
        }
    }
}

/// An AdaLN predictor with its weights also packed for the planning
/// rollout: `Predictor::packed` gives the packed rollout, which
/// `latent_planner::plan_costs_batch` then uses; everything else is the
/// candle predictor's. A snapshot of the weights, so for inference only.
pub struct PackedAdaLn {
    model: AdaLnPredictor,
    fast: FastAdaLn,
}

impl PackedAdaLn {
    /// Packs `model`'s weights.
    pub fn new(model: AdaLnPredictor) -> Result<Self> {
        let fast = FastAdaLn::new(&model)?;
        Ok(PackedAdaLn { model, fast })
    }

    /// The candle predictor.
    pub fn model(&self) -> &AdaLnPredictor {
        &self.model
    }
}

impl Predictor for PackedAdaLn {
    fn forward(&self, feats: &Tensor, actions: &Tensor) -> Result<Tensor> {
        self.model.forward(feats, actions)
    }
    fn context(&self) -> usize {
        self.model.context()
    }
    fn packed(&self) -> Option<&FastAdaLn> {
        Some(&self.fast)
    }
    fn step(&self, feats: &Tensor, actions: &Tensor) -> Result<Tensor> {
        self.model.step(feats, actions)
    }
    fn rollout(&self, context: &Tensor, past: &Tensor, plan: &Tensor) -> Result<Tensor> {
        self.model.rollout(context, past, plan)
    }
    fn rollout_shared(&self, context: &Tensor, past: &Tensor, plan: &Tensor) -> Result<Tensor> {
        self.model.rollout_shared(context, past, plan)
    }
}

/// The l2-normalised mean over `n` tokens of width `fd` (`losses::pool`).
fn pool(x: &[f32], n: usize, fd: usize) -> Vec<f32> {
    let mut m = vec![0f32; fd];
    for t in 0..n {
        for (a, v) in m.iter_mut().zip(&x[t * fd..(t + 1) * fd]) {
            *a += v;
        }
    }
    m.iter_mut().for_each(|v| *v /= n as f32);
    let norm = m.iter().map(|v| v * v).sum::<f32>().sqrt() + 1e-8;
    m.iter_mut().for_each(|v| *v /= norm);
    m
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_rational_erf_is_within_1e6_of_libm() {
        let worst = (-60_000..=60_000)
            .map(|i| i as f32 * 1e-4)
            .map(|x| (super::erf(x) - libm::erff(x)).abs())
            .fold(0.0, f32::max);
        assert!(worst < 1e-6, "max |erf - erff| = {worst}");
    }
}
