//! Per-task timing: every block of every stage and every exchange, per rank and thread.
//! The events become a Chrome trace (open it in Perfetto, ui.perfetto.dev, or
//! chrome://tracing) and the per-rank totals that a load balancer needs.

use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// The thread id events of a rank's communication (main) thread carry.
pub const COMM_THREAD: usize = 999;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Event {
    pub rank: usize,
    /// Worker index in the rank's pool, or [`COMM_THREAD`].
    pub thread: usize,
    pub step: u64,
    /// Stage name (`density`, `pressure_sweep`, …) or exchange name.
    pub name: String,
    /// `interior`, `border` or `exchange`.
    pub category: String,
    /// First stored particle of the block (0 for exchanges).
    pub block: usize,
    pub particles: usize,
    /// Microseconds since the run's epoch.
    pub start_us: f64,
    pub duration_us: f64,
}

/// The events of one rank.
pub struct Trace {
    rank: usize,
    epoch: Instant,
    step: AtomicU64,
    events: Mutex<Vec<Event>>,
}

impl Trace {
    /// A rank's trace; ranks of one process share `epoch`.
    pub fn new(rank: usize, epoch: Instant) -> Self {
        Self { rank, epoch, step: AtomicU64::new(0), events: Mutex::new(Vec::new()) }
    }

    pub fn set_step(&self, step: u64) {
        self.step.store(step, Ordering::Relaxed);
    }

    #[allow(clippy::too_many_arguments)]
    fn push(
        &self,
        thread: usize,
        name: &str,
        category: &str,
        block: usize,
        particles: usize,
        start: Instant,
        end: Instant,
    ) {
        let e = Event {
            rank: self.rank,
            thread,
            step: self.step.load(Ordering::Relaxed),
            name: name.to_string(),
            category: category.to_string(),
            block,
            particles,
            start_us: start.saturating_duration_since(self.epoch).as_secs_f64() * 1e6,
            duration_us: end.saturating_duration_since(start).as_secs_f64() * 1e6,
        };
        self.events.lock().unwrap_or_else(|e| e.into_inner()).push(e);
    }

    /// A block of a stage ran on the calling worker thread.
    pub fn task(&self, name: &str, category: &str, block: usize, particles: usize, start: Instant, end: Instant) {
        let thread = rayon::current_thread_index().unwrap_or(COMM_THREAD);
        self.push(thread, name, category, block, particles, start, end);
    }

    /// The rank's communication thread exchanged from `start` to `end`.
    pub fn exchange(&self, name: &str, start: Instant, end: Instant) {
        self.push(COMM_THREAD, name, "exchange", 0, 0, start, end);
    }

    /// The events so far, leaving the trace empty.
    pub fn take(&self) -> Vec<Event> {
        std::mem::take(&mut *self.events.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

/// Writes events of all ranks as a Chrome trace (`{"traceEvents": [...]}`): one process
/// per rank, one track per worker thread and one for communication.
/// The stage scheduler's task and exchange times, as trace events.
impl crate::stage::Recorder for Trace {
    fn task(
        &self,
        stage: &'static str,
        group: crate::stage::Group,
        block: usize,
        particles: usize,
        start: Instant,
        end: Instant,
    ) {
        Trace::task(self, stage, group.name(), block, particles, start, end);
    }

    fn exchange(&self, what: &'static str, start: Instant, end: Instant) {
        Trace::exchange(self, what, start, end);
    }
}

pub fn write_chrome_trace(path: &Path, events: &[Event]) -> std::io::Result<()> {
    let mut out = Vec::with_capacity(events.len() + 16);
    let mut named = std::collections::BTreeSet::new();
    for e in events {
        if named.insert((e.rank, e.thread)) {
            let thread_name =
                if e.thread == COMM_THREAD { "communication".to_string() } else { format!("worker {}", e.thread) };
            out.push(serde_json::json!({"name": "thread_name", "ph": "M", "pid": e.rank, "tid": e.thread, "args": {"name": thread_name}}));
            out.push(serde_json::json!({"name": "process_name", "ph": "M", "pid": e.rank, "args": {"name": format!("rank {}", e.rank)}}));
        }
        out.push(serde_json::json!({
            "name": if e.category == "exchange" { format!("exchange {}", e.name) } else { format!("{} [{}]", e.name, e.category) },
            "cat": e.category, "ph": "X", "pid": e.rank, "tid": e.thread,
            "ts": e.start_us, "dur": e.duration_us,
            "args": {"step": e.step, "block": e.block, "particles": e.particles},
        }));
    }
    let text = serde_json::to_vec(&serde_json::json!({"traceEvents": out, "displayTimeUnit": "ms"}))?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

/// How much of the message wait of each exchange was hidden behind interior work.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Overlap {
    /// Total time the communication threads spent in exchanges of stages [µs].
    pub exchange_us: f64,
    /// Part of it during which an interior task of the same rank, step and stage ran [µs].
    pub hidden_us: f64,
}

impl Overlap {
    pub fn hidden_share(&self) -> f64 {
        if self.exchange_us > 0.0 { self.hidden_us / self.exchange_us } else { 0.0 }
    }
}

/// Overlap of each stage exchange with the interior tasks of the same rank, step and stage.
pub fn overlap(events: &[Event]) -> Overlap {
    let mut o = Overlap::default();
    for x in events.iter().filter(|e| e.category == "exchange" && e.name != "neighbours") {
        let (a, b) = (x.start_us, x.start_us + x.duration_us);
        let mut busy: Vec<(f64, f64)> = events
            .iter()
            .filter(|t| t.category == "interior" && t.rank == x.rank && t.step == x.step && t.name == x.name)
            .map(|t| (t.start_us.max(a), (t.start_us + t.duration_us).min(b)))
            .filter(|(s, e)| e > s)
            .collect();
        busy.sort_by(|p, q| p.0.total_cmp(&q.0));
        let mut covered = 0.0;
        let mut end = f64::NEG_INFINITY;
        for (s, e) in busy {
            if s > end {
                covered += e - s;
                end = e;
            } else if e > end {
                covered += e - end;
                end = e;
            }
        }
        o.exchange_us += x.duration_us;
        o.hidden_us += covered;
    }
    o
}

/// Per-rank totals: time in tasks (summed over threads) and in exchanges [µs].
pub fn totals(events: &[Event], ranks: usize) -> Vec<(f64, f64)> {
    let mut t = vec![(0.0, 0.0); ranks];
    for e in events {
        if let Some(slot) = t.get_mut(e.rank) {
            if e.category == "exchange" {
                slot.1 += e.duration_us;
            } else {
                slot.0 += e.duration_us;
            }
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(cat: &str, name: &str, start: f64, dur: f64) -> Event {
        Event {
            rank: 0,
            thread: 0,
            step: 1,
            name: name.into(),
            category: cat.into(),
            block: 0,
            particles: 1,
            start_us: start,
            duration_us: dur,
        }
    }

    #[test]
    fn overlap_counts_covered_wait_once() {
        let events = vec![
            ev("exchange", "density", 10.0, 10.0),
            ev("interior", "density", 5.0, 10.0),
            ev("interior", "density", 12.0, 4.0),
            ev("interior", "predict", 15.0, 5.0),
        ];
        let o = overlap(&events);
        assert_eq!(o.exchange_us, 10.0);
        assert_eq!(o.hidden_us, 6.0);
        let path = std::env::temp_dir().join(format!("eisph-trace-{}.json", std::process::id()));
        write_chrome_trace(&path, &events).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert!(v["traceEvents"].as_array().unwrap().len() >= 4);
        std::fs::remove_file(path).unwrap();
    }
}
