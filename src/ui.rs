//! How the program talks: colour, `--quiet` and the diagnostics' format, chosen once
//! from the global flags and the environment before any subcommand runs.

use std::io::IsTerminal;
use std::sync::OnceLock;

use crate::args::{ColorChoice, GlobalArgs, MessageFormat};

/// The choices in force.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Ui {
    /// Colour in diagnostics.
    pub color: bool,
    /// No summary, no progress.
    pub quiet: bool,
    /// Diagnostics as JSON lines.
    pub json: bool,
}

static UI: OnceLock<Ui> = OnceLock::new();

/// Sets the choices from the flags and the environment (once; later calls do nothing).
pub fn init(global: &GlobalArgs) {
    let env = |name: &str| std::env::var_os(name).map(|v| v.to_string_lossy().into_owned());
    let color = decide_color(
        global.color,
        env("NO_COLOR").as_deref(),
        env("CLICOLOR_FORCE").as_deref(),
        std::io::stderr().is_terminal(),
    );
    let _ = UI.set(Ui { color, quiet: global.quiet, json: global.message_format == MessageFormat::Json });
}

/// Also JSON diagnostics from here on (`check --json`); before [`init`] only.
pub fn init_with_json(global: &GlobalArgs, json: bool) {
    if json {
        init(&GlobalArgs { color: global.color, quiet: global.quiet, message_format: MessageFormat::Json });
    } else {
        init(global);
    }
}

fn get() -> Ui {
    UI.get().copied().unwrap_or_default()
}

/// Colour diagnostics?
pub fn color() -> bool {
    get().color
}

/// `--quiet`?
pub fn quiet() -> bool {
    get().quiet
}

/// `--message-format json`?
pub fn json_messages() -> bool {
    get().json
}

/// Colour or not, by the precedence `--color` > `NO_COLOR` > `CLICOLOR_FORCE` >
/// whether standard error is a terminal (no-color.org; bixense.com/clicolors: a
/// variable counts when set and non-empty, CLICOLOR_FORCE also not `0`).
pub fn decide_color(
    choice: ColorChoice,
    no_color: Option<&str>,
    clicolor_force: Option<&str>,
    terminal: bool,
) -> bool {
    match choice {
        ColorChoice::Always => true,
        ColorChoice::Never => false,
        ColorChoice::Auto if no_color.is_some_and(|v| !v.is_empty()) => false,
        ColorChoice::Auto if clicolor_force.is_some_and(|v| !v.is_empty() && v != "0") => true,
        ColorChoice::Auto => terminal,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flag_beats_environment_beats_terminal() {
        use ColorChoice::*;
        // --color wins over everything.
        assert!(decide_color(Always, Some("1"), None, false));
        assert!(!decide_color(Never, None, Some("1"), true));
        // NO_COLOR beats CLICOLOR_FORCE and the terminal.
        assert!(!decide_color(Auto, Some("1"), Some("1"), true));
        // An empty NO_COLOR does not count.
        assert!(decide_color(Auto, Some(""), None, true));
        // CLICOLOR_FORCE beats the terminal, unless it is `0` or empty.
        assert!(decide_color(Auto, None, Some("1"), false));
        assert!(!decide_color(Auto, None, Some("0"), false));
        assert!(!decide_color(Auto, None, Some(""), false));
        assert!(decide_color(Auto, None, None, true));
        assert!(!decide_color(Auto, None, None, false));
    }
}
