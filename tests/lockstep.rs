//! Lockstep evaluation: an episode's result does not depend on how many
//! episodes run beside it (`--batch`), for an agent that batches (the `wm`
//! agent with the shipped model, all candidates of all episodes in one
//! rollout) and for agents on the default loop (oracle, random).

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wmnav-lockstep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A suite of near episodes of the office for `agent` (`settings` inline TOML).
fn suite(dir: &Path, agent: &str, settings: &str, episodes: &[&str]) -> PathBuf {
    let office = root().join("scenes/library/office.toml");
    let list: Vec<String> = episodes.iter().map(|e| format!("{e:?}")).collect();
    let text = format!(
        "format = \"wmnav-suite/1\"\nname = \"lockstep\"\nexecutor = \"guarded\"\nseeds = [0]\n\n\
         [agent]\nname = \"{agent}\"\nsettings = {settings}\n\n\
         [[scenes]]\nfile = {office:?}\nepisodes = [{}]\n",
        list.join(", ")
    );
    let p = dir.join(format!("{agent}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// `wmnav eval` with `--batch batch`; the results without their clocks, in suite order.
fn eval(suite: &Path, out: &Path, batch: usize, jobs: usize) -> Vec<serde_json::Value> {
    let o = Command::new(env!("CARGO_BIN_EXE_wmnav"))
        .current_dir(root())
        .args(["eval", "--suite"])
        .arg(suite)
        .args([
            "--batch",
            &batch.to_string(),
            "--jobs",
            &jobs.to_string(),
            "--no-pictures",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    let mut rows: Vec<serde_json::Value> = text
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            for k in ["wall_time_s", "render_s", "agent_s", "physics_s"] {
                v.as_object_mut().unwrap().remove(k);
            }
            v
        })
        .collect();
    rows.sort_by_key(|r| r["episode"].as_str().unwrap().to_string());
    rows
}

#[test]
fn the_world_model_agent_gives_the_same_results_alone_and_in_a_batch() {
    let dir = temp("wm");
    let model = root().join("models/default");
    let s = suite(
        &dir,
        "wm",
        // A small search: the property does not depend on the budget, and
        // a test binary should stay short on a slow laptop.
        &format!(
            "{{ model = {:?}, cem = {{ samples = 32, iterations = 2 }} }}",
            model.to_str().unwrap()
        ),
        &["near-07", "near-09", "near-04"],
    );
    let alone = eval(&s, &dir.join("b1"), 1, 1);
    let together = eval(&s, &dir.join("b3"), 3, 1);
    // Two at a time: the third joins when the first ends.
    let joined = eval(&s, &dir.join("b2"), 2, 1);
    assert_eq!(alone.len(), 3);
    assert_eq!(alone, together);
    assert_eq!(alone, joined);
    // The episodes differ (the batch did not hand one episode's plans to another).
    assert_ne!(alone[0]["path_length"], alone[1]["path_length"]);
    assert_ne!(alone[1]["path_length"], alone[2]["path_length"]);
}

#[test]
fn agents_on_the_default_batch_loop_give_the_same_results_in_any_batch_and_worker_count() {
    let dir = temp("loop");
    let eps = ["near-00", "near-01", "near-02", "near-03", "near-05"];
    for agent in ["oracle", "random"] {
        let s = suite(&dir, agent, "{}", &eps);
        let one = eval(&s, &dir.join(format!("{agent}-1")), 1, 1);
        let four = eval(&s, &dir.join(format!("{agent}-4")), 4, 2);
        assert_eq!(one.len(), eps.len());
        assert_eq!(one, four, "{agent}");
    }
}

/// With `execute_steps`, episodes in one batch plan on different steps
/// (some hand on the rest of a plan while others search): each result is
/// still the one it gets alone.
#[test]
fn committed_plans_give_the_same_results_alone_and_in_a_batch() {
    let dir = temp("wm-commit");
    let model = root().join("models/default");
    let s = suite(
        &dir,
        "wm",
        &format!(
            "{{ model = {:?}, execute_steps = 3 }}",
            model.to_str().unwrap()
        ),
        &["near-07", "near-09", "near-04"],
    );
    let alone = eval(&s, &dir.join("b1"), 1, 1);
    // Two at a time: the third joins when the first ends, out of step with
    // the one still running.
    let joined = eval(&s, &dir.join("b2"), 2, 1);
    assert_eq!(alone.len(), 3);
    assert_eq!(alone, joined);
}
