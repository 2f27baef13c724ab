//! The `csv_import` target: the CSV log import on arbitrary bytes.

/// The CSV log import on arbitrary bytes.
///
/// Checks: `Log::read_csv_from` errors cleanly, or gives rows that are all
/// finite with strictly increasing time, which `write_csv_to` writes and
/// `read_csv_from` reads back equal.
pub fn csv_import(data: &[u8]) {
    use infeat_sim::world::dataset::Log;
    let Ok(log) = Log::read_csv_from(data) else {
        return;
    };
    let mut previous = None;
    for r in log.rows() {
        assert!(r.values().iter().all(|v| v.is_finite()), "finite row {r:?}");
        if let Some(p) = previous {
            assert!(r.t > p, "time increases: {} after {p}", r.t);
        }
        previous = Some(r.t);
    }
    let mut out = Vec::new();
    log.write_csv_to(&mut out).expect("a log writes");
    let back = Log::read_csv_from(out.as_slice()).expect("a written log reads");
    assert_eq!(back, log, "a log survives the round trip");
}
