//! Validation of cost maps against held-out clips, on the bundled CMU
//! walks and runs: the `validate` command's table and JSON, its pictures,
//! and properties that hold for any clips (a map that saw the held-out
//! clip's twin replays it; skipped clips say why; bad parameters name
//! their field).

use std::path::Path;
use std::process::Command;

use crate::support::{sample_clip, sample_clips};
use motioncost::Control;
use motioncost::costmap::GridSpec;
use motioncost::mocap::Clip;
use motioncost::validation::{ValidationError, ValidationParams, cross_validate};
use serde_json::Value;

/// A grid small enough for debug builds that still holds the walks: 12 m
/// in 0.5 m cells.
const FAST: [&str; 4] = ["--size-m", "12", "--cell-m", "0.5"];

fn fast_params(behavior: &str) -> ValidationParams {
    ValidationParams::new(behavior, GridSpec::square(12.0, 24))
}

fn validate(args: &[&str]) -> std::process::Output {
    let output = Command::new(env!("CARGO_BIN_EXE_motioncost"))
        .arg("validate")
        .args(args)
        .output()
        .expect("motioncost runs");
    assert!(
        output.status.success(),
        "validate {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

fn paths(clips: &[std::path::PathBuf]) -> Vec<&str> {
    clips.iter().map(|p| p.to_str().expect("UTF-8 path")).collect()
}

fn fraction(value: &Value, key: &str) -> f64 {
    let v = value[key].as_f64().unwrap_or_else(|| panic!("{key} in {value}"));
    assert!((0.0..=1.0).contains(&v), "{key} = {v} is not a fraction");
    v
}

#[test]
fn the_bundled_walks_validate_leave_one_out_with_a_table() {
    let walks = sample_clips("cmu-16", Some("walk"));
    assert_eq!(walks.len(), 9, "samples/README.md lists nine walks");
    let mut args = paths(&walks);
    args.extend(["--behavior", "walk"]);
    args.extend(FAST);
    let output = validate(&args);
    let table = String::from_utf8(output.stdout).expect("UTF-8 table");
    println!("{table}");
    let rows: Vec<Vec<&str>> = table
        .lines()
        .skip(2)
        .filter(|l| !l.starts_with("skipped"))
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(rows.len(), 10, "nine walks and the overall row:\n{table}");
    assert_eq!(rows[9][0], "overall");
    for row in &rows {
        let cells: usize = row[1].parse().expect("cells");
        assert!(cells > 0, "{row:?}");
        for column in [2, 4] {
            let v: f64 = row[column].parse().expect("a fraction");
            assert!((0.0..=1.0).contains(&v), "{row:?}");
        }
    }
    let overall = &rows[9];
    let (violations, grassfire_violations): (f64, f64) =
        (overall[2].parse().unwrap(), overall[4].parse().unwrap());
    assert!(
        violations < grassfire_violations,
        "the capability map should bound the walks better than grassfire:\n{table}"
    );
}

#[test]
fn json_k_fold_and_pictures() {
    let walks = sample_clips("cmu-16", Some("walk"));
    let four = &walks[..4];
    let dir = tempfile::tempdir().expect("temporary directory");
    let png_dir = dir.path().join("pictures");
    let mut args = paths(four);
    args.extend(["--behavior", "walk", "--folds", "2", "--json"]);
    args.extend(FAST);
    args.extend(["--png-dir", png_dir.to_str().unwrap()]);
    let output = validate(&args);
    let json: Value = serde_json::from_slice(&output.stdout).expect("JSON");
    assert_eq!(json["folds"], 2);
    let clips = json["clips"].as_array().expect("clips");
    assert_eq!(clips.len(), 4, "{json}");
    assert_eq!(json["skipped"].as_array().map(Vec::len), Some(0));
    let mut pooled = 0;
    for (i, clip) in clips.iter().enumerate() {
        let name = four[i].file_name().unwrap().to_str().unwrap();
        assert_eq!(clip["clip"], name, "clips in the order given");
        assert_eq!(clip["fold"], i % 2, "round-robin folds");
        let cells = clip["cells"].as_u64().expect("cells");
        assert!(cells > 0);
        pooled += cells;
        for key in ["violations", "grassfire_violations"] {
            fraction(clip, key);
        }
        for key in ["tightness", "grassfire_tightness"] {
            assert!(clip[key].as_f64().is_some_and(|t| t > 0.0), "{key} in {clip}");
        }
        let png = Path::new(clip["png"].as_str().expect("png path"));
        assert_eq!(png, png_dir.join(format!("{}.png", name.trim_end_matches(".amc"))));
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(png).unwrap()));
        let reader = decoder.read_info().expect("a PNG");
        let info = reader.info();
        assert!(
            info.width > info.height,
            "two panels side by side: {}×{}",
            info.width,
            info.height
        );
    }
    let overall = &json["overall"];
    assert_eq!(overall["cells"].as_u64(), Some(pooled), "overall pools every compared cell");
    fraction(overall, "violations");
    fraction(overall, "grassfire_violations");
}

#[test]
fn a_map_that_saw_the_clips_twin_replays_it() {
    let held = sample_clip("cmu-16/16_15.amc");
    let mut twin = held.clone();
    twin.name = "16_15_twin.amc".into();
    let other = sample_clip("cmu-16/16_16.amc");
    let clips: Vec<(Clip, Vec<String>)> =
        vec![(held, Vec::new()), (twin, Vec::new()), (other, Vec::new())];
    let report =
        cross_validate(&clips, &fast_params("walk"), &Control::new(), |_| {}).expect("validates");
    for clip in &report.clips[..2] {
        let figures = clip.map.figures();
        println!("{}: {} cells, {figures:?}", clip.clip, clip.cells);
        assert!(clip.cells > 0);
        assert!(
            figures.violations <= 0.1,
            "{}: its twin is in the graph, so the map can replay it: {figures:?}",
            clip.clip
        );
    }
}

#[test]
fn clips_that_cannot_be_validated_are_skipped_with_their_reason() {
    let clips: Vec<(Clip, Vec<String>)> = vec![
        (sample_clip("cmu-16/16_15.amc"), Vec::new()),
        (sample_clip("cmu-16/16_35.amc"), Vec::new()),
        (sample_clip("cmu-16/16_16.amc"), Vec::new()),
    ];
    let mut heard = Vec::new();
    let report = cross_validate(&clips, &fast_params("run"), &Control::new(), |event| {
        heard.push(format!("{event:?}").chars().take(40).collect::<String>());
    })
    .expect("a run of skips is no error");
    assert!(report.clips.is_empty(), "{report:?}");
    assert_eq!(report.map.cells, 0);
    assert_eq!(report.map.figures().violations, 0.0);
    let reasons: Vec<(&str, &str)> =
        report.skipped.iter().map(|s| (s.clip.as_str(), s.reason.as_str())).collect();
    assert_eq!(reasons.len(), 3, "{reasons:?}");
    assert!(reasons[0].1.contains("no frame is labelled \"run\""), "{reasons:?}");
    assert!(reasons[1].1.contains("keeps no \"run\""), "the only run: {reasons:?}");
    assert!(heard.len() >= 6, "three folds and three skips: {heard:?}");
}

#[test]
fn bad_parameters_name_their_field_and_a_cancelled_run_stops() {
    let clips: Vec<(Clip, Vec<String>)> = vec![
        (sample_clip("cmu-16/16_15.amc"), Vec::new()),
        (sample_clip("cmu-16/16_16.amc"), Vec::new()),
    ];
    let field = |params: &ValidationParams, clips: &[(Clip, Vec<String>)]| match cross_validate(
        clips,
        params,
        &Control::new(),
        |_| {},
    ) {
        Err(ValidationError::InvalidParameter { field, .. }) => field.to_string(),
        Err(e) => motioncost::Error::from(e).field().unwrap_or("?").to_string(),
        Ok(_) => "accepted".into(),
    };
    let mut params = fast_params("walk");
    for folds in [1, 3] {
        params.folds = Some(folds);
        assert_eq!(field(&params, &clips), "folds", "{folds} folds of 2 clips");
    }
    assert_eq!(field(&fast_params("walk"), &clips[..1]), "clips");
    assert_eq!(field(&fast_params("sneak"), &clips), "behavior");
    assert_eq!(field(&fast_params("no way"), &clips), "behavior");
    let mut wide = fast_params("walk");
    wide.grid.cells_x = 0;
    assert_eq!(field(&wide, &clips), "grid.cells_x");

    let control = Control::new();
    control.cancel();
    let stopped = cross_validate(&clips, &fast_params("walk"), &control, |_| {});
    assert!(
        matches!(stopped, Err(ValidationError::Interrupted(motioncost::Interrupted::Cancelled))),
        "{stopped:?}"
    );
    let kind = motioncost::Error::from(stopped.unwrap_err()).kind();
    assert_eq!(kind, motioncost::ErrorKind::Cancelled);
}
