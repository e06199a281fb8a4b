pub mod annotate;
pub mod common;
pub mod convert;
pub mod demo;
pub mod eval;
pub mod map_mesh;
pub mod mesh_info;
pub mod phantom;
pub mod pose;
pub mod render;
// [modules: add new subcommand modules above this line]
