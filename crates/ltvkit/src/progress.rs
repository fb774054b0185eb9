//! Progress reporting from long library work without the library printing anything: the caller
//! passes an implementation (the CLI's draws indicatif bars).

use std::sync::{Mutex, MutexGuard};

/// Receives the stages of a long computation and the units of work done in each.
pub trait Progress: Sync {
    /// A new stage starts with `total` units of work.
    fn start(&self, stage: &str, total: u64);
    /// One unit of the current stage is done.
    fn advance(&self);
    /// The current stage is done.
    fn finish(&self);
}

/// Reports nothing.
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _stage: &str, _total: u64) {}
    fn advance(&self) {}
    fn finish(&self) {}
}

/// Progress of work that runs beside another reporting job: what it reports is held until
/// [`Deferred::show`], then replayed and forwarded, so that the two never report at once.
pub struct Deferred<'a> {
    inner: &'a dyn Progress,
    /// The held reports, or `None` once shown.
    held: Mutex<Option<Vec<Report>>>,
}

enum Report {
    Start(String, u64),
    Advance,
    Finish,
}

impl<'a> Deferred<'a> {
    pub fn new(inner: &'a dyn Progress) -> Self {
        Deferred {
            inner,
            held: Mutex::new(Some(Vec::new())),
        }
    }

    /// Replays the held reports on the inner progress and forwards every later one.
    pub fn show(&self) {
        let mut held = self.lock();
        for report in held.take().unwrap_or_default() {
            self.forward(&report);
        }
    }

    fn lock(&self) -> MutexGuard<'_, Option<Vec<Report>>> {
        self.held
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    fn forward(&self, report: &Report) {
        match report {
            Report::Start(stage, total) => self.inner.start(stage, *total),
            Report::Advance => self.inner.advance(),
            Report::Finish => self.inner.finish(),
        }
    }

    fn report(&self, report: Report) {
        match self.lock().as_mut() {
            Some(held) => held.push(report),
            None => self.forward(&report),
        }
    }
}

impl Progress for Deferred<'_> {
    fn start(&self, stage: &str, total: u64) {
        self.report(Report::Start(stage.to_string(), total));
    }

    fn advance(&self) {
        self.report(Report::Advance);
    }

    fn finish(&self) {
        self.report(Report::Finish);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records what it receives, in order.
    #[derive(Default)]
    struct Log(Mutex<Vec<String>>);

    impl Progress for Log {
        fn start(&self, stage: &str, total: u64) {
            self.0
                .lock()
                .unwrap()
                .push(format!("start {stage} {total}"));
        }
        fn advance(&self) {
            self.0.lock().unwrap().push("advance".into());
        }
        fn finish(&self) {
            self.0.lock().unwrap().push("finish".into());
        }
    }

    #[test]
    fn deferred_reports_are_held_until_shown_then_forwarded_in_order() {
        let log = Log::default();
        let deferred = Deferred::new(&log);
        deferred.start("beside", 3);
        deferred.advance();
        log.start("main", 1);
        log.finish();
        deferred.advance();
        deferred.show();
        deferred.advance();
        deferred.finish();
        assert_eq!(
            *log.0.lock().unwrap(),
            [
                "start main 1",
                "finish",
                "start beside 3",
                "advance",
                "advance",
                "advance",
                "finish"
            ]
        );
    }

    #[test]
    fn work_done_before_it_is_shown_is_replayed_whole() {
        let log = Log::default();
        let deferred = Deferred::new(&log);
        std::thread::scope(|s| {
            s.spawn(|| {
                deferred.start("beside", 2);
                deferred.advance();
                deferred.advance();
                deferred.finish();
            });
        });
        assert!(log.0.lock().unwrap().is_empty());
        deferred.show();
        deferred.show();
        assert_eq!(log.0.lock().unwrap().len(), 4);
    }
}
