//! The command line as outside checks call it: subcommands, JSON keys,
//! geometry of the answers, and clear errors for bad parameters.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use crate::support::sample;
use serde_json::Value;

fn motioncost(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_motioncost")).args(args).output().expect("motioncost runs")
}

/// Runs a command that must succeed and print JSON.
fn json(args: &[&str]) -> Value {
    let out = motioncost(args);
    assert!(out.status.success(), "{args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: not JSON ({e})"))
}

/// Runs a command that must fail; returns its error text.
fn fails(args: &[&str]) -> String {
    let out = motioncost(args);
    assert!(!out.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("motioncost-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A soldier graph of walks and runs, built once through the CLI.
fn soldier() -> &'static PathBuf {
    static GRAPH: OnceLock<PathBuf> = OnceLock::new();
    GRAPH.get_or_init(|| {
        let out = scratch().join("soldier.mcgraph");
        let mut args = ["graph", "build", "--class", "soldier", "--out", s(&out), "--json"]
            .iter()
            .map(|a| a.to_string())
            .collect::<Vec<_>>();
        for t in ["15", "16", "17", "18", "29"] {
            args.push(format!("{}=walk", s(&sample(&format!("cmu-16/16_{t}.amc")))));
        }
        for t in ["35", "36", "41", "43", "51", "53", "55"] {
            args.push(format!("{}=run", s(&sample(&format!("cmu-16/16_{t}.amc")))));
        }
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let built = json(&refs);
        for key in
            ["frames", "nodes", "edges", "transitions", "scc_fraction", "behaviors", "seconds"]
        {
            assert!(built.get(key).is_some(), "graph build prints {key}");
        }
        assert!(built["behaviors"]["walk"]["edges"].as_u64().unwrap() > 0);
        let coverage = &built["coverage"];
        let run = &coverage["behaviors"]["run"];
        assert!(run["kept"].as_u64().unwrap() <= run["frames"].as_u64().unwrap());
        let clips = coverage["clips"].as_array().unwrap();
        assert_eq!(clips.len(), 12);
        assert!(clips.iter().any(|c| c["clip"] == "16_35.amc" && c["frames"].as_u64() > Some(0)));
        assert!(coverage["dropped_clips"].is_array());
        out
    })
}

#[test]
fn inspect_prints_the_documented_keys_in_meters() {
    let v = json(&["inspect", s(&sample("cmu-16/16_17.amc")), "--json"]);
    for key in [
        "frames",
        "fps",
        "duration_s",
        "joints",
        "height_m",
        "root_path_m",
        "mean_speed_mps",
        "heading_change_deg",
    ] {
        assert!(v.get(key).is_some(), "inspect prints {key}");
    }
    assert_eq!(v["frames"], 518);
    assert_eq!(v["fps"], 120.0);
    let turn = v["heading_change_deg"].as_f64().unwrap();
    assert!((80.0..=110.0).contains(&turn), "16_17 turns left: {turn}");
    let csv = scratch().join("positions.csv");
    json(&["inspect", s(&sample("cmu-16/16_35.amc")), "--positions", s(&csv), "--json"]);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().next(), Some("frame,joint,x,y,z"));
    assert_eq!(text.lines().count(), 1 + 162 * 31);
    // The root starts about 0.95 m above the floor in meters.
    let root: Vec<f64> =
        text.lines().nth(1).unwrap().split(',').skip(2).map(|v| v.parse().unwrap()).collect();
    assert!((0.7..1.2).contains(&root[1]), "root height {root:?}");
}

#[test]
fn graph_show_and_costmap_answer_in_the_local_frame() {
    let graph = soldier();
    let shown = json(&["graph", "show", s(graph), "--json"]);
    assert_eq!(shown["class"], "soldier");
    let map = json(&["costmap", s(graph), "--behavior", "run", "--json"]);
    assert_eq!(map["cells_x"], 10);
    assert_eq!(map["cells_y"], 10);
    assert_eq!(map["origin"], serde_json::json!([5, 5]));
    assert!((map["cell_size_m"].as_f64().unwrap() - 1.524).abs() < 1e-9);
    let rows = map["seconds"].as_array().unwrap();
    assert_eq!(rows.len(), 10);
    assert_eq!(rows[5][5], 0.0);
    // Three cells (4.6 m) ahead costs less than three cells behind.
    let ahead = rows[5][8].as_f64().unwrap();
    let behind = rows[5][2].as_f64();
    assert!(behind.is_none_or(|b| b > ahead), "ahead {ahead} behind {behind:?}");
    let fire =
        json(&["costmap", s(graph), "--behavior", "run", "--algorithm", "grassfire", "--json"]);
    let f = fire["seconds"].as_array().unwrap();
    assert_eq!(f[5][7], f[5][3], "grassfire is symmetric");
    let png = scratch().join("run.png");
    json(&[
        "costmap",
        s(graph),
        "--behavior",
        "walk",
        "--algorithm",
        "monte-carlo",
        "--iterations",
        "20000",
        "--seed",
        "3",
        "--png",
        s(&png),
        "--json",
    ]);
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
}

#[test]
fn graph_report_prints_each_behaviors_capability_and_draws_its_sheet() {
    let graph = soldier();
    let png = scratch().join("report.png");
    let report =
        json(&["graph", "report", s(graph), "--behavior", "run", "--png", s(&png), "--json"]);
    assert_eq!(report["class"], "soldier");
    assert_eq!(report["clips"].as_array().unwrap().len(), 12);
    let behaviors = report["behaviors"].as_array().unwrap();
    assert_eq!(behaviors.len(), 1, "only the behavior asked for");
    let run = &behaviors[0];
    let speed = &run["speed_mps"];
    assert!(speed["min"].as_f64() <= speed["median"].as_f64());
    assert!(speed["median"].as_f64() <= speed["max"].as_f64());
    let areas: Vec<f64> =
        run["reach"].as_array().unwrap().iter().map(|r| r["area_m2"].as_f64().unwrap()).collect();
    assert!(areas.len() == 3 && areas[0] <= areas[1] && areas[1] <= areas[2], "{areas:?}");
    assert!(run["asymmetry"].as_f64().unwrap() > 1.0, "{run}");
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // The table names every behavior; an unknown one is an error naming them.
    let out = motioncost(&["graph", "report", s(graph)]);
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && table.contains("run") && table.contains("walk"), "{table}");
    let err = fails(&["graph", "report", s(graph), "--behavior", "fly"]);
    assert!(err.contains("fly") && err.contains("walk"), "{err}");
}

#[test]
fn an_obstacle_makes_the_cells_behind_it_cost_more() {
    let graph = soldier();
    let read = |args: &[&str]| json(args)["seconds"][5][8].as_f64();
    let open = read(&["costmap", s(graph), "--behavior", "run", "--json"]);
    let walled =
        read(&["costmap", s(graph), "--behavior", "run", "--obstacle", "2.5,-3,3.2,3", "--json"]);
    assert!(walled.is_none_or(|w| w > open.unwrap()), "open {open:?} walled {walled:?}");
}

#[test]
fn a_runner_at_speed_turns_back_slower_and_an_impossible_speed_is_refused() {
    let graph = soldier();
    let open = json(&["costmap", s(graph), "--behavior", "run", "--json"]);
    let fast = json(&["costmap", s(graph), "--behavior", "run", "--speed", "4", "--json"]);
    let starts = |m: &Value| m["stats"]["start_states"].as_u64().unwrap();
    assert!(starts(&fast) < starts(&open), "fewer frames move at 4 m/s");
    // Row 5 is the agent's; column 1 lies 6 m behind, column 9 6 m ahead;
    // unreachable (null) is slower than any time.
    let at = |m: &Value, col: usize| m["seconds"][5][col].as_f64().unwrap_or(f64::INFINITY);
    assert!(at(&open, 1).is_finite() && at(&open, 9).is_finite());
    assert!(at(&fast, 1) > at(&open, 1), "behind: {} vs {}", at(&fast, 1), at(&open, 1));
    assert!(at(&fast, 9) >= at(&open, 9));
    let refused = fails(&["costmap", s(graph), "--behavior", "run", "--speed", "12"]);
    assert!(refused.contains("its frames move at"), "{refused}");
    let refused =
        fails(&["costmap", s(graph), "--behavior", "run", "--speed", "4", "--speed-tol", "-1"]);
    assert!(refused.contains("--speed-tol"), "{refused}");
    assert!(
        fails(&["costmap", s(graph), "--behavior", "run", "--turn-rate", "0.5"])
            .contains("--speed")
    );
    let actor = |spec: &str| format!("{}:{spec}", s(graph));
    let (me, them) = (actor("run:0,0,0"), actor("walk:6,1,180"));
    let reach = fails(&["reach", "--self", &me, "--opponent", &them, "--speed", "4"]);
    assert!(reach.contains("each actor"), "{reach}");
    let (me, them) = (actor("run:0,0,0@4"), actor("walk:6,1,180@1.2,0"));
    let moving = json(&["reach", "--self", &me, "--opponent", &them, "--json"]);
    assert!(moving["best"].is_object(), "{moving}");
    let wrong = fails(&["reach", "--self", &me, "--opponent", &actor("walk:6,1,180@9")]);
    assert!(wrong.contains("its frames move at"), "{wrong}");
}

#[test]
fn select_and_reach_answer_the_planning_questions() {
    let graph = soldier();
    let picked = json(&[
        "select",
        s(graph),
        "--from",
        "0,0,0",
        "--to",
        "6,0",
        "--behaviors",
        "walk,run",
        "--json",
    ]);
    assert_eq!(picked["best"], "run");
    let costs = picked["behaviors"].as_array().unwrap();
    assert_eq!(costs.len(), 2);
    assert!(costs.iter().all(|c| c["reachable"] == true && c["seconds"].as_f64().unwrap() > 0.0));
    // The goal off the paper's grid still gets an answer.
    let far = json(&[
        "select",
        s(graph),
        "--from",
        "1,1,90",
        "--to",
        "1,15",
        "--behaviors",
        "walk",
        "--json",
    ]);
    assert_eq!(far["best"], "walk");

    let me = format!("{}:run:0,0,0", s(graph));
    let them = format!("{}:walk:0,0,0", s(graph));
    let answer = json(&[
        "reach",
        "--self",
        &me,
        "--opponent",
        &them,
        "--action-time",
        "0.3",
        "--margin",
        "0.1",
        "--target",
        "5,0",
        "--json",
    ]);
    let cells = answer["cells"].as_array().unwrap();
    assert!(!cells.is_empty(), "a runner beats a walker somewhere");
    for c in cells {
        let (mine, theirs) = (c["self_s"].as_f64().unwrap(), c["opponent_s"].as_f64());
        assert!(theirs.is_none_or(|t| t > mine + 0.4 - 1e-9), "{c}");
        for key in ["x", "y", "margin_s", "score"] {
            assert!(c.get(key).is_some(), "reach cell has {key}");
        }
    }
    assert_eq!(answer["best"], cells[0]);
}

#[test]
fn reach_with_sigma_lists_every_reached_cell_with_p_first_and_draws_it() {
    let graph = soldier();
    let me = format!("{}:walk:0,0,0", s(graph));
    let them = format!("{}:run:6,1,180", s(graph));
    let png = scratch().join("reach-sigma.png");
    let base =
        ["reach", "--self", &me, "--opponent", &them, "--action-time", "0.3", "--target", "5,0"];
    let with = |extra: &[&str]| json(&[&base[..], extra, &["--json"]].concat());
    let answer = with(&["--sigma", "0.3", "--png", s(&png)]);
    let all = answer["cells"].as_array().unwrap();
    let map = json(&["costmap", s(graph), "--behavior", "walk", "--json"]);
    let grid: Vec<&Value> =
        map["seconds"].as_array().unwrap().iter().flat_map(|r| r.as_array().unwrap()).collect();
    let reached = grid.iter().filter(|v| !v.is_null()).count();
    assert_eq!(all.len(), reached, "every cell the agent reaches, as the service lists them");
    let cells = all.as_slice();
    let p = |c: &Value| c["p_first"].as_f64().unwrap();
    assert!(cells.iter().all(|c| c["self_s"].is_number()));
    assert!(cells.iter().all(|c| (0.0..=1.0).contains(&p(c))));
    assert!(cells.iter().any(|c| p(c) < 0.05) && cells.iter().any(|c| p(c) > 0.95), "contested");
    let ranked: Vec<f64> = cells.iter().map(|c| p(c) * c["score"].as_f64().unwrap()).collect();
    assert!(ranked.windows(2).all(|w| w[0] >= w[1] - 1e-6), "ranked by p_first × score");
    assert_eq!(answer["best"], cells[0]);
    assert!(p(&answer["best"]) > 0.0);
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));

    // Without --sigma, eq. 3's cells, each with its p_first at 0.45 s;
    // a bare --sigma is that spread.
    let plain = with(&[]);
    let qualifying = plain["cells"].as_array().unwrap();
    assert!(!qualifying.is_empty() && qualifying.len() < cells.len());
    let bare = with(&["--sigma"]);
    let spread = |answer: &Value, c: &Value| {
        let same =
            |d: &&Value| (d["x"].clone(), d["y"].clone()) == (c["x"].clone(), c["y"].clone());
        answer["cells"].as_array().unwrap().iter().find(same).map(p)
    };
    for c in qualifying {
        assert!(p(c) > 0.5, "{c}");
        assert_eq!(spread(&bare, c), Some(p(c)), "{c}");
    }
    assert!(fails(&[&base[..], &["--sigma", "-1"]].concat()).contains("arrival spread"));
    assert!(fails(&[&base[..], &["--sigma", "nan"]].concat()).contains("arrival spread"));
}

#[test]
fn monte_carlo_returns_its_partial_map_at_the_time_budget() {
    let graph = soldier();
    let map = json(&[
        "costmap",
        s(graph),
        "--behavior",
        "run",
        "--algorithm",
        "monte-carlo",
        "--max-depth-frames",
        "1000000",
        "--time-limit-s",
        "0.5",
        "--json",
    ]);
    assert_eq!(map["stats"]["stop"], "timebudget");
    assert!(map["stats"]["cells_reached"].as_u64().unwrap() >= 1);
}

#[test]
fn bad_parameters_say_what_is_wrong() {
    let graph = soldier();
    let g = s(graph);
    assert!(
        fails(&["costmap", g, "--behavior", "crawl"]).contains("walk"),
        "lists the behaviors it has"
    );
    assert!(fails(&["costmap", g, "--behavior", "run", "--size-m", "0"]).contains("size"));
    assert!(fails(&["costmap", g, "--behavior", "run", "--size-m", "-3"]).contains("size"));
    assert!(fails(&["costmap", g, "--behavior", "run", "--cells", "0"]).contains("cells"));
    assert!(
        fails(&["costmap", g, "--behavior", "run", "--size-m", "1e300"]).contains("max_side_m")
    );
    assert!(fails(&["costmap", g, "--behavior", "run", "--size-m", "1e-3"]).contains("min_cell_m"));
    assert!(fails(&["costmap", g, "--behavior", "run", "--cells", "100000"]).contains("cells"));
    assert!(
        fails(&["costmap", g, "--behavior", "run", "--from", "nan,0,0", "--obstacle", "1,1,2,2"])
            .contains("finite")
    );
    assert!(
        fails(&["costmap", g, "--behavior", "run", "--obstacle", "-1,-1,1,1"]).contains("inside")
    );
    assert!(
        fails(&[
            "costmap",
            g,
            "--behavior",
            "run",
            "--algorithm",
            "monte-carlo",
            "--iterations",
            "0"
        ])
        .contains("--iterations: must be at least 1 walk")
    );
    assert!(
        fails(&["costmap", g, "--behavior", "run", "--max-depth-frames", "0"])
            .contains("--max-depth-frames: must be at least 1")
    );
    assert!(
        fails(&["costmap", g, "--behavior", "run", "--heading-bins", "0"])
            .contains("--heading-bins: must be 1..=1024")
    );
    assert!(
        fails(&["select", g, "--from", "0,0", "--to", "1,1", "--behaviors", "run"])
            .contains("expected 3")
    );
    assert!(
        fails(&[
            "reach",
            "--self",
            "nope.mcgraph:run:0,0,0",
            "--opponent",
            &format!("{g}:run:1,1,0")
        ])
        .contains("nope.mcgraph")
    );
    assert!(fails(&["inspect", s(&sample("cmu-16/16.asf"))]).contains("16.asf"));
    let garbage = scratch().join("garbage.mcgraph");
    std::fs::write(&garbage, b"not a graph at all").unwrap();
    assert!(fails(&["graph", "show", s(&garbage)]).contains("not a motioncost graph"));
}

/// The three small inputs that once aborted the process (an allocation
/// failure no task boundary can catch) now fail with the limit they hit.
#[test]
fn inputs_that_once_aborted_are_clear_errors() {
    let dir = scratch();
    let walk = sample("cmu-16/16_15.amc");
    let build = |clip: &str, extra: &[&str]| {
        let out = dir.join("never.mcgraph");
        let mut args = vec!["graph", "build", "--class", "x", "--out", s(&out), clip];
        args.extend_from_slice(extra);
        fails(&args)
    };
    // One frame every 10^7 seconds: resampling to 30 Hz asked for terabytes.
    let slow = dir.join("slow.bvh");
    let head = "HIERARCHY\nROOT hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n\
                End Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 2\n";
    std::fs::write(&slow, format!("{head}Frame Time: 10000000\n0 0 0\n1 0 0\n")).unwrap();
    let err = build(s(&slow), &[]);
    assert!(err.contains("min_fps = 1") && err.contains("slow.bvh:"), "{err}");
    // Absurd graph rates, the second once escaping through a wrapping cast.
    for fps in ["1e9", "1e20", "0", "NaN"] {
        let err = build(s(&walk), &["--fps", fps]);
        assert!(err.contains("fps"), "--fps {fps}: {err}");
    }
    // 2 MB: a thousand joints, a million one-value frames. Each factor is
    // within its limit; frames × joints (24 GB of positions) is not.
    let wide = dir.join("wide.bvh");
    let mut text = String::from("HIERARCHY\nROOT hips\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n");
    for k in 0..999 {
        text.push_str(&format!("JOINT j{k}\n{{\nOFFSET 0 1 0\n}}\n"));
    }
    text.push_str("}\nMOTION\nFrames: 1000000\nFrame Time: 0.01\n");
    text.push_str(&"0\n".repeat(1_000_000));
    std::fs::write(&wide, &text).unwrap();
    assert!(text.len() > 2_000_000);
    let err = build(s(&wide), &[]);
    assert!(err.contains("max_samples"), "{err}");
}
