pub mod convert;
pub mod mesh_info;
// [modules: add new subcommand modules above this line]
