//! Writing a checkpoint folder so that a run killed while saving keeps its
//! previous checkpoint whole.
//!
//! A trainer's checkpoint is several files (weights, optimiser moments, the
//! JSON state with the step) that only make sense together. Writing them in
//! place, a kill in the middle (the 15 MB of a world model take tens of
//! milliseconds) leaves new weights beside an old step, or a truncated
//! file that will not load. [`replace_folder`] writes the new set into a
//! sibling folder and swaps it in with renames.

use std::path::{Path, PathBuf};

use candle_core::Result;

fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "checkpoint".into());
    dir.with_file_name(format!("{name}.{suffix}"))
}

/// Replaces `dir` with the files `write` puts in the folder it is given.
///
/// `write` fills `<dir>.saving` (emptied first: a kill during an earlier
/// save may have left one); files of the old `dir` that `write` did not
/// write (a model's `stop.json` or `error.json` beside its weights) are
/// carried over; then the old folder is renamed `<dir>.previous`, the new
/// one renamed `dir`, and the previous one removed. When `write` fails,
/// `dir` is left as it was. A kill between the two renames (microseconds)
/// leaves only `<dir>.previous`, the last whole checkpoint, which
/// [`recover_folder`] (called here first, and by `wmnav train --resume`)
/// renames back.
pub fn replace_folder(dir: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    recover_folder(dir)?;
    let saving = sibling(dir, "saving");
    let previous = sibling(dir, "previous");
    if saving.exists() {
        std::fs::remove_dir_all(&saving)?;
    }
    std::fs::create_dir_all(&saving)?;
    write(&saving)?;
    if dir.is_dir() {
        for entry in std::fs::read_dir(dir)? {
            let entry = entry?;
            let to = saving.join(entry.file_name());
            if entry.file_type()?.is_file() && !to.exists() {
                std::fs::copy(entry.path(), to)?;
            }
        }
        if previous.exists() {
            std::fs::remove_dir_all(&previous)?;
        }
        std::fs::rename(dir, &previous)?;
    }
    std::fs::rename(&saving, dir)?;
    if previous.exists() {
        std::fs::remove_dir_all(&previous)?;
    }
    Ok(())
}

/// Puts back the checkpoint a kill between [`replace_folder`]'s two renames
/// left as `<dir>.previous` (with `dir` missing). Returns whether it did.
pub fn recover_folder(dir: &Path) -> std::io::Result<bool> {
    let previous = sibling(dir, "previous");
    if dir.exists() || !previous.is_dir() {
        return Ok(false);
    }
    std::fs::rename(&previous, dir)?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("wmnav-ckpt-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d.join("checkpoint")
    }

    fn read(p: &Path) -> String {
        std::fs::read_to_string(p).unwrap()
    }

    #[test]
    fn a_failed_save_leaves_the_old_checkpoint_and_a_good_one_replaces_it() {
        let dir = temp("replace");
        replace_folder(&dir, |d| {
            std::fs::write(d.join("weights"), "w1")?;
            std::fs::write(d.join("state"), "s1")?;
            Ok(())
        })
        .unwrap();
        // A file another command put beside the checkpoint (stop.json).
        std::fs::write(dir.join("stop.json"), "stop").unwrap();
        // A save that dies half way: new weights written, no state.
        let e = replace_folder(&dir, |d| {
            std::fs::write(d.join("weights"), "w2")?;
            Err(candle_core::Error::Msg("killed".into()))
        });
        assert!(e.is_err());
        assert_eq!(
            (read(&dir.join("weights")), read(&dir.join("state"))),
            ("w1".into(), "s1".into())
        );
        // The next save clears the half-written folder and swaps in a whole set.
        replace_folder(&dir, |d| {
            std::fs::write(d.join("weights"), "w3")?;
            std::fs::write(d.join("state"), "s3")?;
            Ok(())
        })
        .unwrap();
        assert_eq!(
            (read(&dir.join("weights")), read(&dir.join("state"))),
            ("w3".into(), "s3".into())
        );
        assert_eq!(read(&dir.join("stop.json")), "stop", "carried over");
        let parent = dir.parent().unwrap();
        let mut names: Vec<String> = std::fs::read_dir(parent)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["checkpoint"], "no .saving or .previous left");
    }

    #[test]
    fn a_kill_between_the_renames_is_recovered() {
        let dir = temp("recover");
        assert!(!recover_folder(&dir).unwrap(), "nothing to recover");
        replace_folder(&dir, |d| Ok(std::fs::write(d.join("weights"), "w1")?)).unwrap();
        std::fs::write(dir.join("stop.json"), "stop").unwrap();
        // What a kill after `rename(dir, previous)` leaves behind.
        std::fs::rename(&dir, sibling(&dir, "previous")).unwrap();
        assert!(recover_folder(&dir).unwrap());
        assert_eq!(read(&dir.join("weights")), "w1");
        assert!(!recover_folder(&dir).unwrap(), "only once");
        // The same state met by the next save: the old files are carried over.
        std::fs::rename(&dir, sibling(&dir, "previous")).unwrap();
        replace_folder(&dir, |d| Ok(std::fs::write(d.join("weights"), "w2")?)).unwrap();
        assert_eq!(read(&dir.join("weights")), "w2");
        assert_eq!(read(&dir.join("stop.json")), "stop", "carried over");
        assert!(!sibling(&dir, "previous").exists());
    }
}
