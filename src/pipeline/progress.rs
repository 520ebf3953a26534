//! Progress as the runner shows it: timestamped lines for a log file (a start line, then
//! the fraction done and an estimate of the time left every 30 s), and times as ISO 8601.
//! No stage's code: how a run reports itself never changes what it computes.

/// Progress for a log file: a start line, then a line every 30 s with the fraction done and
/// an estimate of the time left (from this run's own pace).
pub struct Lines {
    /// The run's count of start lines printed (shared by its workers) and its stage count.
    position: (Started, usize),
    /// What the start line adds: the stage's estimated work and time, when known.
    hint: String,
    started: std::time::Instant,
    last: Option<std::time::Instant>,
    first: Option<(std::time::Instant, f64)>,
}

/// The start lines a run has printed: each takes its number as it prints, under the lock,
/// so "stage k of N" counts up in the log even when two workers start within a millisecond.
pub type Started = std::sync::Arc<std::sync::Mutex<usize>>;

impl Lines {
    pub fn new(started: Started, of: usize, hint: String) -> Lines {
        Lines {
            position: (started, of),
            hint,
            started: std::time::Instant::now(),
            last: None,
            first: None,
        }
    }

    pub fn start(&self, stage: &str, kind: &str, resumed: bool) {
        self.start_line(stage, kind, resumed);
    }

    /// Prints the start line and returns it: numbered k = the start lines before it + 1 (N
    /// the run's stages, stored ones included), printed while the count is held.
    fn start_line(&self, stage: &str, kind: &str, resumed: bool) -> String {
        let (started, n) = &self.position;
        let mut k = started.lock().unwrap_or_else(|p| p.into_inner());
        *k += 1;
        let from = if resumed {
            ", resuming its checkpoint"
        } else {
            ""
        };
        let line = format!(
            "{} start   {stage:<28} {kind:<14} stage {k} of {n}{from}{}",
            now_iso(),
            self.hint
        );
        // The line goes out before the count is released.
        eprintln!("{line}");
        line
    }

    pub fn progress(&mut self, stage: &str, done: u64, total: u64) {
        let now = std::time::Instant::now();
        let f = if total > 0 {
            done as f64 / total as f64
        } else {
            0.0
        };
        // The pace counts from the first report (a resumed stage starts part way).
        let (t0, f0) = *self.first.get_or_insert((now, f));
        let every = progress_every();
        let due = self
            .last
            .map_or(now.duration_since(self.started) >= every, |t| {
                now.duration_since(t) >= every
            });
        if !due {
            return;
        }
        self.last = Some(now);
        let pace = (f - f0) / now.duration_since(t0).as_secs_f64().max(1e-9);
        let eta = if pace > 0.0 {
            format!("eta {}", human_seconds((1.0 - f) / pace))
        } else {
            "eta unknown".into()
        };
        eprintln!(
            "{} running {stage:<28} {:>5.1} % after {}, {eta}",
            now_iso(),
            100.0 * f,
            human_seconds(now.duration_since(self.started).as_secs_f64())
        );
    }
}

/// A start line's hint: the cost model's particle-steps for the stage and, once stages of
/// this run have finished, its time at their pace (seconds per estimated particle-step).
pub fn start_hint(estimate: f64, seconds_per_step: Option<f64>) -> String {
    if estimate <= 0.0 {
        return String::new();
    }
    match seconds_per_step {
        Some(r) if r > 0.0 => format!(
            ", {estimate:.2e} particle-steps (estimated), eta {} at this run's pace",
            human_seconds(estimate * r)
        ),
        _ => format!(", {estimate:.2e} particle-steps (estimated)"),
    }
}

/// The run's overall line after a stage ran: stages settled, the cost model's particle-steps
/// of the stages run so far against all it will run, and the time left at the pace so far.
pub fn overall(settled: usize, of: usize, done: f64, total: f64, elapsed: f64) -> String {
    // A run of analysis stages only: the work left is a rounding residue (−2·10⁻⁷ seen).
    if total < 0.5 {
        return format!(
            "{} overall {settled} of {of} stages (no particle-steps to run)",
            now_iso()
        );
    }
    let eta = if done > 0.0 && total >= done {
        human_seconds((total - done) * elapsed / done)
    } else {
        "unknown".into()
    };
    format!(
        "{} overall {settled} of {of} stages, {done:.2e} of {total:.2e} particle-steps \
         (estimated), eta {eta}",
        now_iso()
    )
}

/// Seconds between two progress lines: `MEMJAM_PROGRESS_SECS`, default 30.
fn progress_every() -> std::time::Duration {
    let secs = std::env::var("MEMJAM_PROGRESS_SECS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0)
        .unwrap_or(30.0);
    std::time::Duration::from_secs_f64(secs)
}

fn human_seconds(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..=99 => format!("{s} s"),
        100..=5999 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, (s % 3600) / 60),
    }
}

/// Now as ISO 8601 in UTC, to the second (`2026-12-15T03:04:05Z`).
pub fn now_iso() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_secs_f64();
    iso8601(t, false)
}

/// Seconds since the Unix epoch as ISO 8601 in UTC, with milliseconds if asked.
pub fn iso8601(t: f64, millis: bool) -> String {
    if !t.is_finite() {
        return "-".into();
    }
    let whole = t.floor();
    let ms = ((t - whole) * 1000.0).floor() as u64;
    let secs = whole as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    let (h, mi, s) = (rem / 3600, (rem % 3600) / 60, rem % 60);
    if millis {
        format!("{y:04}-{m:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{ms:03}Z")
    } else {
        format!("{y:04}-{m:02}-{d:02}T{h:02}:{mi:02}:{s:02}Z")
    }
}

#[cfg(test)]
mod tests {
    use super::iso8601;

    #[test]
    fn the_overall_eta_is_the_work_left_at_the_pace_so_far() {
        assert_eq!(super::start_hint(0.0, Some(1.0)), "");
        assert_eq!(
            super::start_hint(2e9, None),
            ", 2.00e9 particle-steps (estimated)"
        );
        assert!(super::start_hint(2e9, Some(3e-8)).ends_with(&format!(
            "eta {} at this run's pace",
            super::human_seconds(60.0)
        )));
        let l = super::overall(3, 10, 2e9, 8e9, 100.0);
        assert!(
            l.contains("overall 3 of 10 stages, 2.00e9 of 8.00e9"),
            "{l}"
        );
        assert!(l.ends_with("eta 5m00s"), "{l}");
        assert!(super::overall(1, 2, 0.0, 1e9, 5.0).ends_with("eta unknown"));
        assert!(super::overall(1, 2, 0.0, -2.38e-7, 5.0).ends_with("(no particle-steps to run)"));
    }

    #[test]
    fn concurrent_start_lines_take_one_number_each_from_one_count() {
        let started = super::Started::default();
        let lines: Vec<String> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..4)
                .map(|i| {
                    let l = super::Lines::new(started.clone(), 4, String::new());
                    s.spawn(move || l.start_line(&format!("stage{i}"), "kind", false))
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let mut ks: Vec<usize> = lines
            .iter()
            .map(|l| {
                let at = l.find("stage ").unwrap() + 6;
                l[at..].split(' ').next().unwrap().parse().unwrap()
            })
            .collect();
        ks.sort();
        assert_eq!(ks, [1, 2, 3, 4], "{lines:?}");
        assert_eq!(*started.lock().unwrap(), 4);
    }

    #[test]
    fn iso_times_match_known_dates() {
        assert_eq!(iso8601(0.0, false), "1970-01-01T00:00:00Z");
        assert_eq!(iso8601(951_782_400.25, true), "2000-02-29T00:00:00.250Z");
        assert_eq!(iso8601(1_797_303_845.0, false), "2026-12-15T03:04:05Z");
        assert_eq!(iso8601(f64::NAN, false), "-");
    }
}
