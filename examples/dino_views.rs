//! Writes a PNG of the multi-crop views `wmnav pretrain-encoder` trains on:
//! one row per frame (the frame, its two global views, its local views),
//! drawn with the shipped settings and seed, to check the augmentation by eye.
//!
//! `cargo run --release --example dino_views -- data/default views.png [frames]`

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use wmnav::pretrain::load_frames;
use wmnav::record::{Dataset, Split};
use wmnav_planner::dino::augment::{augment, ViewKind};
use wmnav_planner::dino::{DinoConfig, FrameSource};
use wmnav_renderer::RgbImage;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(data), Some(out)) = (args.get(1), args.get(2)) else {
        anyhow::bail!("usage: dino_views DATASET OUT.png [FRAMES]");
    };
    let rows: usize = args.get(3).map_or(Ok(4), |s| s.parse())?;
    let frames = load_frames(&Dataset::open(std::path::Path::new(data))?, Split::Train)?;
    let cfg = DinoConfig::tiny().crops;
    let (w, h) = frames.size();
    // Every view is shown at the frame's size, nearest-neighbour scaled.
    let cols = 3 + cfg.local_crops;
    let mut img = RgbImage {
        width: (cols * (w + 2)) as u32,
        height: (rows * (h + 2)) as u32,
        data: vec![255; cols * (w + 2) * rows * (h + 2) * 3],
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for r in 0..rows {
        let i = r * frames.len() / rows.max(1);
        let f = frames.frame(i);
        let mut tiles = vec![(f.to_vec(), w)];
        for kind in [ViewKind::Global1, ViewKind::Global2] {
            let v = augment(f, (w, h), kind, &cfg, &mut rng);
            tiles.push((v.data, v.size));
        }
        for _ in 0..cfg.local_crops {
            let v = augment(f, (w, h), ViewKind::Local, &cfg, &mut rng);
            tiles.push((v.data, v.size));
        }
        for (c, (px, size)) in tiles.iter().enumerate() {
            for y in 0..h {
                for x in 0..w {
                    let (sy, sx) = (y * size / h, x * size / w);
                    let src = (sy * size + sx) * 3;
                    let dst = ((r * (h + 2) + y) * img.width as usize + c * (w + 2) + x) * 3;
                    img.data[dst..dst + 3].copy_from_slice(&px[src..src + 3]);
                }
            }
        }
    }
    img.save_png(std::path::Path::new(out))?;
    println!(
        "wrote {out}: {rows} frames x (frame, 2 global, {} local views)",
        cfg.local_crops
    );
    Ok(())
}
