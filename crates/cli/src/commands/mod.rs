pub mod annotate;
pub mod common;
pub mod convert;
pub mod demo;
pub mod eval;
pub mod fit_atlas;
pub mod map_mesh;
pub mod mesh_info;
pub mod overlay;
pub mod phantom;
pub mod pose;
pub mod render;
pub mod track;
// [modules: add new subcommand modules above this line]
