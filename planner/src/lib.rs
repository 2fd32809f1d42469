//! Frozen encoders, the latent world model, its losses and training, and CEM planning (issues 5-7; not built yet).
