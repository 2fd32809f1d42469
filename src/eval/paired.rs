//! `wmnav compare`: two runs of the same episodes, episode by episode. Two
//! success rates on 72 episodes have Wilson intervals about 20 points wide,
//! so most changes a user makes to a model or a planner fall inside them;
//! but both runs drive the same episodes from the same seeds, and the
//! episodes only one of them reached carry the evidence. The exact McNemar
//! test (`scoring::mcnemar_exact_p`) reads those, per scene and overall.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::episode::EpisodeResult;
use crate::scoring::{mcnemar_exact_p, wilson_interval};

/// The four outcomes of the episodes both runs hold, and the test.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PairedCounts {
    /// Episodes in both runs.
    pub episodes: usize,
    /// Reached by both.
    pub both: usize,
    /// Reached by the first run only.
    pub first_only: usize,
    /// Reached by the second run only.
    pub second_only: usize,
    /// Reached by neither.
    pub neither: usize,
    /// Two-sided exact McNemar p-value of `first_only` against `second_only`.
    pub p_value: f64,
}

impl PairedCounts {
    fn add(&mut self, a: bool, b: bool) {
        self.episodes += 1;
        match (a, b) {
            (true, true) => self.both += 1,
            (true, false) => self.first_only += 1,
            (false, true) => self.second_only += 1,
            (false, false) => self.neither += 1,
        }
    }

    fn finish(&mut self) {
        self.p_value = mcnemar_exact_p(self.first_only, self.second_only);
    }

    /// Successes of the first run on the shared episodes.
    pub fn first_successes(&self) -> usize {
        self.both + self.first_only
    }

    /// Successes of the second run on the shared episodes.
    pub fn second_successes(&self) -> usize {
        self.both + self.second_only
    }
}

/// Two runs compared on the episodes they share.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairedComparison {
    /// Every shared episode.
    pub overall: PairedCounts,
    /// Per scene, in name order.
    pub per_scene: BTreeMap<String, PairedCounts>,
    /// Episodes (scene/episode seed N) only the first run holds.
    pub only_in_first: Vec<String>,
    /// Episodes only the second run holds.
    pub only_in_second: Vec<String>,
}

fn label((scene, episode, seed): &(String, String, u64)) -> String {
    format!("{scene}/{episode} seed {seed}")
}

/// Pairs the runs' episodes by (scene, episode, seed).
pub fn paired(first: &[EpisodeResult], second: &[EpisodeResult]) -> PairedComparison {
    let a: BTreeMap<_, bool> = first.iter().map(|r| (r.key(), r.success)).collect();
    let b: BTreeMap<_, bool> = second.iter().map(|r| (r.key(), r.success)).collect();
    let mut overall = PairedCounts::default();
    let mut per_scene: BTreeMap<String, PairedCounts> = BTreeMap::new();
    for (k, &sa) in &a {
        if let Some(&sb) = b.get(k) {
            overall.add(sa, sb);
            per_scene.entry(k.0.clone()).or_default().add(sa, sb);
        }
    }
    overall.finish();
    per_scene.values_mut().for_each(PairedCounts::finish);
    PairedComparison {
        overall,
        per_scene,
        only_in_first: a
            .keys()
            .filter(|k| !b.contains_key(*k))
            .map(label)
            .collect(),
        only_in_second: b
            .keys()
            .filter(|k| !a.contains_key(*k))
            .map(label)
            .collect(),
    }
}

/// A p-value as the tables print it: three decimals, "< 0.001" below.
fn p_text(p: f64) -> String {
    if p < 0.001 {
        "< 0.001".into()
    } else {
        format!("{p:.3}")
    }
}

fn rate(k: usize, n: usize) -> String {
    let (lo, hi) = wilson_interval(k, n);
    format!(
        "{k}/{n} {:.1} % [{:.1}, {:.1}]",
        100.0 * k as f64 / n.max(1) as f64,
        100.0 * lo,
        100.0 * hi
    )
}

/// The comparison as a Markdown table, the runs named `first` and `second`.
pub fn markdown(c: &PairedComparison, first: &str, second: &str) -> String {
    let mut s = format!(
        "First: `{first}`; second: `{second}`. Episodes paired by scene, episode and seed; \
         p: two-sided exact McNemar test on the episodes only one run reached.\n\n\
         | scene | episodes | both | first only | second only | neither | first | second | p |\n\
         |---|---|---|---|---|---|---|---|---|\n"
    );
    let row = |name: &str, p: &PairedCounts| {
        format!(
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            p.episodes,
            p.both,
            p.first_only,
            p.second_only,
            p.neither,
            rate(p.first_successes(), p.episodes),
            rate(p.second_successes(), p.episodes),
            p_text(p.p_value)
        )
    };
    for (scene, p) in &c.per_scene {
        s += &row(scene, p);
    }
    s += &row("**all**", &c.overall);
    let o = &c.overall;
    s += &format!(
        "\n{} episodes only the first run reached, {} only the second: {}.\n",
        o.first_only,
        o.second_only,
        if o.p_value < 0.05 {
            format!(
                "the {} run is better at the 5 % level (p {})",
                if o.second_only > o.first_only {
                    "second"
                } else {
                    "first"
                },
                match p_text(o.p_value) {
                    t if t.starts_with('<') => t,
                    t => format!("= {t}"),
                }
            )
        } else {
            format!(
                "the difference is not resolved at the 5 % level (p = {})",
                p_text(o.p_value)
            )
        }
    );
    for (which, list) in [("first", &c.only_in_first), ("second", &c.only_in_second)] {
        if !list.is_empty() {
            s += &format!(
                "\n{} episodes only in the {which} run (not compared), e.g. {}.\n",
                list.len(),
                list[0]
            );
        }
    }
    s
}
