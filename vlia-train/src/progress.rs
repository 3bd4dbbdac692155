//! Progress bars and messages of long work (generation, training, evaluation), on a
//! terminal, hidden, or shared by several runs at once.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::error::{Result, RunError};

/// Where progress bars go. indicatif hides them by itself when stderr is not a terminal.
#[derive(Clone, Debug, Default)]
pub enum ProgressOutput {
    #[default]
    Hidden,
    /// One bar at a time on stderr.
    Terminal,
    /// Several runs at once, one line each.
    Shared(MultiProgress),
}

impl ProgressOutput {
    /// A bar in the project's style.
    pub fn bar(&self, len: u64, what: &str) -> Result<ProgressBar> {
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{what} {{bar:30}} {{pos}}/{{len}} {{msg}} [{{elapsed_precise}} < {{eta_precise}}]"
            ))
            .map_err(|e| RunError::Invalid(e.to_string()))?,
        );
        Ok(match self {
            ProgressOutput::Hidden => {
                bar.set_draw_target(ProgressDrawTarget::hidden());
                bar
            }
            ProgressOutput::Terminal => bar,
            ProgressOutput::Shared(multi) => multi.add(bar),
        })
    }

    /// Prints a line above the bars (nothing when hidden).
    pub fn say(&self, message: &str) {
        match self {
            ProgressOutput::Hidden => {}
            ProgressOutput::Terminal => eprintln!("{message}"),
            // Hidden bars (stderr is not a terminal) swallow `println`: print plainly.
            ProgressOutput::Shared(multi) if multi.is_hidden() => eprintln!("{message}"),
            ProgressOutput::Shared(multi) => {
                let _ = multi.println(message);
            }
        }
    }
}
