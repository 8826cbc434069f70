//! The `motioncost` binary: parse the command line, run it, report errors
//! as one readable chain.

use std::io::IsTerminal;
use std::process::ExitCode;

use clap::Parser;
use tracing_subscriber::fmt::format::FmtSpan;

mod cli;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    // A server logs each call (its span closes with the call's duration);
    // the other commands speak only when something is wrong.
    let serving = matches!(cli.command, cli::Command::Serve(_));
    let default = if serving { "info" } else { "warn" };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| default.into()),
        )
        .with_span_events(if serving { FmtSpan::CLOSE } else { FmtSpan::NONE })
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    match cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
