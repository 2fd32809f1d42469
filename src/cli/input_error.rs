//! Marks errors caused by the user's input (exit code 2) apart from failures of the run (exit code 1).

use wmnav::agent::UnknownAgent;
use wmnav::eval::ResultsFileError;
pub use wmnav::input_error::InputError;
use wmnav::record::DatasetError;
use wmnav::suite::SuiteError;
use wmnav_renderer::RenderError;
use wmnav_scenes::generate::GenerateError;
use wmnav_scenes::LoadSceneError;

/// Whether any error in the chain is the user's input.
pub fn is_input_error(err: &anyhow::Error) -> bool {
    err.chain().any(|e| {
        e.is::<InputError>()
            || e.is::<LoadSceneError>()
            || e.is::<GenerateError>()
            || e.is::<SuiteError>()
            || e.is::<UnknownAgent>()
            || e.is::<ResultsFileError>()
            || e.is::<DatasetError>()
            || matches!(
                e.downcast_ref::<RenderError>(),
                Some(RenderError::Size { .. })
            )
            // A file that cannot be read or written (missing, a directory,
            // no permission, an image format that does not exist).
            || e.is::<std::io::Error>()
            || e.is::<wmnav_renderer::ImageFileError>()
            // A model folder that is missing or malformed.
            || e.is::<wmnav_planner::ModelError>()
            // A cost head that does not load or fit the model.
            || e.is::<wmnav_planner::cost_head::CostHeadError>()
    })
}
