//! `strata calibrate umbmark --data` against the published OptiOdom answers.

use std::path::PathBuf;

use crate::harness::*;

fn optiodom() -> PathBuf {
    reference_data("odometry/optiodom")
}

/// (dataset folder, b_cal_m, Dr_cal_m, Dl_cal_m) from umbmark_answers.csv.
fn answers() -> Vec<(String, f64, f64, f64)> {
    let text = std::fs::read_to_string(optiodom().join("umbmark_answers.csv")).expect("answers");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let id = f[col("dataset")].rsplit('/').next().unwrap().to_string();
            let num = |name: &str| f[col(name)].parse::<f64>().unwrap();
            (id, num("b_cal_m"), num("Dr_cal_m"), num("Dl_cal_m"))
        })
        .collect()
}

#[test]
#[ignore = "needs STRATA_REFERENCE_DATA"]
fn reference_recorded_runs_reproduce_the_published_calibration() {
    let answers = answers();
    assert_eq!(answers.len(), 2);
    for (id, b, dr, dl) in answers {
        let folder = optiodom().join(&id);
        let v = strata_json(&[
            "calibrate",
            "umbmark",
            "--data",
            folder.to_str().unwrap(),
            "--json",
        ]);
        for (key, want) in [("b_m", b), ("d_right_m", dr), ("d_left_m", dl)] {
            let got = v[key].as_f64().unwrap();
            assert!(
                (got - want).abs() <= 1e-5,
                "{id} {key}: {got} vs published {want}"
            );
        }
        for key in ["alpha_rad", "beta_rad", "e_b", "e_d"] {
            assert!(v[key].as_f64().is_some(), "{key} in {v}");
        }
        assert_eq!(v["convention"]["integration"], "midpoint");
        assert_eq!(v["convention"]["ed_wheelbase"], "corrected");
    }
}

#[test]
fn malformed_recordings_get_clear_errors() {
    let dir = TempDir::new(&unique("odo"));
    let set = dir.0.join("x1");
    std::fs::create_dir_all(&set).unwrap();
    // Missing metadata.
    let out = strata(
        &["calibrate", "umbmark", "--data", set.to_str().unwrap()],
        None,
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("x1_metadata.csv: cannot read"));
    // Odd number of runs.
    std::fs::write(
        set.join("x1_metadata.csv"),
        "type,diff\nngear,43.7\nencRes,64\nLi,0.2\nDi,0.084,0.084\nN,3\nL,0.75\n",
    )
    .unwrap();
    let out = strata(
        &["calibrate", "umbmark", "--data", set.to_str().unwrap()],
        None,
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("x1_metadata.csv:6: `N` must be an even"));
    // A run with a bad number, CRLF line endings accepted.
    std::fs::write(
        set.join("x1_metadata.csv"),
        "type,diff\r\nngear,43.7\r\nencRes,64\r\nLi,0.2\r\nDi,0.084,0.084\r\nN,2\r\nL,0.75\r\n",
    )
    .unwrap();
    std::fs::write(
        set.join("x1_run-01.csv"),
        "0,0,0,0,0,0\r\n0.05,0.1,0,0,12,abc\r\n",
    )
    .unwrap();
    let out = strata(
        &["calibrate", "umbmark", "--data", set.to_str().unwrap()],
        None,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("x1_run-01.csv:2: ticks_left: `abc` is not a number"),
        "{err}"
    );
}

#[test]
fn umbmark_in_simulation_reaches_the_target_improvement() {
    let _serial = serial();
    let dir = TempDir::new(&unique("umbsim"));
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy/umbmark.toml");
    let output = dir.0.join("calibration.toml");
    let plot = dir.0.join("umbmark.png");
    let v = strata_json(&[
        "calibrate",
        "umbmark",
        "--sim",
        manifest,
        "--side-m",
        "1",
        "--runs",
        "2",
        // 4x, not 8x: at 8x a loaded 2-core machine once turned a clockwise square 1.2 m
        // off (a CI run on 2026-12-22, with nothing else wrong), which no calibration fixes.
        "--time-scale",
        "4",
        "--output",
        output.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
        "--json",
    ]);
    let (cw, ccw) = (
        v["improvement_cw_pct"].as_f64().unwrap(),
        v["improvement_ccw_pct"].as_f64().unwrap(),
    );
    assert!(
        cw >= 90.0 && ccw >= 90.0,
        "improvement CW {cw:.1} %, CCW {ccw:.1} %: {v}"
    );
    // The truth is a 1 % longer wheelbase and a 0.5 % larger right wheel.
    let b = v["calibration"]["b_m"].as_f64().unwrap();
    assert!((b - 0.35 * 1.01).abs() < 0.002, "wheelbase {b}");
    let ratio = v["calibration"]["d_right_m"].as_f64().unwrap()
        / v["calibration"]["d_left_m"].as_f64().unwrap();
    assert!((ratio - 1.005).abs() < 0.001, "diameter ratio {ratio}");
    // The calibration file is one motion control loads.
    let text = std::fs::read_to_string(&output).unwrap();
    let cal: toml::Table = toml::from_str(&text).unwrap();
    assert!(cal.contains_key("wheelbase_m") && cal.contains_key("left_diameter_m"));
    let png = std::fs::read(&plot).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}
