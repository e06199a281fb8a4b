use std::fmt::Display;

/// A failure to report as one line on stderr, with its exit code: 2 for bad input (a file that
/// cannot be read or parsed, an invalid argument), 1 for a failure at run time.
#[derive(Debug)]
pub struct CliError {
    pub code: u8,
    pub message: String,
}

impl CliError {
    /// Bad input: exit code 2.
    pub fn input(message: impl Display) -> Self {
        CliError {
            code: 2,
            message: one_line(message),
        }
    }

    /// Failure at run time: exit code 1.
    pub fn runtime(message: impl Display) -> Self {
        CliError {
            code: 1,
            message: one_line(message),
        }
    }
}

/// Error chains from the libraries may carry newlines; the contract is one line.
fn one_line(message: impl Display) -> String {
    message
        .to_string()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}
