//! The closed loop end to end: agents, executors, scoring, suites, sharding,
//! resuming and determinism.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use wmnav::agent::{make_agent, Agent, AgentSpec, Decision, EpisodeStart, Observation};
use wmnav::episode::{run_episode, EndReason, EpisodeResult, EpisodeSettings};
use wmnav::eval::read_results;
use wmnav::executor::ExecutorKind;
use wmnav::planner::Action;
use wmnav::renderer::{Renderer, RendererConfig};
use wmnav::scenes::{
    Bounds, Colour, Episode, Material, OccupancyGrid, Pose, Scene, SceneKind, Tier, Wall,
};

fn wmnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .args(args)
        .output()
        .expect("wmnav runs")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-loop-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn tiny_suite() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/tiny_suite.toml")
        .to_str()
        .unwrap()
        .to_string()
}

/// Two 5 x 6 m rooms joined by a 1.3 m doorway; the episode crosses it.
fn two_rooms() -> Scene {
    let mut s = Scene::new(
        "two_rooms",
        SceneKind::Indoor,
        Bounds {
            min: [0.0, 0.0],
            max: [10.0, 6.0],
        },
    );
    s.materials
        .insert("paint".into(), Material::solid(Colour::rgb(180, 160, 120)));
    let w = |from: [f64; 2], to: [f64; 2]| Wall {
        from,
        to,
        thickness: 0.15,
        height: 2.5,
        material: "paint".into(),
        back_material: None,
    };
    s.walls = vec![
        w([0.0, 0.0], [10.0, 0.0]),
        w([10.0, 0.0], [10.0, 6.0]),
        w([10.0, 6.0], [0.0, 6.0]),
        w([0.0, 6.0], [0.0, 0.0]),
        w([5.0, 0.0], [5.0, 2.275]),
        w([5.0, 3.725], [5.0, 6.0]),
    ];
    s.episodes.push(Episode {
        id: "cross".into(),
        tier: Tier::Short,
        start: Pose::new(2.5, 1.5, 90.0),
        goal: Pose::new(7.5, 4.0, 0.0),
        max_steps: None,
    });
    s
}

fn run(scene: &Scene, agent: &mut dyn Agent, executor: ExecutorKind) -> wmnav::episode::EpisodeRun {
    let mut r = Renderer::new(RendererConfig::default()).unwrap();
    r.upload_scene(scene);
    let grid = OccupancyGrid::build(scene, &Default::default());
    let settings = EpisodeSettings {
        executor,
        ..EpisodeSettings::default()
    };
    run_episode(
        scene,
        &grid,
        &scene.episodes[0],
        agent,
        &mut r,
        &settings,
        0,
        true,
    )
    .unwrap()
}

#[test]
fn oracle_succeeds_through_a_doorway() {
    let scene = two_rooms();
    assert!(wmnav::scenes::validate(&scene, &Default::default()).is_empty());
    let mut oracle = make_agent(&AgentSpec::named("oracle")).unwrap();
    let run = run(&scene, oracle.as_mut(), ExecutorKind::Guarded);
    let r = &run.result;
    assert!(r.success, "{r:?}");
    assert_eq!(r.end_reason, EndReason::Success);
    assert_eq!(r.collisions, 0);
    assert!(r.final_distance <= 0.5 && r.final_heading_error_deg <= 30.0);
    assert!(r.spl > 0.8 && r.spl <= 1.0, "SPL {}", r.spl);
    assert!(r.privileged);
    // Frames: one per step plus the final one; the trajectory starts at the start.
    assert_eq!(run.frames.len(), r.steps as usize + 1);
    assert_eq!(run.trajectory[0].xy(), [2.5, 1.5]);
}

/// Drives straight ahead at full speed, whatever it sees.
struct Rammer;

impl Agent for Rammer {
    fn name(&self) -> String {
        "rammer".into()
    }
    fn reset(&mut self, _: &EpisodeStart<'_>) {}
    fn act(&mut self, obs: &Observation<'_>) -> Decision {
        assert!(
            obs.state.is_none(),
            "a non-privileged agent saw the true state"
        );
        Decision::Plan(vec![Action::new(0.5, 0.0, 0.0)])
    }
}

#[test]
fn driving_into_a_wall_collides_and_fails() {
    let scene = two_rooms();
    // Facing north from (2.5, 1.5): the north wall is 4.4 m ahead.
    let run = run(&scene, &mut Rammer, ExecutorKind::Direct);
    let r = &run.result;
    assert_eq!(r.end_reason, EndReason::Collision, "{r:?}");
    assert!(!r.success && r.spl == 0.0);
    assert_eq!(r.collisions, 1);
    assert_eq!(
        run.steps.last().unwrap().touched,
        vec!["walls[2]".to_string()]
    );
    assert!(!run.collision_points.is_empty());
}

#[test]
fn the_guarded_executor_stops_short_of_the_wall() {
    let scene = two_rooms();
    let run = run(&scene, &mut Rammer, ExecutorKind::Guarded);
    let r = &run.result;
    assert_eq!(r.end_reason, EndReason::StepLimit, "{r:?}");
    assert_eq!(r.collisions, 0);
    assert!(r.blocked_steps > 10, "{r:?}");
    // It got close before refusing: fallbacks shortened the last moves.
    let y = run.trajectory.last().unwrap().y;
    assert!(y > 4.6 && y < 5.43, "stopped at y = {y}");
    assert!(run
        .steps
        .iter()
        .any(|s| s.fraction > 0.0 && s.fraction < 1.0));
}

fn results_of(dir: &Path) -> Vec<EpisodeResult> {
    let mut rs: Vec<EpisodeResult> = read_results(&dir.join("results.jsonl"))
        .unwrap()
        .iter()
        .map(|r| r.without_timing())
        .collect();
    rs.sort_by_key(|r| r.key());
    rs
}

#[test]
fn same_suite_and_seed_give_identical_results() {
    let (a, b) = (temp("det-a"), temp("det-b"));
    for d in [&a, &b] {
        let out = wmnav(&[
            "eval",
            "--suite",
            &tiny_suite(),
            "--jobs",
            "2",
            "--no-pictures",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let ra = results_of(&a);
    assert_eq!(ra.len(), 4);
    assert_eq!(ra, results_of(&b));
    assert!(
        a.join("report.md").exists()
            && a.join("report.json").exists()
            && a.join("success_rate.svg").exists()
    );
}

#[test]
fn sharded_runs_merged_equal_the_unsharded_run() {
    let (full, s1, s2, merged) = (temp("full"), temp("s1"), temp("s2"), temp("merged"));
    let eval = |out: &Path, shard: &str| {
        let o = wmnav(&[
            "eval",
            "--suite",
            &tiny_suite(),
            "--shard",
            shard,
            "--jobs",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    eval(&full, "1/1");
    eval(&s1, "1/2");
    eval(&s2, "2/2");
    assert_eq!(results_of(&s1).len(), 2);
    // A merge of one shard names what is missing.
    let o = wmnav(&[
        "merge",
        s1.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("2 of 4 episodes are missing"));
    // Twice the same shard is refused as duplicates.
    let o = wmnav(&[
        "merge",
        s1.to_str().unwrap(),
        s1.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("is in both"));
    let o = wmnav(&[
        "merge",
        s1.to_str().unwrap(),
        s2.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(results_of(&merged), results_of(&full));
    let report = |d: &Path| std::fs::read_to_string(d.join("report.json")).unwrap();
    let strip = |s: String| s.replace("\"shard\": \"1/1\"", "");
    assert_eq!(strip(report(&merged)), strip(report(&full)));
    // Pictures of both shards were carried over.
    assert!(merged.join("episodes/park/long-00-s0/map.png").exists());
    assert!(merged
        .join("episodes/apartment/short-00-s0/frames.png")
        .exists());
}

#[test]
fn an_interrupted_run_resumes_without_loss_or_duplicates() {
    let (full, cut) = (temp("resume-full"), temp("resume-cut"));
    for d in [&full, &cut] {
        let o = wmnav(&[
            "eval",
            "--suite",
            &tiny_suite(),
            "--no-pictures",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(o.status.success());
    }
    // Keep two finished lines and half of the third, as a kill mid-write would.
    let path = cut.join("results.jsonl");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let torn = format!(
        "{}\n{}\n{}",
        lines[0],
        lines[1],
        &lines[2][..lines[2].len() / 2]
    );
    std::fs::write(&path, torn).unwrap();
    let o = wmnav(&[
        "eval",
        "--suite",
        &tiny_suite(),
        "--no-pictures",
        "--out",
        cut.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let after = std::fs::read_to_string(&path).unwrap();
    assert_eq!(after.lines().count(), 4);
    assert!(
        after.starts_with(&format!("{}\n{}\n", lines[0], lines[1])),
        "finished lines were rewritten"
    );
    assert_eq!(results_of(&cut), results_of(&full));
    // A finished run reruns nothing and changes nothing.
    let o = wmnav(&[
        "eval",
        "--suite",
        &tiny_suite(),
        "--no-pictures",
        "--out",
        cut.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), after);
}

#[test]
fn bad_input_exits_2_and_keeps_results() {
    let out = temp("bad");
    let o = wmnav(&[
        "eval",
        "--suite",
        &tiny_suite(),
        "--shard",
        "3/2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("write I/N"));
    let o = wmnav(&[
        "eval",
        "--suite",
        &tiny_suite(),
        "--agent",
        "nobody",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("unknown agent \"nobody\": use one of oracle, random"));
    let o = wmnav(&[
        "eval",
        "--suite",
        "/no/such/suite.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    // A malformed suite names the line and column.
    let d = temp("bad-suite");
    std::fs::create_dir_all(&d).unwrap();
    let bad = d.join("s.toml");
    let text = std::fs::read_to_string(tiny_suite())
        .unwrap()
        .replace("executor = \"guarded\"", "executr = \"guarded\"");
    std::fs::write(
        &bad,
        text.replace(
            "../../scenes",
            &format!("{}/scenes", env!("CARGO_MANIFEST_DIR")),
        ),
    )
    .unwrap();
    let o = wmnav(&[
        "eval",
        "--suite",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("s.toml:4:1: unknown field `executr`"), "{err}");
    // A run folder of another agent is refused, and its results are kept.
    let o = wmnav(&[
        "eval",
        "--suite",
        &tiny_suite(),
        "--no-pictures",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let before = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    let o = wmnav(&[
        "eval",
        "--suite",
        &tiny_suite(),
        "--agent",
        "random",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("holds results of other inputs") && err.contains("the agent or its settings"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("results.jsonl")).unwrap(),
        before
    );
    // Unknown episode for `wmnav episode`.
    let scene = format!("{}/scenes/library/park.toml", env!("CARGO_MANIFEST_DIR"));
    let o = wmnav(&[
        "episode",
        "--scene",
        &scene,
        "--episode",
        "nope",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn episode_command_writes_pictures_gif_and_log() {
    let out = temp("episode");
    let scene = format!(
        "{}/scenes/library/apartment.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let o = wmnav(&[
        "episode",
        "--scene",
        &scene,
        "--episode",
        "short-01",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "map.png",
        "frames.png",
        "goal.png",
        "episode.gif",
        "steps.jsonl",
        "result.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let result: EpisodeResult =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    let steps = std::fs::read_to_string(out.join("steps.jsonl"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(steps, result.steps as usize);
    let gif = std::fs::read(out.join("episode.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");
}

#[test]
fn the_guarded_executor_keeps_the_random_agent_off_obstacles() {
    // The random agent drives into things all the time; the guard must refuse every such step.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/library/apartment.toml");
    let scene = wmnav::scenes::load_scene(&path, &Default::default()).unwrap();
    let mut r = Renderer::new(RendererConfig::default()).unwrap();
    r.upload_scene(&scene);
    let grid = OccupancyGrid::build(&scene, &Default::default());
    let (mut blocked, mut direct_collisions) = (0, 0);
    for (i, e) in scene.episodes.iter().enumerate() {
        let mut agent = make_agent(&AgentSpec::named("random")).unwrap();
        for executor in [ExecutorKind::Guarded, ExecutorKind::Direct] {
            let settings = EpisodeSettings {
                executor,
                ..EpisodeSettings::default()
            };
            let res = run_episode(
                &scene,
                &grid,
                e,
                agent.as_mut(),
                &mut r,
                &settings,
                i as u64,
                false,
            )
            .unwrap()
            .result;
            match executor {
                ExecutorKind::Guarded => {
                    assert_eq!(res.collisions, 0, "{}: {res:?}", e.id);
                    blocked += res.blocked_steps;
                }
                ExecutorKind::Direct => direct_collisions += res.collisions,
            }
        }
    }
    // It had to intervene, and without it the same agent collides: otherwise this test would prove nothing.
    assert!(blocked > 20, "only {blocked} blocked steps");
    assert!(direct_collisions > 0);
}

/// A user measure (Habitat-Lab style) runs with every episode of a suite
/// and its value lands in results.jsonl; a run without measures writes no
/// `measures` key, so the results format is unchanged for it.
#[test]
fn user_measures_run_with_every_episode_and_land_in_the_results() {
    use wmnav::episode::{Measure, MeasureStart, StepOutcome};
    use wmnav::eval::{evaluate_measured, EvalOptions};
    use wmnav::suite::Suite;

    #[derive(Default)]
    struct Driven {
        steps: u32,
        metres: f64,
        started: bool,
    }
    impl Measure for Driven {
        fn name(&self) -> String {
            "driven_m".into()
        }
        fn reset(&mut self, start: &MeasureStart<'_>) {
            *self = Driven::default();
            self.started = start.episode.id.starts_with("near");
        }
        fn update(&mut self, step: &StepOutcome<'_>) {
            assert!(self.started, "reset before the first step");
            self.steps += 1;
            self.metres += step.driven;
        }
        fn value(&self) -> f64 {
            self.metres
        }
    }
    struct StepsSeen(u32);
    impl Measure for StepsSeen {
        fn name(&self) -> String {
            "steps_seen".into()
        }
        fn reset(&mut self, _: &MeasureStart<'_>) {
            self.0 = 0;
        }
        fn update(&mut self, _: &StepOutcome<'_>) {
            self.0 += 1;
        }
        fn value(&self) -> f64 {
            f64::from(self.0)
        }
    }

    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let suite = Suite::load(&root.join("scenes/suites/near.toml")).unwrap();
    let opts = |out: PathBuf| EvalOptions {
        agent: AgentSpec::named("oracle"),
        shard: "1/24".parse().unwrap(),
        jobs: 1,
        batch: 2,
        out,
        pictures: false,
        progress: false,
        rerun_stale: false,
    };
    let out = temp("measures");
    let make = || Ok(make_agent(&AgentSpec::named("oracle"))?);
    let run = evaluate_measured(&suite, &opts(out.clone()), &make, &|| {
        vec![
            Box::new(Driven::default()) as Box<dyn Measure>,
            Box::new(StepsSeen(7)),
        ]
    })
    .unwrap();
    assert!(!run.results.is_empty());
    for r in &run.results {
        assert_eq!(r.measures["steps_seen"], f64::from(r.steps), "{r:?}");
        assert!(
            (r.measures["driven_m"] - r.path_length).abs() < 1e-9,
            "{r:?}"
        );
        assert!(
            r.path_length > 0.5,
            "the oracle drives to near goals: {r:?}"
        );
    }
    let written = read_results(&out.join("results.jsonl")).unwrap();
    assert_eq!(written[0].measures, run.results[0].measures);
    let plain = temp("measures-none");
    wmnav::eval::evaluate(&suite, &opts(plain.clone())).unwrap();
    let text = std::fs::read_to_string(plain.join("results.jsonl")).unwrap();
    assert!(!text.contains("\"measures\""), "{text}");
    std::fs::remove_dir_all(out).ok();
    std::fs::remove_dir_all(plain).ok();
}

/// `wmnav compare`: two real runs of the tiny suite, paired episode by
/// episode; the counts agree with each run's own results and a run against
/// itself has no discordant episode.
#[test]
fn compare_pairs_two_runs_episode_by_episode() {
    let (a, b) = (temp("cmp-oracle"), temp("cmp-random"));
    for (d, agent) in [(&a, "oracle"), (&b, "random")] {
        let o = wmnav(&[
            "eval",
            "--suite",
            &tiny_suite(),
            "--agent",
            agent,
            "--no-pictures",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let json = temp("cmp-json").with_extension("json");
    let o = wmnav(&[
        "compare",
        a.to_str().unwrap(),
        b.join("results.jsonl").to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("McNemar"));
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let o = &c["overall"];
    let (ra, rb) = (results_of(&a), results_of(&b));
    let wins = |rs: &[EpisodeResult]| rs.iter().filter(|r| r.success).count() as u64;
    assert_eq!(o["episodes"].as_u64(), Some(ra.len() as u64));
    assert_eq!(
        o["both"].as_u64().unwrap() + o["first_only"].as_u64().unwrap(),
        wins(&ra)
    );
    assert_eq!(
        o["both"].as_u64().unwrap() + o["second_only"].as_u64().unwrap(),
        wins(&rb)
    );
    let only_a = ra
        .iter()
        .zip(&rb)
        .filter(|(x, y)| x.success && !y.success)
        .count() as u64;
    assert_eq!(o["first_only"].as_u64(), Some(only_a));
    let p = o["p_value"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&p), "{p}");
    // A run against itself: nothing discordant, p = 1.
    let o = wmnav(&[
        "compare",
        a.to_str().unwrap(),
        a.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(c["overall"]["first_only"], 0);
    assert_eq!(c["overall"]["second_only"], 0);
    assert_eq!(c["overall"]["p_value"], 1.0);
    // A folder with no results is named, exit 2.
    let o = wmnav(&["compare", a.to_str().unwrap(), "/nonexistent/wmnav-cmp"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/wmnav-cmp"));
}
