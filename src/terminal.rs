//! What the terminal allows: its width for wrapped text, and whether to colour.
//! (The precedence of `--color`, `NO_COLOR` and `CLICOLOR_FORCE` is decided by the
//! caller; [`default_color`] is the fallback.)

use std::io::IsTerminal;

/// The width when neither `COLUMNS` nor the terminal says.
pub const DEFAULT_WIDTH: usize = 100;

/// The line width: `COLUMNS` if it is a positive integer, else the width of the
/// terminal on standard output, else [`DEFAULT_WIDTH`].
pub fn width() -> usize {
    if let Some(w) =
        std::env::var("COLUMNS").ok().and_then(|v| v.trim().parse::<usize>().ok()).filter(|&w| w > 0)
    {
        return w;
    }
    if std::io::stdout().is_terminal() {
        if let Some(w) = terminal_columns() {
            return w;
        }
    }
    DEFAULT_WIDTH
}

/// Colour by default: standard output is a terminal and `NO_COLOR` is unset or empty.
pub fn default_color() -> bool {
    std::io::stdout().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

#[cfg(unix)]
fn terminal_columns() -> Option<usize> {
    let mut size = libc::winsize { ws_row: 0, ws_col: 0, ws_xpixel: 0, ws_ypixel: 0 };
    // SAFETY: TIOCGWINSZ writes one `winsize` into the pointer given, which points to
    // a live, properly aligned `winsize`; the file descriptor is standard output's.
    let ok = unsafe { libc::ioctl(libc::STDOUT_FILENO, libc::TIOCGWINSZ, &mut size) } == 0;
    (ok && size.ws_col > 0).then_some(usize::from(size.ws_col))
}

#[cfg(not(unix))]
fn terminal_columns() -> Option<usize> {
    None
}
