//! Marks errors caused by the user's input (exit code 2) apart from failures of the run (exit code 1).

use wmnav_renderer::RenderError;
use wmnav_scenes::generate::GenerateError;
use wmnav_scenes::LoadSceneError;

/// An error in what the user gave: a flag, a file, a name.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

/// Whether any error in the chain is the user's input.
pub fn is_input_error(err: &anyhow::Error) -> bool {
    err.chain().any(|e| {
        e.is::<InputError>()
            || e.is::<LoadSceneError>()
            || e.is::<GenerateError>()
            || matches!(
                e.downcast_ref::<RenderError>(),
                Some(RenderError::Size { .. })
            )
    })
}
