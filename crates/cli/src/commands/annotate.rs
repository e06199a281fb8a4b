//! `incusreg annotate CASE_DIR ...`: the local browser tool that makes and corrects ground-truth
//! cases (docs/annotate.md). Argument conversion and output only; the tool is
//! `incusreg_annotate`.

use std::path::PathBuf;
use std::sync::Mutex;

use incusreg_annotate::case::{CaseInputs, MeshRole};
use incusreg_annotate::{AnnotateError, Server, Workspace, browser};

use crate::CliError;

#[derive(clap::Args)]
pub struct Args {
    /// The case folder to make or correct (created when missing); with --review, the folder the
    /// accepted frames' cases go into.
    pub case_dir: PathBuf,
    /// The microscope frame (PNG, JPEG, TIFF, BMP), when the case folder holds no frame.png yet.
    #[arg(long, conflicts_with = "review")]
    pub frame: Option<PathBuf>,
    /// A recording (MP4/H.264, or a folder or glob of frames) to take the case's frame from, at
    /// --at; the frame is written into the case folder as frame.png.
    #[arg(long, requires = "at", conflicts_with_all = ["frame", "review"])]
    pub video: Option<PathBuf>,
    /// With --video: the time of the frame, seconds (the frame shown then).
    #[arg(long, allow_negative_numbers = true, requires = "video")]
    pub at: Option<f64>,
    /// The patient's meshes (OBJ, PLY, .mesh; CT frame, mm): the ossicles, then the facial nerve,
    /// then the chorda; or ROLE=PATH with ROLE ossicles, facial_nerve or chorda. Default: the
    /// case folder's own.
    #[arg(long, num_args = 1..)]
    pub mesh: Vec<String>,
    /// Camera intrinsics JSON; default: a camera.json in the case folder or one or two folders
    /// up, else the microscope's f = 50,000 px with the principal point at the frame's centre.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Review the frames of an `incusreg pose` output (-o out.json): accept, correct or reject
    /// each; accepted frames become cases inside CASE_DIR.
    #[arg(long)]
    pub review: Option<PathBuf>,
    /// Port on 127.0.0.1 (0: a free one).
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Do not open the page in a browser (the address is printed either way).
    #[arg(long)]
    pub no_open: bool,
}

fn meshes(args: &[String]) -> Result<Vec<(MeshRole, PathBuf)>, CliError> {
    let mut out: Vec<(MeshRole, PathBuf)> = Vec::new();
    for a in args {
        let (role, path) = match a.split_once('=') {
            Some((r, p)) => {
                let role = MeshRole::from_key(r).ok_or_else(|| {
                    CliError::input(format!(
                        "--mesh {a}: the role must be ossicles, facial_nerve or chorda"
                    ))
                })?;
                (role, PathBuf::from(p))
            }
            None => {
                let role = MeshRole::ALL
                    .into_iter()
                    .find(|r| !out.iter().any(|(o, _)| o == r))
                    .ok_or_else(|| CliError::input(format!("--mesh {a}: three meshes at most")))?;
                (role, PathBuf::from(a))
            }
        };
        if out.iter().any(|(o, _)| *o == role) {
            return Err(CliError::input(format!(
                "--mesh {a}: the {} mesh is given twice",
                role.key()
            )));
        }
        out.push((role, path));
    }
    Ok(out)
}

fn annotate_err(e: AnnotateError) -> CliError {
    if e.is_input() {
        CliError::input(e)
    } else {
        CliError::runtime(e)
    }
}

pub fn run(args: Args) -> Result<(), CliError> {
    // A video's frame becomes the case's frame.png: the case then stands without the video.
    let frame = match (&args.video, args.at) {
        (Some(v), Some(at)) => {
            let (path, t) = incusreg_annotate::video::extract_frame(&args.case_dir, v, at)
                .map_err(annotate_err)?;
            eprintln!(
                "incusreg annotate: the frame of {} at {t:.3} s written to {}",
                v.display(),
                path.display()
            );
            Some(path)
        }
        _ => args.frame.clone(),
    };
    let inputs = CaseInputs {
        frame,
        meshes: meshes(&args.mesh)?,
        camera: args.camera.clone(),
    };
    let workspace = match &args.review {
        Some(out) => Workspace::open_review(&args.case_dir, out, &inputs),
        None => Workspace::open_case(&args.case_dir, &inputs),
    }
    .map_err(annotate_err)?;
    let server = Server::bind(args.port).map_err(annotate_err)?;
    browser::stop_on_ctrl_c(server.stopper()).map_err(annotate_err)?;
    let url = server.url();
    println!(
        "incusreg annotate: {} at {url} (Ctrl-C to stop)",
        workspace.root().display()
    );
    use std::io::Write;
    let _ = std::io::stdout().flush();
    if !args.no_open
        && let Err(e) = browser::open(&url)
    {
        eprintln!("incusreg annotate: {e}");
    }
    server.run(&Mutex::new(workspace));
    println!("incusreg annotate: stopped");
    Ok(())
}
