//! `strata plan` and `strata bench planner` on the Moving AI benchmarks.

use std::path::Path;

use crate::harness::*;

/// `strata plan --json` on one map and its scenarios: every row's computed length matches its
/// optimum; returns the number of rows.
fn plan_matches_every_optimum(map: &Path, scen: &Path) -> usize {
    let rows = strata_json_lines(&[
        "plan",
        "--map",
        map.to_str().unwrap(),
        "--scen",
        scen.to_str().unwrap(),
        "--json",
    ]);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r["index"], i);
        let (e, l) = (
            r["expected"].as_f64().unwrap(),
            r["length"].as_f64().unwrap(),
        );
        assert!((e - l).abs() <= 1e-4, "{}: {r}", map.display());
        assert!(r["micros"].is_number(), "each query reports its time: {r}");
    }
    rows.len()
}

/// All 2,690 problems of Moving AI's two published maps, against their published optima.
#[test]
#[ignore = "needs STRATA_REFERENCE_DATA"]
fn reference_plan_matches_every_published_optimum_of_arena2_and_random512() {
    // 2,690 searches: CPU-heavy, so under the same lock as the deployments.
    let _serial = serial();
    let dir = reference_data("movingai");
    for (name, problems) in [("arena2.map", 910), ("random512-10-0.map", 1780)] {
        let map = dir.join(name);
        let scen = dir.join(format!("{name}.scen"));
        assert_eq!(plan_matches_every_optimum(&map, &scen), problems, "{name}");
    }
}

#[test]
fn plan_matches_every_optimum_of_a_generated_map_and_prints_json_lines() {
    let _serial = serial();
    let map = generated_map("rooms512-32-0.map");
    let scen = generated_map("rooms512-32-0.map.scen");
    assert_eq!(plan_matches_every_optimum(&map, &scen), 100);
}

#[test]
fn plan_fails_when_a_length_differs() {
    let dir = TempDir::new(&unique("scen"));
    let map = generated_map("rooms512-32-0.map");
    let text = std::fs::read_to_string(generated_map("rooms512-32-0.map.scen")).unwrap();
    // Claim a shorter optimum for the last scenario.
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let last = lines.pop().unwrap();
    let mut f: Vec<&str> = last.split('\t').collect();
    f[8] = "1.00000000";
    lines.push(f.join("\t"));
    let bad = dir.0.join("bad.scen");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let out = strata(
        &[
            "plan",
            "--map",
            map.to_str().unwrap(),
            "--scen",
            bad.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("1 mismatches"));
    // A scenario for another map size is refused with its line.
    let other = dir.0.join("other.scen");
    std::fs::write(
        &other,
        "version 1\n0\tx.map\t10\t10\t0\t0\t1\t1\t1.41421356\n",
    )
    .unwrap();
    let out = strata(
        &[
            "plan",
            "--map",
            map.to_str().unwrap(),
            "--scen",
            other.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr)
        .contains("other.scen:2: scenario is for a 10 x 10 map"));
}

#[test]
fn bench_planner_compares_jps_with_and_without_landmarks_and_a_star_with_the_pathfinding_crate() {
    let _serial = serial();
    let (map, scen) = (
        generated_map("rooms512-32-0.map"),
        generated_map("rooms512-32-0.map.scen"),
    );
    let rows = strata_json_lines(&[
        "bench",
        "planner",
        "--map",
        map.to_str().unwrap(),
        "--scen",
        scen.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[0]["impl"], "jps");
    assert_eq!(rows[1]["impl"], "jps_landmarks");
    assert_eq!(rows[2]["impl"], "a_star");
    assert_eq!(rows[3]["impl"], "pathfinding");
    assert_eq!(rows[1]["landmarks"], 4);
    assert!(rows[1]["prepare_ms"].as_f64().unwrap() > 0.0);
    // 512 x 512 cells: 8 bytes per cell per landmark.
    let mib = rows[1]["table_mib"].as_f64().unwrap();
    assert!(
        (mib - (512.0 * 512.0 * 32.0) / 1048576.0).abs() < 0.01,
        "{mib}"
    );
    for r in &rows {
        assert_eq!(r["map"], "rooms512-32-0.map");
        assert_eq!(r["family"], "rooms");
        assert_eq!(r["queries"], 100);
        assert!(r["p50_us"].as_f64().unwrap() <= r["p99_us"].as_f64().unwrap());
    }
    let too_many = strata(
        &[
            "bench",
            "planner",
            "--map",
            map.to_str().unwrap(),
            "--landmarks",
            "65",
        ],
        None,
    );
    assert_eq!(too_many.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&too_many.stderr).contains("--landmarks 65 is too many"));
}

#[test]
fn bench_dwa_reaches_the_goal_of_the_reference_scenario() {
    let _serial = serial();
    let v = strata_json(&["bench", "dwa", "--rounds", "1", "--json"]);
    assert_eq!(v["reached"], true, "{v}");
    assert_eq!(v["same_commands_as_plain"], true, "{v}");
    assert!(v["steps"].as_u64().unwrap() > 0, "{v}");
    assert!(
        v["closest_approach_m"].as_f64().unwrap() > 0.0,
        "no contact: {v}"
    );
    let t = v["time_to_goal_s"].as_f64().unwrap();
    let len = v["path_length_m"].as_f64().unwrap();
    assert!(
        len >= (10f64).hypot(10.0) - 1.0 && len < 40.0 && t > 0.0,
        "{v}"
    );
}
