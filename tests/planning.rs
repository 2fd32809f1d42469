//! The world model in the loop: the `wm` agent with a tiny trained-shape
//! model and with the shipped default, `wmnav demo` end to end, `wmnav
//! offline-eval` on a tiny dataset, and the errors a user meets.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use wmnav::agent::{Agent, Decision, EpisodeStart, Observation, WmAgent, WmConfig};
use wmnav::features::encode_dataset;
use wmnav::record::{record, Dataset, RecordConfig, RecordKind};
use wmnav::renderer::{Renderer, RendererConfig};
use wmnav::scenes::Pose2;
use wmnav_planner::encoder::load_encoder;
use wmnav_planner::nn::AdamWConfig;
use wmnav_planner::wm::recipe::{Preset, Recipe};
use wmnav_planner::wm::trainer::{Trainer, TrainerState};
use wmnav_planner::wm::{PredictorConfig, PredictorKind};
use wmnav_planner::CemConfig;

fn wmnav<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("wmnav runs")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-plan-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// A tiny AdaLN model (width 16, one block) of the pixels encoder's features, saved as a run.
fn tiny_model(name: &str) -> PathBuf {
    tiny_model_of(name, "pixels", 3)
}

/// The same tiny model shape on `encoder`'s `feat_dim`-wide features.
fn tiny_model_of(name: &str, encoder: &str, feat_dim: usize) -> PathBuf {
    let dir = temp(name);
    let state = TrainerState {
        recipe: Recipe::Base,
        preset: Preset::Cpu,
        config: PredictorConfig {
            kind: PredictorKind::AdaLn,
            feat_dim,
            grid: (2, 2),
            context: 4,
            dim: 16,
            depth: 1,
            heads: 1,
            mlp_ratio: 2,
            action_embed: 10,
            delta: false,
            action_norm: None,
        },
        optimizer: AdamWConfig::default(),
        step: 0,
        seed: 7,
        encoder: encoder.into(),
        act_negatives: None,
        act_negative_kind: wmnav_planner::wm::ActNegatives::Cyclic,
        act_weight: wmnav_planner::wm::trainer::PAPER_ACT_WEIGHT,
        mcr_end_pose: false,
        mcr_idle: false,
        pool_weight: 0.0,
        balance_motion: 0.0,
        schedule_scale: 1.0,
        lr_scale: 1.0,
        training_data: Vec::new(),
        encoder_fingerprint: None,
    };
    Trainer::new(state, &candle_core::Device::Cpu)
        .unwrap()
        .save(&dir.join("checkpoint"))
        .unwrap();
    dir
}

/// Three generated scenes at 32 x 32 pixels, `per_scene` trajectories of
/// `steps` steps, with a pixels feature cache when `encode`.
fn tiny_dataset(name: &str, per_scene: usize, steps: usize, encode: bool) -> PathBuf {
    let data = temp(name);
    let mut cfg = RecordConfig::new(RecordKind::Mixed, 3, per_scene, steps, 1);
    cfg.camera.width = 32;
    cfg.camera.height = 32;
    record(&cfg, &data, false).unwrap();
    if encode {
        let enc = load_encoder("pixels", None, &candle_core::Device::Cpu).unwrap();
        encode_dataset(&Dataset::open(&data).unwrap(), enc.as_ref(), 8, false).unwrap();
    }
    data
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn demo_runs_end_to_end_with_a_tiny_model() {
    let model = tiny_model("demo-model");
    let out = temp("demo-out");
    let o = wmnav(&[
        "demo",
        "--model",
        model.to_str().unwrap(),
        "--suite",
        "tests/data/demo_suite.toml",
        "--jobs",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["overall"]["episodes"], 1, "{report}");
    assert!(
        report["agent"].as_str().unwrap().starts_with("wm"),
        "{}",
        report["agent"]
    );
    let results = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    let r: serde_json::Value = serde_json::from_str(results.lines().next().unwrap()).unwrap();
    assert!(r["steps"].as_u64().unwrap() >= 1, "{r}");
    assert!(out.join("report.md").exists());
    let pictures: Vec<_> = walk(&out)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    assert!(
        pictures.len() >= 2,
        "expected a map and a frame strip, found {pictures:?}"
    );
}

#[test]
fn a_models_planner_file_sets_what_the_agent_plans_with_and_a_bad_one_is_refused() {
    let model = tiny_model("planner-file-model");
    // Beside the weights and stop.json: a run keeps them in checkpoint/.
    let planner_file = model.join("checkpoint").join("planner.toml");
    std::fs::write(
        &planner_file,
        "format = \"wmnav-planner/1\"\n[settings]\ngoal_cost = \"mean\"\ncem = { samples = 8, iterations = 1 }\n",
    )
    .unwrap();
    let out = temp("planner-file-out");
    let run = |out: &Path| {
        wmnav(&[
            "demo",
            "--model",
            model.to_str().unwrap(),
            "--suite",
            "tests/data/demo_suite.toml",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let o = run(&out);
    assert!(o.status.success(), "{}", stderr(&o));
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let settings = &manifest["agent"]["settings"];
    assert_eq!(settings["goal_cost"], "mean", "{manifest}");
    assert_eq!(settings["cem"]["samples"], 8, "{manifest}");
    // A file the agent cannot use stops the run before any episode, naming it.
    std::fs::write(&planner_file, "[settings]\nstop = false\n").unwrap();
    let bad = temp("planner-file-bad");
    let o = run(&bad);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("planner.toml") && e.contains("format"), "{e}");
    assert!(!bad.join("results.jsonl").exists());
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// Starts `agent` on the office's first episode (seed 3); returns its
/// start frame and goal image.
fn office_first_episode(
    agent: &mut WmAgent,
) -> (wmnav::renderer::RgbImage, wmnav::renderer::RgbImage) {
    let scene = wmnav::scenes::load_scene(
        &repo("scenes/library/office.toml"),
        &wmnav::scenes::ValidateConfig::default(),
    )
    .unwrap();
    let ep = &scene.episodes[0];
    let mut renderer = Renderer::new(RendererConfig::default()).unwrap();
    renderer.upload_scene(&scene);
    let cam = wmnav::renderer::CameraConfig::default();
    let frame = renderer
        .render_view(Pose2::view_of(&ep.start), &cam)
        .unwrap();
    let goal = renderer.render_goal(ep, &cam).unwrap();
    agent.reset(&EpisodeStart {
        episode: ep,
        scene: None,
        seed: 3,
        step_dt: 0.5,
        camera: cam,
    });
    (frame, goal)
}

/// Plans one step of the office's first episode with `config`; checks a
/// six-action plan with a finite cost in [0, 2] inside the prior's box.
fn plans_on_a_rendered_frame(config: WmConfig) {
    let mut agent = WmAgent::new(config).unwrap();
    let (frame, goal) = office_first_episode(&mut agent);
    let d = agent.act(&Observation {
        step: 0,
        frame: &frame,
        goal: &goal,
        state: None,
        odometry: None,
    });
    let Decision::Plan(plan) = d else {
        panic!("expected a plan, got {d:?}")
    };
    assert_eq!(plan.len(), 6);
    let cost = agent.last_plan().unwrap().cost;
    assert!(
        cost.is_finite() && (0.0..=2.0).contains(&cost),
        "cost {cost}"
    );
    for a in &plan {
        let (v, w) = a.to_unicycle(0.5);
        assert!(
            (0.0..=1.0 + 1e-6).contains(&v) && w.abs() <= 1.5 + 1e-6,
            "{a:?}"
        );
    }
}

#[test]
fn every_shipped_trainer_json_reads_back_as_it_was_written() {
    // A change to TrainerState's layout must keep the committed runs'
    // records readable and write them back unchanged (make.sh checks the
    // file it writes byte for byte against the committed one).
    let mut read = 0;
    for entry in std::fs::read_dir(repo("models")).unwrap() {
        let file = entry.unwrap().path().join("trainer.json");
        if !file.exists() {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap();
        let state: TrainerState =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        // Written as the trainer writes it: the same text.
        let pretty = serde_json::to_string_pretty(&state).unwrap();
        assert_eq!(pretty.trim_end(), text.trim_end(), "{}", file.display());
        read += 1;
    }
    assert!(read >= 5, "only {read} shipped trainer.json files found");
}

#[test]
fn the_shipped_default_model_plans_on_a_rendered_frame() {
    let dir = repo("models/default");
    assert!(
        dir.join("trainer.json").exists() && dir.join("weights.safetensors").exists(),
        "models/default must ship trainer.json and weights.safetensors"
    );
    plans_on_a_rendered_frame(WmConfig {
        stop: false,
        ..WmConfig::new(&dir)
    });
    // And as every command that names it plans: under its planner.toml,
    // whose cost head must ship beside the weights and read its frames.
    let spec = wmnav::agent::AgentSpec::named("wm").with_model(&dir);
    let shipped = wmnav::agent::resolved_wm_config(&spec).unwrap();
    let head = shipped
        .cost_head
        .clone()
        .expect("models/default's planner.toml names its cost head");
    assert_eq!(head, dir.join("whitening.safetensors"));
    assert!(head.exists(), "{} is not committed", head.display());
    plans_on_a_rendered_frame(shipped);
}

#[test]
fn the_shipped_head_model_plans_on_a_rendered_frame_through_its_encoder() {
    // models/head reads one token of the tiny-dino-head encoder (tiny-dino
    // under models/tiny-dino-head's cost head); the agent builds that
    // encoder from the model's trainer.json and checks its fingerprint.
    plans_on_a_rendered_frame(WmConfig {
        stop: false,
        cem: CemConfig {
            samples: 32,
            iterations: 2,
            ..CemConfig::default()
        },
        ..WmConfig::new(repo("models/head"))
    });
}

#[test]
fn execute_steps_carries_out_a_plan_before_planning_again() {
    let config = |execute_steps| WmConfig {
        cem: CemConfig {
            samples: 16,
            iterations: 2,
            ..CemConfig::default()
        },
        stop: false,
        execute_steps,
        ..WmConfig::new(repo("models/default"))
    };
    for bad in [0, 7] {
        let err = WmAgent::new(config(bad))
            .err()
            .expect("outside 1..=horizon");
        assert!(err.to_string().contains("execute_steps"), "{err}");
    }
    let mut agent = WmAgent::new(config(3)).unwrap();
    let (frame, goal) = office_first_episode(&mut agent);
    let mut plans = Vec::new();
    let mut searched = Vec::new();
    for step in 0..4 {
        let d = agent.act(&Observation {
            step,
            frame: &frame,
            goal: &goal,
            state: None,
            odometry: None,
        });
        let Decision::Plan(plan) = d else {
            panic!("expected a plan, got {d:?}")
        };
        plans.push(plan);
        searched.push(agent.last_plan().unwrap().actions.clone());
    }
    // Steps 1 and 2 hand on the rest of step 0's plan without a search.
    assert_eq!(plans[0].len(), 6);
    assert_eq!(plans[1], plans[0][1..]);
    assert_eq!(plans[2], plans[0][2..]);
    assert_eq!(searched[1], searched[0]);
    assert_eq!(searched[2], searched[0]);
    // Step 3 searches again (the same frame, but the rng has moved on).
    assert_eq!(plans[3].len(), 6);
    assert_ne!(plans[3], plans[0]);
}

#[test]
fn a_cost_head_that_does_not_fit_is_refused_by_name() {
    let config = |cost_head: PathBuf| WmConfig {
        stop: false,
        cost_head: Some(cost_head),
        ..WmConfig::new(repo("models/td-mcr"))
    };
    let missing = temp("no-such-head").join("head.safetensors");
    let err = WmAgent::new(config(missing.clone()))
        .err()
        .expect("no file");
    assert!(
        err.to_string().contains(&missing.display().to_string()),
        "{err}"
    );
    // models/td-mcr reads 2 x 2 cells of 128: a head of 100 inputs does not fit.
    let dir = temp("narrow-head");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("head.safetensors");
    candle_core::Tensor::zeros((8, 100), candle_core::DType::F32, &candle_core::Device::Cpu)
        .unwrap()
        .save_safetensors("w", &file)
        .unwrap();
    let err = WmAgent::new(config(file)).err().expect("wrong width");
    assert!(
        err.to_string().contains("reads 100 values per frame"),
        "{err}"
    );
    // The mean-pooling head is the paper's cost: the same plan, the same cost.
    let file = dir.join("pooled.safetensors");
    wmnav_planner::cost_head::CostHead::mean_pool(4, 128)
        .save(&file)
        .unwrap();
    let mut plans = Vec::new();
    for head in [None, Some(file)] {
        let mut agent = WmAgent::new(WmConfig {
            cost_head: head,
            cem: CemConfig {
                samples: 32,
                iterations: 2,
                ..CemConfig::default()
            },
            ..config(PathBuf::new())
        })
        .unwrap();
        let (frame, goal) = office_first_episode(&mut agent);
        agent.act(&Observation {
            step: 0,
            frame: &frame,
            goal: &goal,
            state: None,
            odometry: None,
        });
        plans.push(agent.last_plan().unwrap().clone());
    }
    assert_eq!(plans[0].actions, plans[1].actions);
    assert!((plans[0].cost - plans[1].cost).abs() < 1e-5, "{plans:?}");
}

#[test]
fn offline_eval_writes_metrics_and_plots() {
    let data = tiny_dataset("offline-data", 2, 20, true);
    let (a, b) = (tiny_model("offline-a"), tiny_model("offline-b"));
    let out = temp("offline-out");
    let o = wmnav(&[
        "offline-eval",
        "--model",
        a.to_str().unwrap(),
        "--model",
        b.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--windows",
        "4",
        "--plot",
        "2",
        "--controls",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("offline.json")).unwrap()).unwrap();
    let all = r["models"].as_array().unwrap();
    assert_eq!(all.len(), 7, "two models, three controls, two references");
    let names: Vec<&str> = all.iter().map(|m| m["name"].as_str().unwrap()).collect();
    assert_eq!(
        &names[2..],
        [
            "random",
            "straight",
            "null-cost CEM",
            "end-point arc",
            "cem-dynamics"
        ]
    );
    assert_eq!(all[5]["privileged"], true);
    assert_eq!(all[6]["privileged"], true);
    let ade = |m: &serde_json::Value| m["errors"]["ade"].as_f64().unwrap();
    // The arc through the recorded end point is closer than driving straight or at random.
    assert!(ade(&all[5]) < ade(&all[2]).max(ade(&all[3])), "{all:?}");
    // So is CEM on the true dynamics toward the recorded end pose.
    assert!(ade(&all[6]) < ade(&all[2]), "{all:?}");
    for m in all {
        assert_eq!(
            m["per_window"].as_array().unwrap().len(),
            4,
            "per-window figures kept"
        );
        let (lo, hi) = (
            m["intervals"]["ade"][0].as_f64().unwrap(),
            m["intervals"]["ade"][1].as_f64().unwrap(),
        );
        assert!(lo <= ade(m) && ade(m) <= hi, "{m}");
        // Each window keeps its plan and the recorded path as waypoints,
        // and its ADE is theirs: the recorded path is the same in every row.
        for (w, w0) in m["per_window"]
            .as_array()
            .unwrap()
            .iter()
            .zip(all[0]["per_window"].as_array().unwrap())
        {
            let pts = |k: &str| -> Vec<(f64, f64)> {
                w[k].as_array()
                    .unwrap()
                    .iter()
                    .map(|p| (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap()))
                    .collect()
            };
            let (p, g) = (pts("planned"), pts("recorded"));
            assert_eq!((p.len(), g.len()), (6, 6), "{w}");
            assert_eq!(w["recorded"], w0["recorded"], "{w}");
            let d = p
                .iter()
                .zip(&g)
                .map(|(a, b)| (a.0 - b.0).hypot(a.1 - b.1))
                .sum::<f64>()
                / 6.0;
            assert!(
                (d - w["errors"]["ade"].as_f64().unwrap()).abs() < 1e-9,
                "{w}"
            );
        }
    }
    // Driving straight ahead never turns nor stands still.
    let h = &all[3]["heading"];
    assert_eq!(h["one_sided_stops"][0].as_f64(), Some(0.0), "{h}");
    for k in ["false_turns", "goal_side"] {
        assert!(h[k].is_null() || h[k][0].as_f64() == Some(0.0), "{h}");
    }
    let md = std::fs::read_to_string(out.join("offline.md")).unwrap();
    assert!(md.contains("## Where the plans go"), "{md}");
    assert!(md.contains("goals ahead: AOE (part)"), "{md}");
    // A row's AOE on the goal-ahead, the side and the behind windows (three
    // disjoint sets) are parts of its mean.
    for m in all {
        let (e, h) = (&m["errors"]["aoe"], &m["heading"]);
        let parts: f64 = ["ahead_aoe", "side_aoe", "behind_aoe"]
            .iter()
            .filter_map(|k| h[*k][1].as_f64())
            .sum();
        assert!(parts <= e.as_f64().unwrap() + 1e-9, "{m}");
    }
    // Every window has the class of its recorded motion, the same in every
    // row; the model rows keep the rollout loss of the recorded plan beside
    // copying the last frame, the controls none; the classes' parts of a
    // row's AOE add up to its mean (every window has a class).
    assert!(md.contains("## By the recorded motion"), "{md}");
    let report: wmnav::offline::OfflineReport =
        serde_json::from_str(&std::fs::read_to_string(out.join("offline.json")).unwrap()).unwrap();
    for m in &report.models {
        for (w, w0) in m.per_window.iter().zip(&report.models[0].per_window) {
            assert!(w.motion.is_some() && w.motion == w0.motion, "{w:?}");
            match m.kind {
                wmnav::offline::RowKind::Model => {
                    let (loss, copy) = w.rollout.expect("a model row's rollout");
                    assert!(loss.is_finite() && loss >= 0.0 && copy > 0.0, "{w:?}");
                }
                _ => assert!(w.rollout.is_none(), "{w:?}"),
            }
        }
        let parts: f64 = wmnav::motion::Motion::ALL
            .iter()
            .filter_map(|&c| wmnav::offline::by_motion::class_aoe(m, c))
            .map(|(_, part)| part)
            .sum();
        assert!(
            (parts - m.errors.aoe).abs() < 1e-9,
            "{} vs {}",
            parts,
            m.errors.aoe
        );
    }
    // The controls alone (no model), at a larger CEM budget: the same
    // model-free rows, and the perfect-dynamics search beats a prior draw.
    let alone = temp("offline-controls");
    let o = wmnav(&[
        "offline-eval",
        "--controls",
        "--data",
        data.to_str().unwrap(),
        "--windows",
        "4",
        "--samples",
        "512",
        "--elites",
        "16",
        "--out",
        alone.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(alone.join("offline.json")).unwrap())
            .unwrap();
    let rows = c["models"].as_array().unwrap();
    assert_eq!(rows.len(), 5, "{rows:?}");
    for (i, r) in rows.iter().enumerate().take(2) {
        assert_eq!(ade(r), ade(&all[2 + i]), "model-free rows are the same");
    }
    assert_eq!(rows[4]["name"], "cem-dynamics");
    assert!(ade(&rows[4]) < ade(&rows[0]), "{rows:?}");
    // A budget CEM cannot run is refused by name.
    let o = wmnav(&[
        "offline-eval",
        "--controls",
        "--data",
        data.to_str().unwrap(),
        "--samples",
        "4",
        "--elites",
        "8",
        "--out",
        temp("offline-bad-budget").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--elites"), "{}", stderr(&o));
    let models = &all[..2];
    for m in models {
        let d = &m["diagnostics"];
        assert!(d["copy_last_loss"].as_f64().unwrap() > 0.0, "{m}");
        assert!(m["cost_spread"].as_f64().unwrap() >= 0.0, "{m}");
        let e = &m["errors"];
        assert_eq!(e["samples"], 4);
        let ade = e["ade"].as_f64().unwrap();
        let made = e["made"].as_f64().unwrap();
        assert!(ade > 0.0 && made >= ade, "{e}");
        let rho = m["cost_monotonicity"].as_f64().unwrap();
        assert!((-1.0..=1.0).contains(&rho), "{m}");
        // The draw the cost picks is no nearer than the nearest draw.
        let c = &m["cheapest_draw"];
        let (picked, nearest) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
        assert!(nearest >= 0.0 && picked >= nearest, "{c}");
        // Idle against the recorded actions: one flag per window, and the
        // row's share is their mean.
        let flags: Vec<bool> = m["per_window"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| {
                w["idle_beats_recorded"]
                    .as_bool()
                    .expect("a flag per window")
            })
            .collect();
        let share = flags.iter().filter(|f| **f).count() as f64 / flags.len() as f64;
        assert_eq!(m["idle_beats_recorded"].as_f64(), Some(share), "{m}");
    }
    assert!(
        all[2]["idle_beats_recorded"].is_null(),
        "controls have no cost"
    );
    // The same seed gives the same figures (both models share weights and seed).
    assert_eq!(models[0]["errors"], models[1]["errors"]);
    let plots: Vec<String> = std::fs::read_dir(out.join("plots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        plots
            .iter()
            .filter(|p| p.starts_with("trajectories-"))
            .count(),
        2,
        "{plots:?}"
    );
    assert_eq!(
        plots
            .iter()
            .filter(|p| p.starts_with("cost-landscape-"))
            .count(),
        2,
        "{plots:?}"
    );
    let svg = std::fs::read_to_string(out.join("plots/trajectories-00.svg")).unwrap();
    assert!(
        svg.contains("data:image/png;base64,") && svg.contains("<polyline"),
        "no frames or lines"
    );
}

/// Offline, each model row plans as the closed loop would: with its
/// planner.toml over the paper's settings, `--set` over both; the controls
/// keep the paper's. A model file with another horizon is refused by name.
/// The mean over windows of `row`'s ADE minus `other`'s, read from two
/// offline.json model rows that scored the same windows in the same order.
fn mean_ade_difference(row: &serde_json::Value, other: &serde_json::Value) -> f64 {
    let ade = |m: &serde_json::Value| -> Vec<f64> {
        m["per_window"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w["errors"]["ade"].as_f64().unwrap())
            .collect()
    };
    let (b, a) = (ade(row), ade(other));
    assert_eq!(a.len(), b.len());
    b.iter().zip(&a).map(|(b, a)| b - a).sum::<f64>() / a.len() as f64
}

#[test]
fn offline_eval_plans_each_model_with_its_planner_file() {
    let data = tiny_dataset("offline-planner-data", 2, 20, true);
    let (a, b) = (
        tiny_model("offline-planner-a"),
        tiny_model("offline-planner-b"),
    );
    let file = b.join("checkpoint").join("planner.toml");
    std::fs::write(
        &file,
        "format = \"wmnav-planner/1\"\n[settings]\nstop = false\ngoal_cost = \"mean\"\ncem = { samples = 8, iterations = 2 }\n",
    )
    .unwrap();
    let run = |extra: &[&str], out: &Path| {
        let mut args = vec![
            "offline-eval",
            "--model",
            a.to_str().unwrap(),
            "--model",
            b.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--windows",
            "3",
            "--controls",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        wmnav(&args)
    };
    let read = |out: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join("offline.json")).unwrap()).unwrap()
    };
    let out = temp("offline-planner-out");
    let o = run(&[], &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = read(&out);
    let rows = r["models"].as_array().unwrap();
    let planning = |i: usize| &rows[i]["planning"];
    assert_eq!(planning(0)["cem"]["samples"], 128, "{}", planning(0));
    assert_eq!(planning(0)["goal_cost"], "final");
    assert_eq!(planning(1)["cem"]["samples"], 8, "{}", planning(1));
    assert_eq!(planning(1)["cem"]["iterations"], 2);
    assert_eq!(planning(1)["goal_cost"], "mean");
    assert!(rows[2]["planning"].is_null(), "controls have the report's");
    assert_eq!(r["control_planning"]["cem"]["samples"], 128);
    // The two models share weights and seed: only the settings differ, and
    // so do the searches (8 draws x 2 iterations against 128 x 6) and plans.
    assert_ne!(rows[0]["errors"], rows[1]["errors"]);
    let md = std::fs::read_to_string(out.join("offline.md")).unwrap();
    assert!(
        md.contains("8 x 2, 4 elites, horizon-mean cost")
            && md.contains("128 x 6, 4 elites, final cost"),
        "{md}"
    );
    // Paired differences: each model row against the model above it and
    // every control and reference row, each the mean of the per-window
    // differences over the windows both scored.
    let pairs = r["paired"].as_array().unwrap();
    let others = rows.iter().filter(|m| m["kind"] != "model").count();
    assert!(others >= 3, "the controls");
    // Then the perfect predictor against the end-point arc (the pose
    // line's reading).
    assert_eq!(pairs.len(), 2 * others + 2, "{pairs:?}");
    let perfect = pairs.last().unwrap();
    assert_eq!(
        (&perfect["row"], &perfect["other"]),
        (&"cem-dynamics".into(), &"end-point arc".into())
    );
    let second_first = pairs
        .iter()
        .find(|p| p["row"] == rows[1]["name"] && p["other"] == rows[0]["name"])
        .expect("the second model against the first");
    let mean = mean_ade_difference(&rows[1], &rows[0]);
    let got = second_first["ade"]["mean"].as_f64().unwrap();
    assert!((got - mean).abs() < 1e-9, "{got} against {mean}");
    assert_eq!(second_first["ade"]["windows"], 3);
    assert!(md.contains("## Paired differences"), "{md}");
    let svg = std::fs::read_to_string(out.join("paired.svg")).unwrap();
    assert_eq!(
        svg.matches(r#"class="ci""#).count(),
        2 * pairs.len(),
        "an AOE and an ADE bar per pair"
    );
    // --set wins over the file key by key (the file's iterations stay);
    // --goal-cost is the same as --set goal_cost=...
    let over = temp("offline-planner-over");
    let o = run(&["--set", "cem.samples=16", "--goal-cost", "final"], &over);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = read(&over);
    let rows = r["models"].as_array().unwrap();
    for row in &rows[..2] {
        assert_eq!(row["planning"]["cem"]["samples"], 16, "{}", row["planning"]);
        assert_eq!(row["planning"]["goal_cost"], "final");
    }
    assert_eq!(rows[1]["planning"]["cem"]["iterations"], 2);
    assert_eq!(r["control_planning"]["cem"]["samples"], 16);
    // offline-compare pairs the two reports' model rows window by window:
    // the same weights planned with 16 draws against with 128 (and 8 x 2).
    let cmp = temp("offline-planner-compare");
    let o = wmnav(&[
        "offline-compare",
        out.to_str().unwrap(),
        over.to_str().unwrap(),
        "--out",
        cmp.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let pairs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cmp.join("compare.json")).unwrap()).unwrap();
    assert_eq!(
        pairs.as_array().unwrap().len(),
        4,
        "2 x 2 model rows: {pairs}"
    );
    let first = read(&out);
    let mean = mean_ade_difference(&r["models"][0], &first["models"][0]);
    let got = pairs[0]["ade"]["mean"].as_f64().unwrap();
    assert!((got - mean).abs() < 1e-9, "{got} against {mean}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("| row | against | AOE difference"));
    // Reports of other windows, and a file that is not a report, are refused by name.
    let moved = temp("offline-planner-other-seed.json");
    let mut other = first.clone();
    other["seed"] = serde_json::json!(7);
    std::fs::write(&moved, other.to_string()).unwrap();
    let o = wmnav(&[
        "offline-compare",
        out.to_str().unwrap(),
        moved.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("seed is 7 in"), "{}", stderr(&o));
    let bad = temp("offline-planner-not-a-report.json");
    std::fs::write(&bad, "{\"models\": 3}").unwrap();
    let o = wmnav(&[
        "offline-compare",
        out.to_str().unwrap(),
        bad.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not-a-report.json")
            && stderr(&o).contains("not an offline-eval report"),
        "{}",
        stderr(&o)
    );
    // A setting the wm agent does not have is refused by name.
    let o = run(&["--set", "cem.sample=16"], &temp("offline-planner-typo"));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("sample"), "{}", stderr(&o));
    let o = run(
        &["--set", "model=models/default"],
        &temp("offline-planner-model"),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--model"), "{}", stderr(&o));
    // A model that plans over another horizon cannot share the windows.
    std::fs::write(
        &file,
        "format = \"wmnav-planner/1\"\n[settings]\ncem = { horizon = 4 }\n",
    )
    .unwrap();
    let o = run(&[], &temp("offline-planner-horizon"));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("offline-planner-b") && e.contains("horizon"),
        "{e}"
    );
}

/// offline-eval scores a row with the `cost_head` the loop's agent reads:
/// the mean-pooling head plans as the paper's cost does, another head
/// plans otherwise (a row that ignored it would not), and a head that does
/// not fit the model is refused by name before any row is planned.
#[test]
fn offline_eval_scores_with_the_cost_head_the_agent_reads() {
    let data = tiny_dataset("offline-head-data", 2, 20, false);
    let enc = load_encoder("tiny-dino", None, &candle_core::Device::Cpu).unwrap();
    encode_dataset(&Dataset::open(&data).unwrap(), enc.as_ref(), 8, false).unwrap();
    let dir = temp("offline-head-files");
    std::fs::create_dir_all(&dir).unwrap();
    let pooled = dir.join("pooled.safetensors");
    // models/td-mcr reads 2 x 2 cells of tiny-dino's 128.
    wmnav_planner::cost_head::CostHead::mean_pool(4, 128)
        .save(&pooled)
        .unwrap();
    let narrow = dir.join("narrow.safetensors");
    candle_core::Tensor::zeros((8, 100), candle_core::DType::F32, &candle_core::Device::Cpu)
        .unwrap()
        .save_safetensors("w", &narrow)
        .unwrap();
    let model = repo("models/td-mcr");
    let run = |head: Option<&Path>, out: &Path| {
        let set = head.map(|h| format!("cost_head=\"{}\"", h.display()));
        let mut args = vec![
            "offline-eval",
            "--model",
            model.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--windows",
            "4",
            "--samples",
            "32",
            "--iterations",
            "2",
            "--out",
            out.to_str().unwrap(),
        ];
        if let Some(s) = &set {
            args.extend_from_slice(&["--set", s]);
        }
        wmnav(&args)
    };
    let row = |out: &Path| -> serde_json::Value {
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("offline.json")).unwrap())
                .unwrap();
        r["models"][0].clone()
    };
    let errors = |r: &serde_json::Value| -> Vec<f64> {
        r["per_window"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|w| {
                [
                    w["errors"]["ade"].as_f64().unwrap(),
                    w["errors"]["aoe"].as_f64().unwrap_or(0.0),
                ]
            })
            .collect()
    };
    let (plain, with_pooled, with_head) = (
        temp("offline-head-none"),
        temp("offline-head-pooled"),
        temp("offline-head-tdh"),
    );
    for (head, out) in [
        (None, &plain),
        (Some(pooled.as_path()), &with_pooled),
        (
            Some(repo("models/tiny-dino-head/head.safetensors").as_path()),
            &with_head,
        ),
    ] {
        let o = run(head, out);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let (a, b, c) = (row(&plain), row(&with_pooled), row(&with_head));
    assert!(
        a["planning"].get("cost_head").is_none(),
        "{}",
        a["planning"]
    );
    assert!(
        c["planning"]["cost_head"]
            .as_str()
            .unwrap()
            .ends_with("head.safetensors"),
        "{}",
        c["planning"]
    );
    for (x, y) in errors(&a).iter().zip(errors(&b)) {
        assert!((x - y).abs() < 1e-6, "the pooled head is the paper's cost");
    }
    assert_ne!(errors(&a), errors(&c), "a learned head plans otherwise");
    let md = std::fs::read_to_string(with_head.join("offline.md")).unwrap();
    assert!(md.contains("cost head"), "{md}");
    let o = run(Some(&narrow), &temp("offline-head-narrow"));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("narrow.safetensors") && e.contains("reads 100 values") && e.contains("td-mcr"),
        "{e}"
    );
}

/// offline-eval reads cached features; a model trained on other weights of
/// its encoder is refused there as the `wm` agent refuses it in the loop.
#[test]
fn offline_eval_refuses_features_of_other_encoder_weights() {
    let data = tiny_dataset("offline-stale-data", 2, 20, false);
    let enc = load_encoder("tiny-dino", None, &candle_core::Device::Cpu).unwrap();
    encode_dataset(&Dataset::open(&data).unwrap(), enc.as_ref(), 8, false).unwrap();
    let model = temp("offline-stale-model");
    std::fs::create_dir_all(&model).unwrap();
    for f in ["weights.safetensors", "trainer.json"] {
        std::fs::copy(repo("models/td-mcr").join(f), model.join(f)).unwrap();
    }
    let run = |out: &Path| {
        wmnav(&[
            "offline-eval",
            "--model",
            model.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--windows",
            "2",
            "--samples",
            "16",
            "--iterations",
            "1",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    // The shipped weights are those it was trained on: it plans.
    let o = run(&temp("offline-stale-ok"));
    assert!(o.status.success(), "{}", stderr(&o));
    let state = std::fs::read_to_string(model.join("trainer.json")).unwrap();
    let trained = "tiny-dino-f7e570ab8b2ba5c7";
    assert!(state.contains(trained), "{state}");
    let other = "tiny-dino-0123456789abcdef";
    std::fs::write(model.join("trainer.json"), state.replace(trained, other)).unwrap();
    let out = temp("offline-stale-out");
    let o = run(&out);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains(other)
            && e.contains(trained)
            && e.contains(model.to_str().unwrap())
            && e.contains(data.to_str().unwrap())
            && e.contains("wmnav encode"),
        "{e}"
    );
    assert!(!out.join("offline.json").exists());
}

/// `--render-reference`: CEM on the true dynamics with the rendered views'
/// cost. Its render check (the recorded end pose rendered again, against the
/// recorded goal frame) is near zero only if the scene, camera and pose
/// conventions match the recording's; the row plans every window.
#[test]
fn the_render_reference_rerenders_the_recording_and_plans_every_window() {
    let data = tiny_dataset("offline-render-data", 2, 20, false);
    let out = temp("offline-render-out");
    let o = wmnav(&[
        "offline-eval",
        "--render-reference",
        "pixels",
        "--data",
        data.to_str().unwrap(),
        "--windows",
        "3",
        "--samples",
        "16",
        "--iterations",
        "2",
        "--elites",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("offline.json")).unwrap()).unwrap();
    let rows = r["models"].as_array().unwrap();
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!(rows[0]["name"], "cem-render pixels");
    assert_eq!(rows[0]["kind"], "reference");
    assert_eq!(rows[0]["privileged"], true);
    assert_eq!(rows[0]["per_window"].as_array().unwrap().len(), 3);
    assert!(rows[0]["errors"]["ade"].as_f64().unwrap() >= 0.0);
    let note = r["notes"][0].as_str().expect("a render-check note");
    let mean: f64 = note
        .split("costs ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no figure in {note:?}"));
    assert!(
        (0.0..1e-3).contains(&mean),
        "the re-rendered end pose should match the recorded goal frame: {note}"
    );
    // The pose features are no image encoder; an unknown one is named.
    for (enc, says) in [("pose", "cem-dynamics"), ("no-such", "no-such")] {
        let o = wmnav(&[
            "offline-eval",
            "--render-reference",
            enc,
            "--data",
            data.to_str().unwrap(),
            "--out",
            temp("offline-render-bad").to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
    }
}

#[test]
fn wrong_models_and_missing_flags_are_clear_errors() {
    let o = wmnav(&[
        "eval",
        "--suite",
        "tests/data/demo_suite.toml",
        "--out",
        temp("nomodel").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--model"), "{}", stderr(&o));
    let o = wmnav(&[
        "demo",
        "--model",
        "/nonexistent/run",
        "--out",
        temp("demo-missing").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("/nonexistent/run"), "{}", stderr(&o));
    let o = wmnav(&[
        "episode",
        "--scene",
        "scenes/library/office.toml",
        "--episode",
        "short-00",
        "--agent",
        "wm",
        "--model",
        "/nonexistent/run",
        "--out",
        temp("episode-missing").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no world model"), "{}", stderr(&o));
    // A model whose encoder is not what the data was encoded with.
    let data = tiny_dataset("offline-nocache", 1, 12, false);
    let m = tiny_model("offline-nocache-model");
    let o = wmnav(&[
        "offline-eval",
        "--model",
        m.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        temp("offline-nocache-out").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("wmnav encode --encoder pixels"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn table1_builds_rows_for_the_runs_present_and_resumes() {
    let data = tiny_dataset("table-data", 2, 20, true);
    let runs = temp("table-runs");
    std::fs::create_dir_all(&runs).unwrap();
    std::fs::rename(tiny_model("table-mcr"), runs.join("mcr")).unwrap();
    let out = temp("table-out");
    let args = |extra: &[&str]| -> Vec<String> {
        [
            "table1",
            "--runs",
            runs.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--suite",
            "tests/data/demo_suite.toml",
            "--windows",
            "3",
            "--jobs",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .chain(extra.iter().map(|s| s.to_string()))
        .collect()
    };
    // Without --allow-missing the six missing recipes are named.
    let a = args(&[]);
    let o = wmnav(&a);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("tf, tf+mcr, base, act, act+mcr, dinowm"),
        "{}",
        stderr(&o)
    );
    let a = args(&["--allow-missing"]);
    let o = wmnav(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table1.json")).unwrap()).unwrap();
    let names: Vec<&str> = t["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "mcr",
            "random",
            "straight",
            "null-cost CEM",
            "end-point arc (privileged)",
            "cem-dynamics (privileged)",
            "oracle (privileged)"
        ]
    );
    assert_eq!(t["missing"].as_array().unwrap().len(), 6);
    // The perfect-dynamics reference runs its agent in the loop too.
    assert_eq!(t["rows"][5]["closed_loop"]["episodes"], 1);
    // Offline-only controls have no closed loop; the random agent has both.
    assert!(t["rows"][2]["closed_loop"].is_null());
    assert_eq!(t["rows"][1]["closed_loop"]["episodes"], 1);
    // Every offline column has an interval around its value.
    let ade = &t["rows"][0]["offline"];
    let (v, lo, hi) = (
        ade["errors"]["ade"].as_f64().unwrap(),
        ade["intervals"]["ade"][0].as_f64().unwrap(),
        ade["intervals"]["ade"][1].as_f64().unwrap(),
    );
    assert!(lo <= v && v <= hi, "{lo} {v} {hi}");
    let oracle = &t["rows"][6]["closed_loop"];
    assert_eq!(oracle["episodes"], 1);
    assert_eq!(
        oracle["success_rate"], 1.0,
        "the oracle reaches the goal: {oracle}"
    );
    assert!(t["rows"][6]["offline"].is_null());
    assert!(t["rows"][0]["offline"]["errors"]["ade"].as_f64().unwrap() > 0.0);
    let md = std::fs::read_to_string(out.join("table1.md")).unwrap();
    assert!(
        md.contains("| mcr |") && md.contains("| oracle (privileged) |"),
        "{md}"
    );
    // The model row against each of the five control and reference rows,
    // paired over the windows, in the JSON and under the table; then the
    // perfect predictor against the arc.
    let pairs = t["paired"].as_array().unwrap();
    assert_eq!(pairs.len(), 6, "{pairs:?}");
    assert!(pairs[..5].iter().all(|p| p["row"] == "mcr"), "{pairs:?}");
    assert_eq!(pairs[5]["row"], "cem-dynamics", "{pairs:?}");
    assert!(pairs.iter().any(|p| p["other"] == "straight"));
    assert!(
        md.contains("## Paired differences") && md.contains("| mcr | straight |"),
        "{md}"
    );
    // A second run reuses the offline part and the closed-loop folders.
    let o = wmnav(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("reusing"), "{}", stderr(&o));
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table1.json")).unwrap()).unwrap();
    assert_eq!(t["rows"], again["rows"]);
}

/// An office near episode run by a wm agent with these STOP settings, the
/// task ending on success or not.
fn near_run(
    model: &Path,
    stop_cost: Option<f64>,
    end_on_success: bool,
    start_in_goal: bool,
) -> wmnav::episode::EpisodeRun {
    let mut scene = wmnav::scenes::load_scene(
        &repo("scenes/library/office.toml"),
        &wmnav::scenes::ValidateConfig::default(),
    )
    .unwrap();
    scene.task.end_on_success = end_on_success;
    let mut ep = scene.episode("near-00").unwrap().clone();
    ep.max_steps = Some(3);
    if start_in_goal {
        ep.start = wmnav::scenes::Pose::new(ep.goal.x + 0.1, ep.goal.y, ep.goal.yaw_deg);
    }
    let mut agent = WmAgent::new(WmConfig {
        cem: CemConfig {
            samples: 8,
            iterations: 1,
            ..CemConfig::default()
        },
        stop_cost,
        ..WmConfig::new(model)
    })
    .unwrap();
    let mut r = Renderer::new(RendererConfig::default()).unwrap();
    r.upload_scene(&scene);
    let grid = wmnav::scenes::OccupancyGrid::build(&scene, &Default::default());
    wmnav::episode::run_episode(
        &scene,
        &grid,
        &ep,
        &mut agent,
        &mut r,
        &Default::default(),
        0,
        false,
    )
    .unwrap()
}

#[test]
fn stop_ends_an_episode_and_its_timing_is_reported() {
    use wmnav::episode::{EndReason, FailureClass, StopTiming};
    let model = tiny_model("stop-model");
    // Every cost is below 2: the agent stops at once, away from the goal.
    let early = near_run(&model, Some(2.0), true, false).result;
    assert_eq!(early.end_reason, EndReason::Stop, "{early:?}");
    assert_eq!(early.steps, 1);
    assert_eq!(early.stop, StopTiming::Early);
    assert!(!early.success);
    assert_eq!(early.failure, Some(FailureClass::StoppedShort));
    // No cost is below -1: it never stops and runs out of steps.
    let never = near_run(&model, Some(-1.0), true, false).result;
    assert_eq!(never.end_reason, EndReason::StepLimit, "{never:?}");
    assert_eq!((never.steps, never.stop), (3, StopTiming::Never));
    // In the region, on a task that waits for STOP: STOP there is a success.
    let in_goal = near_run(&model, Some(2.0), false, true).result;
    assert_eq!(in_goal.end_reason, EndReason::Stop, "{in_goal:?}");
    assert_eq!(in_goal.stop, StopTiming::InGoal);
    assert!(in_goal.success && in_goal.failure.is_none(), "{in_goal:?}");
}

/// An untrained tiny model on `pose` features and a tiny dataset with its
/// pose cache (`per_scene` trajectories of 48 steps in each of 3 scenes).
fn pose_model_and_data(name: &str, per_scene: usize) -> (PathBuf, PathBuf) {
    let model = tiny_model_of(&format!("{name}-model"), "pose", 128);
    let data = tiny_dataset(&format!("{name}-data"), per_scene, 48, false);
    let o = wmnav(&[
        "encode",
        "--encoder",
        "pose",
        "--data",
        data.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    (model, data)
}

#[test]
fn calibrate_stop_writes_a_threshold_the_agent_uses_and_refuses_a_stale_one() {
    // Pose features tell near from far, so a threshold must exist.
    let (model, data) = pose_model_and_data("stop-cal", 2);
    let o = wmnav(&[
        "calibrate-stop".as_ref(),
        "--model".as_ref(),
        model.as_os_str(),
        "--data".as_ref(),
        data.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let file = model.join("checkpoint/stop.json");
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(c["format"], "wmnav-stop/1");
    assert!(c["pairs"].as_u64().unwrap() > 100, "{c}");
    assert!(c["positives"].as_u64().unwrap() > 0, "{c}");
    let t = c["threshold"]
        .as_f64()
        .expect("pose features give a threshold");
    assert!(t > 0.0 && c["precision"].as_f64().unwrap() >= 0.95, "{c}");
    let agent = WmAgent::new(WmConfig::new(model.clone())).unwrap();
    assert_eq!(agent.stop_threshold(), Some(t));
    // A calibration of another training step is refused with the fix (in a
    // copy: models are loaded once per process).
    let copy = temp("stop-cal-stale");
    std::fs::create_dir_all(copy.join("checkpoint")).unwrap();
    for f in ["trainer.json", "weights.safetensors"] {
        std::fs::copy(
            model.join("checkpoint").join(f),
            copy.join("checkpoint").join(f),
        )
        .unwrap();
    }
    let mut stale = c.clone();
    stale["model_step"] = serde_json::json!(99);
    std::fs::write(copy.join("checkpoint/stop.json"), stale.to_string()).unwrap();
    let err = WmAgent::new(WmConfig::new(copy))
        .err()
        .expect("a stale stop.json is refused")
        .to_string();
    assert!(err.contains("calibrate-stop"), "{err}");
}

/// A 6 x 6 m walled room, empty.
fn empty_room() -> wmnav::scenes::Scene {
    use wmnav::scenes::{Bounds, Colour, Material, Scene, SceneKind, Wall};
    let mut s = Scene::new(
        "empty_room",
        SceneKind::Indoor,
        Bounds {
            min: [0.0, 0.0],
            max: [6.0, 6.0],
        },
    );
    s.materials
        .insert("paint".into(), Material::solid(Colour::rgb(170, 150, 120)));
    let w = |from: [f64; 2], to: [f64; 2]| Wall {
        from,
        to,
        thickness: 0.15,
        height: 2.5,
        material: "paint".into(),
        back_material: None,
    };
    s.walls = vec![
        w([0.0, 0.0], [6.0, 0.0]),
        w([6.0, 0.0], [6.0, 6.0]),
        w([6.0, 6.0], [0.0, 6.0]),
        w([0.0, 6.0], [0.0, 0.0]),
    ];
    s
}

/// The empty room with one near episode, chosen before any run: 1.8 m
/// ahead, 20 deg to the left, facing 30 deg left.
fn empty_room_near() -> wmnav::scenes::Scene {
    use wmnav::scenes::{Episode, Pose, Tier};
    let mut scene = empty_room();
    let (s, c) = 20f64.to_radians().sin_cos();
    scene.episodes.push(Episode {
        id: "near-00".into(),
        tier: Tier::Near,
        start: Pose::new(1.5, 2.5, 0.0),
        goal: Pose::new(1.5 + 1.8 * c, 2.5 + 1.8 * s, 30.0),
        max_steps: None,
    });
    let problems = wmnav::scenes::validate(&scene, &Default::default());
    assert!(problems.is_empty(), "{problems:?}");
    scene
}

fn run_in(scene: &wmnav::scenes::Scene, agent: &mut dyn Agent) -> wmnav::episode::EpisodeResult {
    let mut r = Renderer::new(RendererConfig::default()).unwrap();
    r.upload_scene(scene);
    let grid = wmnav::scenes::OccupancyGrid::build(scene, &Default::default());
    wmnav::episode::run_episode(
        scene,
        &grid,
        &scene.episodes[0],
        agent,
        &mut r,
        &Default::default(),
        0,
        false,
    )
    .unwrap()
    .result
}

#[test]
fn cem_with_perfect_dynamics_and_the_shipped_pose_model_reach_the_near_goal() {
    let scene = empty_room_near();
    // The wm agent's CEM and cost with a perfect predictor: it must arrive.
    let mut perfect =
        wmnav::agent::make_agent(&wmnav::agent::AgentSpec::named("cem-dynamics")).unwrap();
    let res = run_in(&scene, perfect.as_mut());
    assert!(res.success && res.collisions == 0, "{res:?}");
    assert!(
        res.steps >= 2,
        "a 1.8 m goal takes more than one step: {res:?}"
    );
    // The shipped pose-feature model in the same loop reaches it, with the
    // paper's CEM and with the ceiling suite's settings (the horizon-mean
    // cost, every search from the prior: scenes/suites/near-pose.toml).
    for (cem, goal_cost) in [
        (CemConfig::default(), wmnav_planner::GoalCost::Final),
        (
            CemConfig {
                warm_start: false,
                ..CemConfig::default()
            },
            wmnav_planner::GoalCost::Mean,
        ),
    ] {
        let mut agent = WmAgent::new(WmConfig {
            cem,
            stop: false,
            goal_cost,
            ..WmConfig::new(repo("models/pose"))
        })
        .unwrap();
        assert!(agent.privileged());
        let res = run_in(&scene, &mut agent);
        assert!(res.success && res.collisions == 0, "{goal_cost:?}: {res:?}");
        assert!(res.steps >= 2, "{res:?}");
    }
}

#[test]
fn cem_with_perfect_dynamics_and_a_rendered_image_cost_heads_for_the_near_goal() {
    let scene = empty_room_near();
    // The wm agent's cost on rendered views of where each candidate ends
    // (perfect dynamics, a real image encoder), with a small search.
    let spec = |encoder: &str| {
        let mut s = wmnav::agent::AgentSpec::named("cem-render");
        let t: toml::Table = toml::from_str(&format!(
            "encoder = {encoder:?}\ncem = {{ samples = 32, iterations = 2, elites = 4 }}"
        ))
        .unwrap();
        s.settings = t;
        s
    };
    let mut agent = wmnav::agent::make_agent(&spec("tiny-dino")).unwrap();
    assert!(agent.privileged() && agent.reads_frames());
    let res = run_in(&scene, agent.as_mut());
    assert_eq!(res.collisions, 0, "{res:?}");
    assert!(res.final_distance < 0.5 * res.geodesic_distance, "{res:?}");
    // The privileged pose encoder is not an image encoder.
    let err = wmnav::agent::check_agent(&spec("pose"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("not an image encoder"), "{err}");
    // A cost head that is not there is named.
    let mut s = spec("tiny-dino");
    s.settings.insert(
        "cost_head".into(),
        toml::Value::String("/no/such/head.safetensors".into()),
    );
    let err = wmnav::agent::make_agent(&s).err().expect("no head file");
    assert!(
        err.to_string().contains("/no/such/head.safetensors"),
        "{err}"
    );
}

#[test]
fn calibrate_error_fits_the_error_growing_with_the_turn_and_prints_the_setting() {
    let (model, data) = pose_model_and_data("error-cal", 4);
    let run = |extra: &[&str]| {
        let mut args = vec![
            "calibrate-error",
            "--model",
            model.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--horizon",
            "4",
        ];
        args.extend_from_slice(extra);
        wmnav(&args)
    };
    let o = run(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let fit: wmnav::error_calibration::ErrorFit = serde_json::from_str(
        &std::fs::read_to_string(model.join("checkpoint/error.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(fit.format, "wmnav-error/1");
    assert_eq!(fit.steps.len(), 4);
    assert!(fit.windows > 20, "{fit:?}");
    // The untrained predictor's prediction does not follow the actions, so
    // the further the recorded path turns, the further the true frame is
    // from it: a positive turn slope, a larger error on turning windows.
    let first = &fit.steps[0];
    assert!(first.turn > 0.0, "{first:?}");
    assert!(first.r2 > 0.0 && first.r2 <= 1.0, "{first:?}");
    // The printed setting is the fit's turn slopes, in the planner's format.
    let out = String::from_utf8_lossy(&o.stdout);
    let line = out.lines().last().unwrap();
    let t: toml::Table = line.parse().unwrap();
    let e: wmnav_planner::error_cost::ErrorCost = t["error_cost"].clone().try_into().unwrap();
    assert!(e.dist.is_empty(), "{line}");
    for (a, b) in e.turn.iter().zip(fit.error_cost(false).turn) {
        assert!((a - b).abs() < 1e-4, "{line}");
    }
    // A wrong flag is named with its fix.
    let o = run(&["--windows", "0"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--windows 0"), "{}", stderr(&o));
}
