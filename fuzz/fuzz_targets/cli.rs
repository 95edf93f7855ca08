//! The command line: any argument vector over the real subcommands is parsed by clap and, when
//! it parses, checked by every pre-work check of `src/guard.rs` (files it names are read, with
//! the bounded reads, never written); the result is an accepted command or an error, never a
//! panic. The input is split into arguments at newlines (at most 24 of them).
#![no_main]
use libfuzzer_sys::fuzz_target;

#[allow(dead_code, unused_imports, missing_docs, clippy::all, reason = "the binary's source included whole; only its argument parsing and checks run here")]
#[path = "../../src/main.rs"]
mod cli;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let mut args = vec!["viewteach".to_string()];
    args.extend(text.split('\n').take(24).map(str::to_string));
    let _ = cli::parse_and_check(&args);
});
