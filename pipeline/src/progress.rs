//! Progress of a build: an indicatif bar on a terminal, plain tracing lines otherwise.

use indicatif::{ProgressBar, ProgressStyle};

pub struct Progress {
    bar: Option<ProgressBar>,
    total: u64,
    done: std::sync::atomic::AtomicU64,
}

impl Progress {
    pub fn new(terminal: bool, total: u64) -> Self {
        let bar = terminal.then(|| {
            let b = ProgressBar::new(total);
            if let Ok(style) = ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} stage-shards {msg}") {
                b.set_style(style);
            }
            b
        });
        Self { bar, total, done: std::sync::atomic::AtomicU64::new(0) }
    }

    pub fn step(&self, stage: &str, shard: u32) {
        let n = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        match &self.bar {
            Some(b) => {
                b.set_message(format!("{stage} shard {shard}"));
                b.inc(1);
            }
            None => tracing::info!("{n}/{} {stage} shard {shard} done", self.total),
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
