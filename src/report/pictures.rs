//! Pictures of an episode: a top-down map with the trajectory, collisions,
//! start and goal; a strip of start / goal / final frames; an animated GIF of
//! the first-person view beside the map.

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};
use wmnav_renderer::topdown::colours;
use wmnav_renderer::{RgbImage, TopDownMap};
use wmnav_scenes::Episode;

use crate::episode::EpisodeRun;

/// The map of an episode: shortest path unknown here, so the driven
/// trajectory, collision marks, start and goal on the scene's base map.
pub fn episode_map(base: &TopDownMap, episode: &Episode, run: &EpisodeRun) -> TopDownMap {
    let mut map = base.clone();
    draw_episode(&mut map, episode, run, run.trajectory.len());
    map
}

fn draw_episode(map: &mut TopDownMap, episode: &Episode, run: &EpisodeRun, upto: usize) {
    let pts: Vec<[f64; 2]> = run.trajectory.iter().take(upto).map(|p| p.xy()).collect();
    map.polyline(&pts, 3.0, colours::TRAJECTORY);
    map.pose(episode.start.xy(), episode.start.yaw(), colours::START);
    map.pose(episode.goal.xy(), episode.goal.yaw(), colours::GOAL);
    for c in &run.collision_points {
        map.cross(*c, colours::COLLISION);
    }
    if let Some(p) = run.trajectory.get(upto.saturating_sub(1)) {
        map.disc(p.xy(), 4.0, [0, 0, 0]);
        map.disc(p.xy(), 3.0, [255, 255, 255]);
    }
}

/// Start, goal and final frames side by side, each scaled to `side` pixels high.
pub fn frame_strip(start: &RgbImage, goal: &RgbImage, last: &RgbImage, side: u32) -> RgbImage {
    let scale = |i: &RgbImage| i.resized(side * i.width / i.height.max(1), side);
    let (a, b, c) = (scale(start), scale(goal), scale(last));
    RgbImage::hstack(&[&a, &b, &c], 4, [255, 255, 255])
}

/// Writes the animated GIF: each frame the agent saw, beside the map with the trajectory so far.
pub fn write_gif(
    path: &Path,
    base: &TopDownMap,
    episode: &Episode,
    run: &EpisodeRun,
    height: u32,
) -> Result<(), image::ImageError> {
    let file = std::fs::File::create(path)?;
    let mut enc = GifEncoder::new_with_speed(file, 10);
    enc.set_repeat(Repeat::Infinite)?;
    let map_w = (base.image.width as u64 * height as u64 / base.image.height.max(1) as u64) as u32;
    for (i, frame) in run.frames.iter().enumerate() {
        let mut map = base.clone();
        draw_episode(&mut map, episode, run, (i + 1).min(run.trajectory.len()));
        let view = frame.resized(height * frame.width / frame.height.max(1), height);
        let both = RgbImage::hstack(
            &[&view, &map.image.resized(map_w, height)],
            4,
            [255, 255, 255],
        );
        let rgba: Vec<u8> = both
            .data
            .chunks(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect();
        let img = RgbaImage::from_raw(both.width, both.height, rgba).expect("buffer matches size");
        enc.encode_frame(Frame::from_parts(
            img,
            0,
            0,
            Delay::from_numer_denom_ms(250, 1),
        ))?;
    }
    Ok(())
}
