//! Rendering on the adapter found (lavapipe in CI): content assertions on
//! small scenes built in code, batch equals singles, golden images with a
//! per-pixel tolerance, top-down maps.

use std::path::{Path, PathBuf};

use wmnav_renderer::{BatchLayout, CameraConfig, RenderError, Renderer, RendererConfig, RgbImage};
use wmnav_scenes::Pose2;
use wmnav_scenes::{load_scene, Bounds, Colour, Material, Scene, SceneKind, ValidateConfig, Wall};

fn renderer() -> Renderer {
    Renderer::new(RendererConfig::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// A 10 x 10 m room whose four walls are red (east), green (north), blue (west) and yellow (south).
fn colour_room() -> Scene {
    let mut s = Scene::new(
        "colours",
        SceneKind::Indoor,
        Bounds {
            min: [0.0, 0.0],
            max: [10.0, 10.0],
        },
    );
    for (name, c) in [
        ("red", [220, 20, 20]),
        ("green", [20, 200, 20]),
        ("blue", [20, 20, 220]),
        ("yellow", [230, 220, 20]),
    ] {
        s.materials
            .insert(name.into(), Material::solid(Colour::rgb(c[0], c[1], c[2])));
    }
    let w = |from: [f64; 2], to: [f64; 2], m: &str| Wall {
        from,
        to,
        thickness: 0.2,
        height: 2.5,
        material: m.into(),
        back_material: None,
    };
    s.walls = vec![
        w([0.0, 0.0], [10.0, 0.0], "yellow"),
        w([10.0, 0.0], [10.0, 10.0], "red"),
        w([10.0, 10.0], [0.0, 10.0], "green"),
        w([0.0, 10.0], [0.0, 0.0], "blue"),
    ];
    s
}

fn mean_centre(img: &RgbImage, half: u32) -> [f64; 3] {
    let (cx, cy) = (img.width / 2, img.height / 2);
    let mut sum = [0.0; 3];
    let mut n = 0.0;
    for y in cy - half..cy + half {
        for x in cx - half..cx + half {
            let p = img.get(x, y);
            for c in 0..3 {
                sum[c] += p[c] as f64;
            }
            n += 1.0;
        }
    }
    sum.map(|s| s / n)
}

fn is_red(p: [u8; 3]) -> bool {
    p[0] > 60 && p[0] as u32 > 2 * p[1] as u32 && p[0] as u32 > 2 * p[2] as u32
}

fn red_pixels(img: &RgbImage) -> usize {
    (0..img.height)
        .flat_map(|y| (0..img.width).map(move |x| (x, y)))
        .filter(|&(x, y)| is_red(img.get(x, y)))
        .count()
}

#[test]
fn adapter_is_reported() {
    let r = renderer();
    let a = r.adapter();
    assert!(!a.name.is_empty() && !a.backend.is_empty(), "{a:?}");
    eprintln!("adapter: {a}");
}

#[test]
fn red_wall_ahead_fills_the_centre_with_red() {
    let mut r = renderer();
    r.upload_scene(&colour_room());
    // 1.6 m from the wall face: the central 16 x 16 pixels (+-9.5 degrees) see only wall.
    let img = r
        .render_view(Pose2::unwrapped(8.0, 5.0, 0.0), &CameraConfig::default())
        .unwrap();
    for y in 40..56 {
        for x in 40..56 {
            assert!(
                is_red(img.get(x, y)),
                "pixel ({x}, {y}) is {:?}",
                img.get(x, y)
            );
        }
    }
    let m = mean_centre(&img, 8);
    assert!(
        m[0] > 80.0 && m[0] > 2.5 * m[1] && m[0] > 2.5 * m[2],
        "centre colour {m:?}"
    );
}

#[test]
fn turning_around_changes_the_dominant_colour() {
    let mut r = renderer();
    r.upload_scene(&colour_room());
    let cam = CameraConfig::default();
    let east = mean_centre(
        &r.render_view(Pose2::unwrapped(5.0, 5.0, 0.0), &cam)
            .unwrap(),
        12,
    );
    let west = mean_centre(
        &r.render_view(Pose2::unwrapped(5.0, 5.0, std::f64::consts::PI), &cam)
            .unwrap(),
        12,
    );
    let dominant = |m: [f64; 3]| (0..3).max_by(|&a, &b| m[a].total_cmp(&m[b])).unwrap();
    assert_eq!(dominant(east), 0, "east {east:?}");
    assert_eq!(dominant(west), 2, "west {west:?}");
}

#[test]
fn moving_closer_to_a_wall_covers_more_pixels() {
    let mut r = renderer();
    r.upload_scene(&colour_room());
    let cam = CameraConfig::default();
    let far = red_pixels(
        &r.render_view(Pose2::unwrapped(3.0, 5.0, 0.0), &cam)
            .unwrap(),
    );
    let near = red_pixels(
        &r.render_view(Pose2::unwrapped(7.0, 5.0, 0.0), &cam)
            .unwrap(),
    );
    assert!(far > 0 && near > far + 500, "far {far}, near {near}");
}

fn batch_and_singles(layout: BatchLayout) -> Vec<(RgbImage, RgbImage)> {
    let scene = load_scene(&library("office.toml"), &ValidateConfig::default()).unwrap();
    let mut r = Renderer::new(RendererConfig {
        layout,
        ..RendererConfig::default()
    })
    .unwrap();
    r.upload_scene(&scene);
    let cam = CameraConfig {
        width: 64,
        height: 48,
        ..CameraConfig::default()
    };
    let poses: Vec<Pose2> = (0..70)
        .map(|i| Pose2::unwrapped(2.0 + 0.2 * i as f64, 7.0, 0.3 * i as f64))
        .collect();
    // 70 views do not fit one 64-view submission: this also covers a second, partial batch.
    let batch = r.render_views(&poses, &cam).unwrap();
    assert_eq!(batch.len(), poses.len());
    assert_ne!(batch[0], batch[1]);
    poses
        .iter()
        .zip(batch)
        .step_by(3)
        .map(|(p, b)| (r.render_view(*p, &cam).unwrap(), b))
        .collect()
}

#[test]
fn a_layered_batch_equals_single_renders_exactly() {
    for (i, (single, batched)) in batch_and_singles(BatchLayout::Layers).iter().enumerate() {
        assert!(
            single == batched,
            "view {}: {:?}",
            3 * i,
            single.difference(batched)
        );
    }
}

#[test]
fn a_tiled_batch_equals_single_renders_up_to_edge_pixels() {
    for (i, (single, batched)) in batch_and_singles(BatchLayout::Tiles).iter().enumerate() {
        if std::env::var_os("WMNAV_DUMP").is_some() {
            let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
            RgbImage::hstack(&[single, batched], 2, [255, 0, 255])
                .save_png(&dir.join(format!("tiles-{i}.png")))
                .unwrap();
        }
        let (w, h) = (single.width as i64, single.height as i64);
        let (mut differing, mut unmatched) = (0, 0);
        for y in 0..h {
            for x in 0..w {
                let want = single.get(x as u32, y as u32);
                // Interpolated pattern coordinates may also shift a colour by a level or two.
                let close = |p: [u8; 3]| (0..3).all(|c| p[c].abs_diff(want[c]) <= 3);
                if close(batched.get(x as u32, y as u32)) {
                    continue;
                }
                differing += 1;
                // Float rounding of the tile offset may move an edge by one pixel, and
                // make or lose a sub-pixel sliver; nothing larger.
                let near = (-1..=1).any(|dy| {
                    (-1..=1).any(|dx| {
                        let (u, v) = (x + dx, y + dy);
                        u >= 0 && v >= 0 && u < w && v < h && close(batched.get(u as u32, v as u32))
                    })
                });
                if !near {
                    unmatched += 1;
                }
            }
        }
        let n = (w * h) as f64;
        assert!(
            (differing as f64) < 0.05 * n,
            "view {}: {differing} pixels differ",
            3 * i
        );
        assert!(
            (unmatched as f64) < 0.02 * n,
            "view {}: {unmatched} pixels differ by more than an edge shift",
            3 * i
        );
    }
}

#[test]
fn errors_are_clear() {
    let mut r = renderer();
    let e = r
        .render_view(Pose2::default(), &CameraConfig::default())
        .unwrap_err();
    assert!(matches!(e, RenderError::NoScene), "{e}");
    r.upload_scene(&colour_room());
    let e = r
        .render_view(
            Pose2::default(),
            &CameraConfig {
                width: 0,
                ..CameraConfig::default()
            },
        )
        .unwrap_err();
    assert!(e.to_string().contains("each side must be 1 to"), "{e}");
}

#[test]
fn top_down_map_puts_things_where_they_are() {
    let mut s = colour_room();
    s.materials
        .insert("white".into(), Material::solid(Colour::rgb(250, 250, 250)));
    s.boxes.push(wmnav_scenes::BoxObstacle {
        center: [7.5, 2.5],
        size: [1.0, 1.0],
        yaw_deg: 0.0,
        height: 1.0,
        material: "white".into(),
    });
    let mut r = renderer();
    r.upload_scene(&s);
    let mut map = r.render_map(20.0).unwrap();
    assert_eq!((map.image.width, map.image.height), (200, 200));
    // The box at (7.5, 2.5) is at pixel (150, 150): bright; the open floor at (2.5, 7.5) is not.
    let b = map.image.get(150, 150);
    assert!(b.iter().all(|c| *c > 200), "{b:?}");
    let f = map.image.get(50, 50);
    assert!(f.iter().all(|c| *c < 200), "{f:?}");
    // The east wall (red) is along the right edge.
    assert!(
        is_red(map.image.get(198, 100)),
        "{:?}",
        map.image.get(198, 100)
    );
    map.disc([2.5, 7.5], 3.0, [0, 255, 0]);
    assert_eq!(map.image.get(50, 50), [0, 255, 0]);
}

fn library(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes/library")
        .join(name)
}

/// Compares with a committed golden image, tolerating the few levels by
/// which software rasterisers differ; on failure writes `-actual` and
/// `-difference` images next to the test binary's temp folder. Set
/// `WMNAV_UPDATE_GOLDEN=1` to rewrite the goldens.
fn check_golden(name: &str, img: &RgbImage) {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/golden")
        .join(format!("{name}.png"));
    if std::env::var_os("WMNAV_UPDATE_GOLDEN").is_some() {
        img.save_png(&golden).unwrap();
        return;
    }
    let want = RgbImage::load_png(&golden)
        .unwrap_or_else(|e| panic!("{e}; run with WMNAV_UPDATE_GOLDEN=1 to create it"));
    assert_eq!((want.width, want.height), (img.width, img.height));
    let tolerance = 12u8;
    let mut diff = RgbImage::new(img.width, img.height, [0, 0, 0]);
    let mut bad = 0;
    for y in 0..img.height {
        for x in 0..img.width {
            let (a, b) = (img.get(x, y), want.get(x, y));
            let d = (0..3).map(|c| a[c].abs_diff(b[c])).max().unwrap();
            if d > tolerance {
                bad += 1;
                diff.put(x as i64, y as i64, [255, 0, 255]);
            }
        }
    }
    let frac = bad as f64 / (img.width * img.height) as f64;
    if frac > 0.01 {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
        img.save_png(&dir.join(format!("{name}-actual.png")))
            .unwrap();
        diff.save_png(&dir.join(format!("{name}-difference.png")))
            .unwrap();
        panic!(
            "{name}: {:.2} % of pixels differ by more than {tolerance} levels; see {}",
            100.0 * frac,
            dir.display()
        );
    }
}

#[test]
fn golden_images() {
    let cam = CameraConfig::default();
    let mut r = renderer();
    let office = load_scene(&library("office.toml"), &ValidateConfig::default()).unwrap();
    r.upload_scene(&office);
    check_golden(
        "office-corridor",
        &r.render_view(Pose2::unwrapped(3.0, 7.0, 0.0), &cam)
            .unwrap(),
    );
    check_golden("office-map", &r.render_map(10.0).unwrap().image);
    let park = load_scene(&library("park.toml"), &ValidateConfig::default()).unwrap();
    r.upload_scene(&park);
    check_golden(
        "park-path",
        &r.render_view(Pose2::unwrapped(6.0, 3.0, 70f64.to_radians()), &cam)
            .unwrap(),
    );
    let lot = load_scene(&library("parking_lot.toml"), &ValidateConfig::default()).unwrap();
    r.upload_scene(&lot);
    check_golden(
        "parking-aisle",
        &r.render_view(Pose2::unwrapped(2.0, 11.0, 0.2), &cam)
            .unwrap(),
    );
}
