//! Shared by the cross-check tests against Python reference implementations (scikit-learn,
//! yourdfpy, ROBOTIS's dynamixel-sdk, scipy), each of which includes this file with
//! `#[path = "../../../tests/support/python.rs"] mod python;`: which interpreter to run, and
//! whether it imports what a check needs.

use std::process::Command;

/// The interpreter: `$PYTHON`, else `python3`.
pub fn python() -> String {
    std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string())
}

/// Whether [`python`] imports every module of `modules` (Python names, e.g. `sklearn`). When it
/// cannot, the check is skipped with a message, or fails when `PINCH_REQUIRE_PYTHON=1` (as
/// `.ci/run` sets it), where a missing package is an error of the set-up.
pub fn python_has(modules: &[&str]) -> bool {
    let import = format!("import {}", modules.join(", "));
    let ok = Command::new(python()).args(["-c", &import]).output().is_ok_and(|o| o.status.success());
    if !ok {
        let message = format!("`{} -c '{import}'` fails (pip install -r tests/python/requirements.txt)", python());
        if std::env::var("PINCH_REQUIRE_PYTHON").as_deref() == Ok("1") {
            panic!("PINCH_REQUIRE_PYTHON=1 but {message}");
        }
        eprintln!("SKIPPED the Python cross-check: {message}");
    }
    ok
}
