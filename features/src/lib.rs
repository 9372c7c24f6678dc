//! No code: see `Cargo.toml`. This crate only turns on, for every build of the workspace, the
//! features of shared dependencies that the torch-linked crates turn on, so that a build of
//! the torch-free crates and a build of the torch crates compile those dependencies once.
