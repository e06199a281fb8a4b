//! `incusreg annotate`: a local browser tool to make and correct ground-truth cases — the pose of
//! the patient's meshes in a microscope frame and the mask of the visible incus — in the layout
//! `incusreg eval` and `python -m incusreg.train --cases` read (docs/annotate.md).
//!
//! - [`folder`]: the case folder, reached only through fixed file names; links out refused.
//! - [`case`]: a case's inputs and annotation, read from and written to that layout.
//! - [`overlay`], [`pick`]: the project's renderer draws the meshes for the page and says which
//!   triangle a click hits.
//! - [`register`]: PnP-guided registration from clicked 2D–3D pairs.
//! - [`auto`]: the pipeline's pose as a start.
//! - [`review`]: walking through the frames of an `incusreg pose` output.
//! - [`workspace`]: the operations the page asks for; [`server`]: the HTTP side (its wire
//!   format, bounded in every buffer and read, in `http.rs`).

pub mod auto;
pub mod browser;
pub mod case;
mod error;
pub mod folder;
mod http;
pub mod overlay;
pub mod pick;
pub mod register;
pub mod review;
pub mod server;
pub mod video;
pub mod workspace;

pub use error::AnnotateError;
pub use server::{DEADLINE, MAX_BODY, MAX_CONNECTIONS, Reply, Server, Stopper, route};
pub use workspace::Workspace;
