//! The `toml_config` target: the plant and scenario TOML parsers on
//! arbitrary text.

/// The plant and scenario TOML parsers on arbitrary text.
///
/// Checks: `PlantConfig::from_toml_str` errors cleanly, or gives a
/// configuration that validates and survives `to_toml` and back unchanged;
/// `Scenario::from_toml_str` errors cleanly, or gives a scenario whose
/// variant, speed profile and seeds are valid, whose course (unless from a
/// CSV file) has finite waypoints, whose terrain changes are at finite
/// distances, and which survives a round trip through TOML.
pub fn toml_config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        // Not UTF-8: what the loaders refuse before parsing. The lossy
        // text is still a TOML input.
        let text = String::from_utf8_lossy(data);
        check_toml(&text);
        return;
    };
    check_toml(text);
}

fn check_toml(text: &str) {
    use infeat_sim::running::scenario::Scenario;
    use infeat_sim::world::plant::PlantConfig;
    if let Ok(c) = PlantConfig::from_toml_str(text) {
        assert!(c.validate().is_ok(), "a parsed plant validates");
        let again = c.to_toml().expect("a parsed plant serialises");
        let back = PlantConfig::from_toml_str(&again).expect("a parsed plant parses again");
        assert!(
            back == c,
            "a plant survives the round trip:\n{again}\n{back:?}\n{c:?}"
        );
    }
    let base = std::path::Path::new("/nonexistent-fuzz-base");
    if let Ok(s) = Scenario::from_toml_str(text, base) {
        assert!(s.variant().is_ok(), "a parsed scenario has a variant");
        assert!(s.controller.speed_profile().is_ok());
        assert!(!s.seeds.is_empty());
        assert!(
            s.terrain_changes.iter().all(|c| c.at_m.is_finite()),
            "terrain changes at finite distances: {:?}",
            s.terrain_changes
        );
        if s.course.csv.is_none() {
            if let Ok(points) = s.course_points() {
                assert!(
                    points.iter().flatten().all(|x| x.is_finite()),
                    "a course of finite waypoints"
                );
            }
        }
        let again = toml::to_string(&s).expect("a parsed scenario serialises");
        let back = Scenario::from_toml_str(&again, base).expect("a parsed scenario parses again");
        assert_eq!(
            toml::to_string(&back).expect("serialises"),
            again,
            "a scenario survives the round trip"
        );
    }
}
