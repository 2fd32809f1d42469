//! offline.md's "By the recorded motion": every row's AOE and every model's
//! rollout loss on the windows of each class of what the robot did
//! (`crate::motion::Motion`), from the per-window figures. A row that loses
//! its degrees on the edges of the motion (turns in place, backing up,
//! fast runs) and a model that predicts those edges worse than its middle
//! show here; the class's part of the row's mean AOE says how much of the
//! mean each class holds.

use crate::motion::Motion;

use super::{row_label, ModelOffline, OfflineReport};

/// Windows of each class (in `Motion::ALL`'s order), from the first row
/// whose windows have a class.
fn class_counts(rows: &[ModelOffline]) -> Option<Vec<usize>> {
    let first = rows
        .iter()
        .find(|m| m.per_window.iter().any(|w| w.motion.is_some()))?;
    Some(
        Motion::ALL
            .iter()
            .map(|&c| {
                first
                    .per_window
                    .iter()
                    .filter(|w| w.motion == Some(c))
                    .count()
            })
            .collect(),
    )
}

/// A row's mean AOE on the windows of `class` and that class's part of the
/// row's mean AOE (its summed AOE over every window with one); None when no
/// window of the class has an AOE.
pub fn class_aoe(m: &ModelOffline, class: Motion) -> Option<(f64, f64)> {
    let all: Vec<f64> = m.per_window.iter().filter_map(|w| w.errors.aoe).collect();
    let of: Vec<f64> = m
        .per_window
        .iter()
        .filter(|w| w.motion == Some(class))
        .filter_map(|w| w.errors.aoe)
        .collect();
    if of.is_empty() || all.is_empty() {
        return None;
    }
    let sum: f64 = of.iter().sum();
    Some((sum / of.len() as f64, sum / all.len() as f64))
}

/// A model's share of the copy-last rollout loss removed on the windows of
/// `class` (`1 - sum loss / sum copy-last`), with its mean loss; None when
/// no window of the class has the figures.
pub fn class_rollout(m: &ModelOffline, class: Motion) -> Option<(f64, f64)> {
    let of: Vec<(f64, f64)> = m
        .per_window
        .iter()
        .filter(|w| w.motion == Some(class))
        .filter_map(|w| w.rollout)
        .collect();
    if of.is_empty() {
        return None;
    }
    let loss: f64 = of.iter().map(|r| r.0).sum();
    let copy: f64 = of.iter().map(|r| r.1).sum();
    Some((1.0 - loss / copy.max(1e-12), loss / of.len() as f64))
}

/// The section (empty when no row's windows have a class).
pub fn motion_table(r: &OfflineReport) -> String {
    let Some(counts) = class_counts(&r.models) else {
        return String::new();
    };
    let classes: Vec<(Motion, usize)> = Motion::ALL
        .iter()
        .copied()
        .zip(counts)
        .filter(|&(_, n)| n > 0)
        .collect();
    let header: Vec<String> = classes
        .iter()
        .map(|(c, n)| format!("{} ({n})", c.name()))
        .collect();
    let rule = "|---".repeat(classes.len() + 1) + "|\n";
    let mut s = format!(
        "\n## By the recorded motion\n\nThe windows by what the robot did over the recorded plan \
         (`learn/src/motion.rs`; in brackets: windows): backing (a step backwards by more than {} m), \
         still and in place (under {} m a step; in place turns at least {} rad a step), fast (at least \
         {} m a step), turning (at least {} rad a step) and cruising (the rest). AOE: each row's mean on \
         the class's windows and (in brackets) the degrees they add to the row's mean AOE.\n\n\
         | row | {} |\n{rule}",
        crate::motion::BACK_STEP_M,
        crate::motion::STILL_STEP_M,
        crate::motion::TURN_STEP_RAD,
        crate::motion::FAST_STEP_M,
        crate::motion::TURN_STEP_RAD,
        header.join(" | "),
    );
    for m in &r.models {
        let cells: Vec<String> = classes
            .iter()
            .map(|&(c, _)| {
                class_aoe(m, c).map_or("-".into(), |(mean, part)| format!("{mean:.1} ({part:.1})"))
            })
            .collect();
        s += &format!("| {} | {} |\n", row_label(m), cells.join(" | "));
    }
    let models: Vec<&ModelOffline> = r
        .models
        .iter()
        .filter(|m| m.per_window.iter().any(|w| w.rollout.is_some()))
        .collect();
    if !models.is_empty() {
        s += &format!(
            "\nRollout loss of the recorded plan over the horizon (K = {}), each window's context built \
             as the agent builds it: the share of the copy-last loss the model removes on the class's \
             windows and (in brackets) its mean loss.\n\n| model | {} |\n{rule}",
            r.horizon,
            header.join(" | "),
        );
        for m in models {
            let cells: Vec<String> = classes
                .iter()
                .map(|&(c, _)| {
                    class_rollout(m, c).map_or("-".into(), |(gain, loss)| {
                        format!("{:.0} % ({loss:.3})", 100.0 * gain)
                    })
                })
                .collect();
            s += &format!("| {} | {} |\n", row_label(m), cells.join(" | "));
        }
    }
    s
}
