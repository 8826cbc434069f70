//! `motioncost token add`: a new bearer token for `serve --tokens`. The
//! token is printed once and only its hash is written, so the file can be
//! shared with the server (or a Kubernetes Secret) without handing out
//! access; a lost token is replaced, not recovered.

use std::fs::OpenOptions;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use motioncost::service::Tokens;
use motioncost::service::auth::{Role, TokenEntry, new_token};

#[derive(Debug, Subcommand)]
pub enum TokenCommand {
    /// Generate a token, append its role and hash to the tokens file
    /// (created with mode 0600) and print the token once.
    Add(AddArgs),
}

#[derive(Debug, Args)]
pub struct AddArgs {
    /// read (queries, maps, get, list), write (and uploads, classes,
    /// builds) or admin (and deletes).
    #[arg(long)]
    pub role: Role,
    /// The tokens file `motioncost serve --tokens` reads.
    #[arg(long, value_name = "FILE")]
    pub tokens: PathBuf,
    /// Whose token this is, kept beside the hash and shown in logs.
    #[arg(long, default_value = "")]
    pub label: String,
}

pub fn run(command: &TokenCommand) -> anyhow::Result<()> {
    match command {
        TokenCommand::Add(args) => add(args),
    }
}

fn add(args: &AddArgs) -> anyhow::Result<()> {
    if args.label.chars().any(char::is_control) {
        bail!("--label must be one line of text");
    }
    let path = &args.tokens;
    // A file the server would refuse is better fixed now than found at the
    // next restart, with one more token in it.
    if path.exists() {
        Tokens::load(path).context("the existing tokens file does not parse")?;
    }
    let token = new_token().context("asking the OS for random bytes")?;
    let entry = TokenEntry::new(args.role, &token, &args.label);
    let mut options = OpenOptions::new();
    options.read(true).append(true).create(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let mut file = options.open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut line = String::new();
    if !ends_with_newline(&mut file)? {
        line.push('\n');
    }
    line.push_str(&format!("{entry}\n"));
    file.write_all(line.as_bytes())
        .and_then(|()| file.sync_all())
        .with_context(|| format!("writing {}", path.display()))?;
    println!("{token}");
    eprintln!(
        "added a {} token to {}; this is the only time it is shown \
         (a running server takes it on SIGHUP)",
        args.role,
        path.display()
    );
    Ok(())
}

/// Whether the file is empty or ends a line, so an appended entry starts
/// on a line of its own.
fn ends_with_newline(file: &mut std::fs::File) -> anyhow::Result<bool> {
    if file.seek(SeekFrom::End(0))? == 0 {
        return Ok(true);
    }
    file.seek(SeekFrom::End(-1))?;
    let mut last = [0u8];
    file.read_exact(&mut last)?;
    Ok(last[0] == b'\n')
}
