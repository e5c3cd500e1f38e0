//! The `main` of the command-line examples: parse, run, and turn errors into exit codes.

use std::process::ExitCode;

/// Exit code 2 with `usage` on a bad command line, 1 with the message when `run` fails.
pub fn run_main<A>(
    parse: impl FnOnce() -> Result<A, String>,
    usage: &str,
    run: impl FnOnce(A) -> Result<(), String>,
) -> ExitCode {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}\n{usage}");
            return ExitCode::from(2);
        }
    };
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
