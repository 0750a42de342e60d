//! The binaries' terminal output, which must never take the process down:
//! a closed stdout or stderr (`coordinator render … | head`, a `tee` that
//! died) makes writes fail, and `println!` would panic on that, so these
//! ignore write errors; and any panic in any thread or task ends the process
//! with a message and exit code 101, instead of dying silently inside a
//! tokio task while the rest of the process waits for it forever.

use std::io::Write;

/// A line on stdout; a failed write is ignored.
pub fn out(line: &str) {
    let _ = writeln!(std::io::stdout(), "{line}");
}

/// A line on stderr; a failed write is ignored.
pub fn err(line: &str) {
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// Exit code of a process ended by a panic (Rust's own for `main`).
pub const PANIC_EXIT: i32 = 101;

/// Makes a panic anywhere end the whole process (after the default message).
pub fn exit_on_panic() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        // the default hook prints with eprintln-like writes that ignore errors
        default(info);
        std::process::exit(PANIC_EXIT);
    }));
}
