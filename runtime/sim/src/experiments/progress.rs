//! How far a scenario's long work is: the experiments count their fields and runs, the binary
//! draws them ([`ProgressSink`]: a bar on a terminal). With no sink, or under `--quiet`, nothing
//! is drawn; the library itself never writes to the terminal.
use std::sync::Arc;

/// What draws the progress (the binary's bar).
pub trait ProgressSink: Send + Sync {
    /// `len` items of `what` (e.g. `hover`, `fields`) begin; `unit` names them (`runs`).
    fn start(&self, what: &str, unit: &str, len: u64) -> Box<dyn ProgressTask>;
}

/// One piece of work being drawn, advanced from any thread.
pub trait ProgressTask: Send + Sync {
    /// One more item done.
    fn inc(&self);
    /// The work ended (the bar is cleared).
    fn finish(&self);
}

/// Where [`super::Common`]'s work reports its progress: a sink, or nowhere.
#[derive(Clone, Default)]
pub struct Progress(Option<Arc<dyn ProgressSink>>);

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() { "Progress(drawn)" } else { "Progress(hidden)" })
    }
}

impl Progress {
    /// Progress drawn by `sink`.
    pub fn drawn_by(sink: Arc<dyn ProgressSink>) -> Progress {
        Progress(Some(sink))
    }

    /// No progress drawn.
    pub fn hidden() -> Progress {
        Progress(None)
    }

    /// A task of `len` items (a no-op one when hidden).
    pub fn start(&self, what: &str, unit: &str, len: u64) -> Task {
        Task(self.0.as_ref().map(|s| s.start(what, unit, len)))
    }
}

/// A started piece of work ([`Progress::start`]); finished when dropped.
pub struct Task(Option<Box<dyn ProgressTask>>);

impl Task {
    /// One more item done.
    pub fn inc(&self) {
        if let Some(t) = &self.0 {
            t.inc();
        }
    }
}

impl Drop for Task {
    fn drop(&mut self) {
        if let Some(t) = &self.0 {
            t.finish();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[derive(Default)]
    struct Recorder(Arc<Mutex<Vec<String>>>);
    struct Counting(Arc<Mutex<Vec<String>>>);
    impl ProgressSink for Recorder {
        fn start(&self, what: &str, unit: &str, len: u64) -> Box<dyn ProgressTask> {
            self.0.lock().unwrap().push(format!("start {what} {len} {unit}"));
            Box::new(Counting(self.0.clone()))
        }
    }
    impl ProgressTask for Counting {
        fn inc(&self) {
            self.0.lock().unwrap().push("inc".into());
        }
        fn finish(&self) {
            self.0.lock().unwrap().push("finish".into());
        }
    }

    #[test]
    fn a_task_reports_to_its_sink_and_finishes_when_dropped_and_a_hidden_one_reports_nothing() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let p = Progress::drawn_by(Arc::new(Recorder(seen.clone())));
        {
            let t = p.start("hover", "runs", 2);
            t.inc();
            t.inc();
        }
        assert_eq!(*seen.lock().unwrap(), ["start hover 2 runs", "inc", "inc", "finish"]);
        let t = Progress::hidden().start("hover", "runs", 2);
        t.inc();
        drop(t);
        assert_eq!(seen.lock().unwrap().len(), 4);
    }
}
