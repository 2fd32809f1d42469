//! A trainer's JSON state file beside its safetensors (`trainer.json`,
//! `dino.json`, `reach.json`): written pretty-printed, read with the file
//! named in the error.

use std::path::Path;

use candle_core::Result;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Writes `state` as pretty JSON to `path`.
pub fn save_state(path: &Path, state: &impl Serialize) -> Result<()> {
    let json =
        serde_json::to_string_pretty(state).map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    std::fs::write(path, json)?;
    Ok(())
}

/// Reads a state written by [`save_state`].
pub fn load_state<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path)?;
    serde_json::from_str(&text)
        .map_err(|e| candle_core::Error::Msg(format!("{}: {e}", path.display())))
}
