//! One exit-code policy for every command (README): bad input, a missing
//! file or a file that cannot be written exits 2 with one `error:` line
//! naming the file or the flag, and each cause said once.

use std::process::Command;

#[test]
fn every_command_exits_2_on_bad_input_with_one_clear_line() {
    let n = "/nonexistent/wmnav-x";
    let scene = format!("{n}.toml");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["scene".into(), "check".into(), scene.clone()], n),
        (vec!["scene".into(), "info".into(), scene.clone()], n),
        (
            "scene gen --kind moon --seed 1 -o /tmp/wmnav-x.toml"
                .split(' ')
                .map(String::from)
                .collect(),
            "moon",
        ),
        (
            vec![
                "scene".into(),
                "episodes".into(),
                scene.clone(),
                "--short".into(),
                "1".into(),
            ],
            n,
        ),
        (vec!["demo".into(), "--model".into(), n.into()], n),
        (
            vec![
                "eval".into(),
                "--suite".into(),
                scene.clone(),
                "--out".into(),
                "/tmp/wmnav-x-e".into(),
            ],
            n,
        ),
        (
            vec![
                "merge".into(),
                n.into(),
                "--out".into(),
                "/tmp/wmnav-x-m".into(),
            ],
            n,
        ),
        (
            vec![
                "regress".into(),
                "--suite".into(),
                scene.clone(),
                "--baseline".into(),
                format!("{n}.json"),
            ],
            n,
        ),
        (
            vec![
                "episode".into(),
                "--scene".into(),
                scene.clone(),
                "--episode".into(),
                "a".into(),
                "--out".into(),
                "/tmp/wmnav-x-ep".into(),
            ],
            n,
        ),
        (
            "record --scenes 0 --out /tmp/wmnav-x-r"
                .split(' ')
                .map(String::from)
                .collect(),
            "--scenes",
        ),
        (
            vec![
                "encode".into(),
                "--encoder".into(),
                "pixels".into(),
                "--data".into(),
                n.into(),
            ],
            n,
        ),
        (
            vec![
                "pretrain-encoder".into(),
                "--data".into(),
                n.into(),
                "--out".into(),
                "/tmp/wmnav-x-p".into(),
            ],
            n,
        ),
        (
            vec![
                "train-reach-encoder".into(),
                "--data".into(),
                n.into(),
                "--out".into(),
                "/tmp/wmnav-x-q".into(),
            ],
            n,
        ),
        (
            vec![
                "encoder-probe".into(),
                "--data".into(),
                n.into(),
                "--encoder".into(),
                "pixels".into(),
            ],
            n,
        ),
        (
            vec![
                "train".into(),
                "--recipe".into(),
                "base".into(),
                "--data".into(),
                n.into(),
                "--encoder".into(),
                "pixels".into(),
                "--out".into(),
                "/tmp/wmnav-x-t".into(),
            ],
            n,
        ),
        (
            vec![
                "calibrate-stop".into(),
                "--model".into(),
                n.into(),
                "--data".into(),
                n.into(),
            ],
            n,
        ),
        (
            vec![
                "offline-eval".into(),
                "--model".into(),
                n.into(),
                "--data".into(),
                n.into(),
                "--out".into(),
                "/tmp/wmnav-x-o".into(),
            ],
            n,
        ),
        (
            vec![
                "table1".into(),
                "--runs".into(),
                n.into(),
                "--data".into(),
                n.into(),
                "--suite".into(),
                scene.clone(),
                "--out".into(),
                "/tmp/wmnav-x-tb".into(),
            ],
            n,
        ),
        (
            vec![
                "render".into(),
                scene.clone(),
                "--pose".into(),
                "1,1,0".into(),
                "-o".into(),
                "/tmp/wmnav-x.png".into(),
            ],
            n,
        ),
        (
            "bench plan --plans 0"
                .split(' ')
                .map(String::from)
                .collect(),
            "--plans",
        ),
        (
            vec![
                "bench".into(),
                "episode".into(),
                "--suite".into(),
                scene.clone(),
            ],
            n,
        ),
        (
            "bench render --frames 0"
                .split(' ')
                .map(String::from)
                .collect(),
            "--frames",
        ),
        (
            "bench sim --steps 0".split(' ').map(String::from).collect(),
            "--steps",
        ),
        (
            "bench train --steps 0"
                .split(' ')
                .map(String::from)
                .collect(),
            "--steps",
        ),
        (
            "eval --nope".split(' ').map(String::from).collect(),
            "--nope",
        ),
        (
            "train --recipe base --data /nonexistent/wmnav-x --encoder pixels --balance-motion 2 --out /tmp/wmnav-x-bm"
                .split(' ')
                .map(String::from)
                .collect(),
            "--balance-motion 2",
        ),
    ];
    for (args, fragment) in cases {
        let o = Command::new(env!("CARGO_BIN_EXE_wmnav"))
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "wmnav {}: {err}", args.join(" "));
        // `scene check` reports each file on its own line, the others one `error:` line.
        let line = err
            .lines()
            .find(|l| l.starts_with("error:") || (args[0] == "scene" && args[1] == "check"))
            .unwrap_or_else(|| panic!("wmnav {}: no error line in {err}", args.join(" ")));
        assert!(line.contains(fragment), "wmnav {}: {line}", args.join(" "));
        // An OS error is said once, not repeated by the error chain.
        assert!(
            line.matches("os error").count() <= 1,
            "wmnav {}: {line}",
            args.join(" ")
        );
    }
}
