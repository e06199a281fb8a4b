//! Opening the page in the user's browser, and stopping on Ctrl-C.

use crate::AnnotateError;
use crate::server::Stopper;

/// Ask the desktop to open `url` (xdg-open, open, or start); an error says to open it by hand.
pub fn open(url: &str) -> Result<(), AnnotateError> {
    let mut cmd = if cfg!(target_os = "macos") {
        std::process::Command::new("open")
    } else if cfg!(target_os = "windows") {
        let mut c = std::process::Command::new("cmd");
        c.args(["/C", "start", ""]);
        c
    } else {
        std::process::Command::new("xdg-open")
    };
    cmd.arg(url)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map(|_| ())
        .map_err(|e| {
            AnnotateError::Runtime(format!("cannot open a browser ({e}); open {url} in one"))
        })
}

/// Stop the server on Ctrl-C (SIGINT / SIGTERM): the request in progress finishes, every write
/// being atomic, and `Server::run` returns.
pub fn stop_on_ctrl_c(stopper: Stopper) -> Result<(), AnnotateError> {
    ctrlc::set_handler(move || stopper.stop())
        .map_err(|e| AnnotateError::Runtime(format!("cannot handle Ctrl-C ({e})")))
}
