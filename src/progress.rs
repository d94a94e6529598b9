//! Progress bars for long work (hidden when stderr is not a terminal).
use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` steps drawn by an indicatif `template`.
pub fn bar(len: u64, template: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    let style = ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    pb.set_style(style);
    pb
}

/// A line above the bar, or on stderr where the bar is hidden (not a terminal), so that it is
/// never lost.
pub fn note(pb: &ProgressBar, line: String) {
    match pb.is_hidden() {
        true => eprintln!("{line}"),
        false => pb.println(line),
    }
}
