//! Helpers shared by the tests that drive the `memjam` binary.
#![allow(dead_code)]

use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

use memjam::pipeline::events::{read_all, Event, EventKind};
use memjam::pipeline::store::Store;

/// A stored object: key, kind, and its files with their bytes.
pub type Object = (String, String, Vec<(String, Vec<u8>)>);

/// Every stored object, in key order.
pub fn objects(store: &Path) -> Vec<Object> {
    let st = Store::open(store).unwrap();
    st.keys()
        .unwrap()
        .into_iter()
        .map(|k| {
            let m = st.manifest(&k).unwrap();
            let files = m
                .files
                .iter()
                .map(|f| (f.name.clone(), st.read_file(&k, &f.name).unwrap()))
                .collect();
            (k, m.kind, files)
        })
        .collect()
}

/// Every event of the store (warnings about torn records ignored).
pub fn events(store: &Path) -> Vec<Event> {
    read_all(&Store::open(store).unwrap(), &mut |_| {})
}

/// Waits until the store's log holds `count` checkpoint events of stages matching `stage`,
/// then kills the child (SIGKILL: no chance to clean up). Panics after `limit`.
pub fn kill_after_checkpoints(
    child: &mut Child,
    store: &Path,
    stage: impl Fn(&str) -> bool,
    count: usize,
    limit: Duration,
) {
    let t0 = Instant::now();
    loop {
        let n = events(store)
            .iter()
            .filter(|e| e.event == EventKind::Checkpoint && stage(&e.stage))
            .count();
        if n >= count {
            break;
        }
        assert!(
            t0.elapsed() < limit,
            "no {count} checkpoints within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
}
