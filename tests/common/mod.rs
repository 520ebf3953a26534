//! Helpers shared by the tests that drive the `memjam` binary.
#![allow(dead_code)]

use std::path::Path;

use memjam::pipeline::events::{read_all, Event};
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
