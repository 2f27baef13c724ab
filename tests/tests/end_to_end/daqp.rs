//! DAQP, an independent dual active-set solver, on the benchmark's QPs
//! (the SMPC's own and the double integrator's, exported by `bench qp`):
//! in the form the comparison uses it reaches infeat's objectives, and the
//! benchmark writes the per-family comparison and each problem's times.

use infeat_sim::experiments::bench::daqp;

#[test]
fn daqp_reaches_infeat_objectives_on_the_benchmark_qps() {
    if !infeat_tests::tool_present(daqp::missing()) {
        return;
    }
    let out = std::env::temp_dir().join(format!("infeat-daqp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    infeat_sim::experiments::bench::qp::run_with(&out, 2).expect("bench qp");
    let bench: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).expect("bench.json"))
            .expect("JSON");
    let families = bench["qp"]["daqp"].as_array().expect("a DAQP comparison");
    let names: Vec<&str> = families
        .iter()
        .map(|f| f["family"].as_str().expect("family"))
        .collect();
    assert_eq!(names, ["smpc", "double_integrator"]);
    for f in families {
        assert!(f["problems"].as_u64().expect("problems") >= 2, "{f}");
        assert_eq!(f["failures"], 0, "{f}");
        assert_eq!(f["warm_failures"], 0, "{f}");
        // Both solvers are exact active-set methods: the same optimum to
        // well within the 1e-6 relative objective the comparison uses.
        let gap = f["max_rel_objective_gap"].as_f64().expect("gap");
        assert!(gap <= 1e-7, "{}: gap {gap}", f["family"]);
        for key in ["ratio_vs_daqp", "warm_ratio_vs_daqp"] {
            let r = f[key].as_f64().expect("ratio");
            assert!(r.is_finite() && r > 0.0, "{key} {r}");
        }
    }
    // The SMPC's soft rows are rarely violated at its optima (on 1 of the
    // full benchmark's 300 problems, 1 of this run's 6), so DAQP's own soft
    // form is the same problem on most of them, and is the form they are
    // compared in there.
    let native = families[0]["native_soft_problems"].as_u64().expect("count");
    let problems = families[0]["problems"].as_u64().expect("problems");
    assert!(
        2 * native > problems,
        "native form on {native} of {problems}"
    );
    let first: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("qp/000.json")).expect("000.json"))
            .expect("JSON");
    for key in ["infeat_us", "infeat_warm_us"] {
        let t = first[key].as_f64().expect("a time");
        assert!(t > 0.0, "{key} {t}");
    }
    let _ = std::fs::remove_dir_all(&out);
}
