//! The `furgather` command: parses arguments and calls the library (`cli`). Every
//! failure ends as one line on stderr with its exit code (`Error::exit_code`); no
//! panic trace reaches a user.

use std::process::ExitCode;

use clap::Parser;

mod cli;

/// mimalloc keeps the pages of freed blocks for the next frame's, where glibc's
/// malloc hands large ones back and faults them in again: a coverage frame
/// allocates tens of megabytes of scratch and its fragment list (about 15% of a
/// coverage frame on paper.toml, `bench` side by side).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    // A bug must still end as one line, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        // A reader's panic that is caught becomes the file's own one-line error.
        if furgather::io::in_guarded_reader() {
            return;
        }
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("furgather: internal error: {}{at}", msg.replace('\n', " "));
    }));
    let cli = match cli::Cli::try_parse() {
        Ok(c) => c,
        Err(e) if e.use_stderr() => {
            // One line, as every other failure: clap's own message spans several
            // (the value, the values allowed, a pointer to --help).
            let text = e.render().to_string();
            let line: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
                .collect();
            eprintln!(
                "furgather: {}",
                line.join("; ").trim_start_matches("error: ")
            );
            return ExitCode::from(2);
        }
        Err(e) => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
    };
    match std::panic::catch_unwind(|| cli::run(cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("furgather: {}", e.to_string().replace('\n', " "));
            ExitCode::from(e.exit_code())
        }
        Err(_) => ExitCode::from(101),
    }
}
