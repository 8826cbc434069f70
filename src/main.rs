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
    let (serving, format) = match &cli.command {
        cli::Command::Serve(args) => (true, args.log_format),
        _ => (false, cli::LogFormat::Text),
    };
    let default = if serving { "info" } else { "warn" };
    let logs = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| default.into()),
        )
        .with_span_events(if serving { FmtSpan::CLOSE } else { FmtSpan::NONE })
        .with_writer(std::io::stderr);
    match format {
        cli::LogFormat::Text => logs.with_ansi(std::io::stderr().is_terminal()).init(),
        cli::LogFormat::Json => logs.json().init(),
    }
    match cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of stdout has gone (`| head`): nothing went wrong.
        Err(err) if cli::is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", chain(&err));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, `: `-joined, each said once: a cause that
/// repeats the one before it (tonic's transport errors wrap an error of the
/// same words) is left out.
fn chain(err: &anyhow::Error) -> String {
    let mut said: Vec<String> = Vec::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if said.last().is_none_or(|last| !last.ends_with(&text)) {
            said.push(text);
        }
    }
    said.join(": ")
}
