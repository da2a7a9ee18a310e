//! The run statistics against scipy's: Wilson intervals and exact McNemar p-values over a grid
//! of cases. Runs `tests/python/binomial_scipy.py`; skips with a message when Python or scipy is
//! missing, unless `PINCH_REQUIRE_PYTHON=1`, where it fails.

use pinch_pipeline::stats::{Proportion, mcnemar_exact_p};
use serde_json::{Value, json};
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

#[path = "../../../tests/support/python.rs"]
mod python;
use python::{python, python_has};

fn scipy(cases: &Value) -> Vec<Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/binomial_scipy.py");
    let mut child = Command::new(python())
        .arg(&script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python starts");
    child.stdin.take().expect("piped").write_all(cases.to_string().as_bytes()).expect("cases written");
    let output = child.wait_with_output().expect("python ran");
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    serde_json::from_slice(&output.stdout).expect("scipy's answer is JSON")
}

#[test]
fn wilson_intervals_and_mcnemar_p_values_equal_scipys() {
    if !python_has(&["scipy.stats"]) {
        return;
    }
    let proportions: Vec<(usize, usize, f64)> = [1usize, 7, 60, 225]
        .iter()
        .flat_map(|&n| [0, 1, n / 3, n - 1, n].map(move |k| (k, n)))
        .flat_map(|(k, n)| [0.9, 0.95, 0.99].map(move |c| (k, n, c)))
        .collect();
    let discordant: Vec<(usize, usize)> = vec![(0, 0), (0, 1), (3, 3), (2, 9), (17, 5), (40, 61), (0, 30)];
    let cases: Vec<Value> = proportions
        .iter()
        .map(|&(k, n, c)| json!({"successes": k, "trials": n, "confidence": c}))
        .chain(discordant.iter().map(|&(b, c)| json!({"b": b, "c": c})))
        .collect();
    let answers = scipy(&Value::Array(cases));
    for (&(k, n, c), answer) in proportions.iter().zip(&answers) {
        let ours = Proportion::new(k, n).wilson_interval(c);
        let (low, high) = (answer[0].as_f64().unwrap(), answer[1].as_f64().unwrap());
        assert!(
            (ours.low - low).abs() < 1e-9 && (ours.high - high).abs() < 1e-9,
            "{k}/{n} at {c}: {ours:?} against scipy's [{low}, {high}]"
        );
    }
    for (&(b, c), answer) in discordant.iter().zip(&answers[proportions.len()..]) {
        let theirs = answer.as_f64().unwrap();
        assert!(
            (mcnemar_exact_p(b, c) - theirs).abs() < 1e-9,
            "McNemar {b}/{c}: {} against scipy's {theirs}",
            mcnemar_exact_p(b, c)
        );
    }
}
