//! A seeded mutation fuzzer for the scene parser and validator and the suite
//! loader: mutations of the library's and the generated scene files and the
//! suite files (the corpus, plus `tests/fuzz-corpus/`) and random bytes. No input may panic, and every
//! error must be located: it starts with the file name and, for scene files
//! and suite syntax errors, `file:line:column:`.
//!
//! CI runs a bounded number of cases; for a long run set the count and
//! optionally the seed:
//! `WMNAV_FUZZ_CASES=1000000 WMNAV_FUZZ_SEED=7 cargo test --release --test fuzz_parsers -- --nocapture`.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wmnav::suite::Suite;
use wmnav_scenes::{parse_scene, LoadSceneError, ValidateConfig};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.retain(|p| p.extension().is_some_and(|e| e == ext));
    v.sort();
    v
}

/// Values that break parsers and validators.
const TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "-1e308",
    "1e309",
    "0",
    "-0.0",
    "4294967296",
    "-1",
    "\"\"",
    "[]",
    "{}",
    "[[",
    "]]",
    "\"../..\"",
    "\"a/b\"",
    "=",
    "#",
    "\n",
    "\"\\u0000\"",
    "1e-320",
    "true",
    "[[episodes]]",
    "[[walls]]",
    "[[boxes]]",
    "[task]",
    "yaw_deg = 1e300",
];

fn mutate(rng: &mut ChaCha8Rng, base: &[u8]) -> Vec<u8> {
    let mut v = base.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = v.len().max(1);
        let at = rng.random_range(0..len);
        match rng.random_range(0..6) {
            0 if !v.is_empty() => {
                let i = at.min(v.len() - 1);
                v[i] = rng.random();
            }
            1 if !v.is_empty() => {
                let end = (at + rng.random_range(1..64)).min(v.len());
                v.drain(at.min(end)..end);
            }
            2 => {
                let t = TOKENS[rng.random_range(0..TOKENS.len())].as_bytes();
                let at = at.min(v.len());
                v.splice(at..at, t.iter().copied());
            }
            3 if !v.is_empty() => {
                // Replace a number-like run with a token.
                let start = at.min(v.len() - 1);
                let end = (start..v.len())
                    .find(|&i| !(v[i].is_ascii_digit() || v[i] == b'.' || v[i] == b'-'))
                    .unwrap_or(v.len());
                let t = TOKENS[rng.random_range(0..TOKENS.len())].as_bytes();
                v.splice(start..end, t.iter().copied());
            }
            4 if !v.is_empty() => {
                let end = (at + rng.random_range(1..200)).min(v.len());
                let chunk: Vec<u8> = v[at.min(end)..end].to_vec();
                let to = rng.random_range(0..=v.len());
                v.splice(to..to, chunk);
            }
            _ => {
                let n = rng.random_range(1..32);
                let at = at.min(v.len());
                let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                v.splice(at..at, bytes);
            }
        }
    }
    v
}

/// Whether a scene error names the file and a line and column.
fn scene_error_located(e: &LoadSceneError, name: &str) -> bool {
    let shown = e.to_string();
    let Some(rest) = shown.strip_prefix(&format!("{name}:")) else {
        return false;
    };
    // line:column: ...
    let mut parts = rest.splitn(3, ':');
    let (l, c) = (parts.next(), parts.next());
    l.is_some_and(|l| l.parse::<usize>().is_ok()) && c.is_some_and(|c| c.parse::<usize>().is_ok())
}

#[test]
fn mutated_and_random_scene_and_suite_files_never_panic_and_every_error_is_located() {
    let cases: usize = std::env::var("WMNAV_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3_000);
    let seed: u64 = std::env::var("WMNAV_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let mut scenes: Vec<Vec<u8>> = files(&root().join("scenes/library"), "toml")
        .iter()
        .chain(files(&root().join("scenes/generated"), "toml").iter())
        .chain(files(&root().join("tests/fuzz-corpus"), "toml").iter())
        .map(|p| std::fs::read(p).unwrap())
        .collect();
    scenes.push(Vec::new());
    let library = root().join("scenes/library");
    let suites: Vec<Vec<u8>> = files(&root().join("scenes/suites"), "toml")
        .iter()
        .map(|p| {
            std::fs::read_to_string(p)
                .unwrap()
                .replace("\"../library/", &format!("\"{}/", library.display()))
                .replace(
                    "\"../generated/",
                    &format!("\"{}/", root().join("scenes/generated").display()),
                )
                .into_bytes()
        })
        .collect();
    assert!(scenes.len() >= 11 && suites.len() >= 6);
    let dir = std::env::temp_dir().join(format!("wmnav-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let suite_path = dir.join("fuzzed.toml");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let config = ValidateConfig::default();
    let (mut scene_ok, mut suite_ok) = (0, 0);
    let start = std::time::Instant::now();
    for case in 0..cases {
        let suite_case = case % 5 == 4;
        let input = match rng.random_range(0..20) {
            0 => (0..rng.random_range(0..512))
                .map(|_| rng.random())
                .collect(),
            _ if suite_case => {
                let i = rng.random_range(0..suites.len());
                mutate(&mut rng, &suites[i])
            }
            _ => {
                let i = rng.random_range(0..scenes.len());
                mutate(&mut rng, &scenes[i])
            }
        };
        let text = String::from_utf8_lossy(&input).into_owned();
        if suite_case {
            std::fs::write(&suite_path, &text).unwrap();
            let r = catch_unwind(AssertUnwindSafe(|| Suite::load(&suite_path)));
            match r {
                Err(_) => {
                    panic!("case {case} (seed {seed}): the suite loader panicked on:\n{text}")
                }
                Ok(Ok(_)) => suite_ok += 1,
                Ok(Err(e)) => {
                    let shown = e.to_string();
                    assert!(
                        shown.starts_with(&suite_path.display().to_string()),
                        "case {case}: unlocated suite error {shown:?} for:\n{text}"
                    );
                }
            }
        } else {
            let r = catch_unwind(AssertUnwindSafe(|| {
                parse_scene(&text, Path::new("fuzzed.toml"), &config)
            }));
            match r {
                Err(_) => {
                    panic!("case {case} (seed {seed}): the scene parser panicked on:\n{text}")
                }
                Ok(Ok(_)) => scene_ok += 1,
                Ok(Err(e)) => assert!(
                    scene_error_located(&e, "fuzzed.toml"),
                    "case {case}: unlocated scene error {e} for:\n{text}"
                ),
            }
        }
    }
    println!(
        "{cases} cases (seed {seed}) in {:.1} s: {scene_ok} scenes and {suite_ok} suites still valid",
        start.elapsed().as_secs_f64()
    );
    // The mutations are not all fatal: some inputs stay valid (the fuzzer reaches the validator's far end).
    assert!(scene_ok > 0, "no mutated scene stayed valid");
}
