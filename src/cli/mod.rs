//! The command-line subcommands.
