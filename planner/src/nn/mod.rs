//! Network building blocks shared by the predictors (AdaLN, DINO-WM), the
//! networks that train encoders (DINO, reach-vit) and their optimiser:
//! attention, layer norms, RoPE, the pre-norm ViT block with DINOv2's tensor
//! names, AdamW, the JSON state file of a trainer's checkpoint and the folder swap
//! that writes a checkpoint whole ([`replace_folder`]). The frozen `VitEncoder` (`encoder::vit`) keeps its own
//! inference block on candle's fused kernels: the feature caches and the
//! shipped models were made with it.

mod attention;
mod checkpoint_folder;
pub mod optim;
mod rope;
mod state_file;
mod vit_block;

pub use attention::{attend, layer_norm, lin, plain_layer_norm, self_attention, split_qkv};
pub use checkpoint_folder::{recover_folder, replace_folder};
pub use optim::{AdamW, AdamWConfig};
pub use rope::Rope;
pub use state_file::{load_state, save_state};
pub use vit_block::{position_resize_matrix, Named, VitBlock};
