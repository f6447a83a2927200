//! The simulator's progress drawn as a bar on stderr (indicatif): the binary's side of
//! `windmpc_sim::experiments::progress`. Hidden when stderr is not a terminal (indicatif's
//! own rule), so logs and pipes get no bar.
use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Arc;
use windmpc_sim::experiments::progress::{Progress, ProgressSink, ProgressTask};

struct Bars;

struct Bar(ProgressBar);

impl ProgressSink for Bars {
    fn start(&self, what: &str, unit: &str, len: u64) -> Box<dyn ProgressTask> {
        let bar = ProgressBar::new(len);
        let template = format!("{{msg:>10}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{elapsed}} elapsed, ~{{eta}} left");
        bar.set_style(
            ProgressStyle::with_template(&template)
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_message(what.to_string());
        Box::new(Bar(bar))
    }
}

impl ProgressTask for Bar {
    fn inc(&self) {
        self.0.inc(1);
    }

    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

/// The bar every scenario's fields and runs are drawn with.
pub fn bars() -> Progress {
    Progress::drawn_by(Arc::new(Bars))
}
