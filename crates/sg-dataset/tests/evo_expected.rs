//! The six evo reference cases of ../shared/data/trajectories/expected_evo.json: read both
//! files with this crate's TUM reader, evaluate with `sg_geometry::trajectory::evaluate`
//! (SE(3) Umeyama, max difference 0.01 s, RPE delta 1 frame) and compare every statistic with
//! what evo computed, to 1e-6, and the pair count exactly.

use sg_dataset::read_tum_trajectory;
use sg_geometry::trajectory::{evaluate, ErrorStatistics, EvaluationOptions};

const TOLERANCE: f64 = 1e-6;

fn check(
    case: &str,
    what: &str,
    ours: &ErrorStatistics,
    expected: &serde_json::Value,
    worst: &mut f64,
) -> usize {
    let mut failures = 0;
    for (name, value) in ours.named() {
        let reference = expected[name]
            .as_f64()
            .unwrap_or_else(|| panic!("{case}: {what}.{name} missing"));
        let ok = (value - reference).abs() <= TOLERANCE;
        *worst = worst.max((value - reference).abs());
        println!(
            "{case:45} {what:24} {name:6} ours {value:.9} evo {reference:.9} {}",
            if ok { "ok" } else { "MISMATCH" }
        );
        failures += usize::from(!ok);
    }
    failures
}

#[test]
fn all_six_evo_cases_are_reproduced() {
    let root = sg_testdata::require("data/trajectories");
    let text = std::fs::read_to_string(root.join("expected_evo.json")).unwrap();
    let expected: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(
        expected["meta"]["association_max_diff_s"].as_f64(),
        Some(0.01)
    );
    let cases = expected["cases"].as_object().unwrap();
    assert_eq!(cases.len(), 6);
    let mut failures = 0;
    let mut worst = 0.0f64;
    for (estimate_name, case) in cases {
        let groundtruth_name = case["groundtruth"].as_str().unwrap();
        let reference = read_tum_trajectory(root.join(groundtruth_name)).unwrap();
        let estimate = read_tum_trajectory(root.join(estimate_name)).unwrap();
        let result = evaluate(&reference, &estimate, &EvaluationOptions::default()).unwrap();
        assert_eq!(
            result.pairs.len() as u64,
            case["pairs"].as_u64().unwrap(),
            "{estimate_name}: pairs"
        );
        assert_eq!(
            result.rpe_pairs.len(),
            result.pairs.len() - 1,
            "{estimate_name}: RPE pairs at delta 1"
        );
        failures += check(
            estimate_name,
            "ape_translation",
            &result.ape_translation,
            &case["ape_translation"],
            &mut worst,
        );
        failures += check(
            estimate_name,
            "rpe_translation",
            &result.rpe_translation,
            &case["rpe_translation_1frame"],
            &mut worst,
        );
        failures += check(
            estimate_name,
            "rpe_rotation_deg",
            &result.rpe_rotation_deg,
            &case["rpe_rotation_deg_1frame"],
            &mut worst,
        );
    }
    println!("largest difference from evo: {worst:.3e}");
    assert_eq!(
        failures, 0,
        "{failures} statistics differ from evo by more than {TOLERANCE}"
    );
}
