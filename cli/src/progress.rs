//! Progress bars shared by long-running subcommands.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar with elapsed time, position, rate and ETA; hidden when stderr is not a terminal is left to indicatif.
pub fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    let style = ProgressStyle::with_template(
        "{msg:>10} [{elapsed_precise}] {wide_bar} {pos}/{len} ({per_sec}, eta {eta})",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    pb.set_style(style);
    pb.set_message(what.to_string());
    pb
}
