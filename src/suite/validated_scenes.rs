//! Scene files a suite names, validated once per distinct content in a
//! process: loading the same bytes again returns the scene validated the
//! first time (validation is deterministic, so the result is the same). A
//! process that loads many suites over the same scene files (a library
//! user's sweep, the parser fuzzer) spends its time on what changed; a file
//! whose bytes changed is read and validated afresh. Only valid scenes are
//! kept, at most [`CAPACITY`], the oldest dropped first.

use std::collections::hash_map::DefaultHasher;
use std::collections::VecDeque;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use wmnav_scenes::{parse_scene, LoadSceneError, Scene, ValidateConfig};

/// Most scenes kept.
pub const CAPACITY: usize = 64;

struct Entry {
    path: PathBuf,
    bytes_hash: u64,
    len: usize,
    scene: Scene,
}

static KEPT: Mutex<VecDeque<Entry>> = Mutex::new(VecDeque::new());

/// Reads and validates `path` with the default validation, or returns the
/// scene validated earlier from the same path and the same bytes.
pub fn load_validated(path: &Path) -> Result<Scene, LoadSceneError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadSceneError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let mut h = DefaultHasher::new();
    text.hash(&mut h);
    let bytes_hash = h.finish();
    let same = |e: &Entry| e.path == path && e.bytes_hash == bytes_hash && e.len == text.len();
    if let Some(e) = KEPT
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .iter()
        .find(|e| same(e))
    {
        return Ok(e.scene.clone());
    }
    let scene = parse_scene(&text, path, &ValidateConfig::default())?;
    let mut kept = KEPT.lock().unwrap_or_else(|p| p.into_inner());
    if kept.len() >= CAPACITY {
        kept.pop_front();
    }
    kept.push_back(Entry {
        path: path.to_path_buf(),
        bytes_hash,
        len: text.len(),
        scene: scene.clone(),
    });
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_edited_file_is_validated_again_and_an_unchanged_one_is_not_reread_wrongly() {
        let dir = std::env::temp_dir().join(format!("wmnav-kept-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("s.toml");
        let lib = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/library/office.toml");
        let good = std::fs::read_to_string(lib).unwrap();
        std::fs::write(&file, &good).unwrap();
        let a = load_validated(&file).unwrap();
        assert_eq!(load_validated(&file).unwrap(), a);
        // The same path with other bytes: validated again, its error located.
        std::fs::write(&file, good.replace("name = \"office\"", "name = \"../x\"")).unwrap();
        let e = load_validated(&file).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{}:", file.display())), "{e}");
        // Back to the good bytes: the scene again.
        std::fs::write(&file, &good).unwrap();
        assert_eq!(load_validated(&file).unwrap(), a);
        std::fs::remove_dir_all(dir).ok();
    }
}
