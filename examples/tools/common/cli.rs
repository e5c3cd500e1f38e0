//! Shared command-line pieces of the examples: turning a run's error into an exit code, and
//! the method options of the evaluation examples.

use std::process::ExitCode;

/// Exit code 1 with the message when `result` is an error (clap already exits with 2 and the
/// usage on a bad command line).
pub fn finish(result: Result<(), String>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
