//! The bad-input corpus: every file in tests/bad_cases/ must make `splat check`
//! exit 2 with a message that names the field, and never panic.

use std::path::Path;
use std::process::Command;

fn splat() -> Command {
    Command::new(env!("CARGO_BIN_EXE_splat"))
}

fn expected_message(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .next()
        .and_then(|l| l.strip_prefix("# expect: "))
        .unwrap_or_else(|| {
            panic!(
                "{}: first line must be '# expect: <message part>'",
                path.display()
            )
        })
        .to_string()
}

#[test]
fn every_bad_case_exits_2_naming_the_field() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad_cases");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    let mut failures = Vec::new();
    for f in &files {
        let expect = expected_message(f);
        let out = splat().arg("check").arg(f).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let ok = out.status.code() == Some(2)
            && stderr.contains(&expect)
            && !stderr.contains("panicked");
        println!(
            "{:<40} exit {:?}  {}",
            f.file_name().unwrap().to_string_lossy(),
            out.status.code(),
            stderr.trim()
        );
        if !ok {
            failures.push(format!(
                "{}: expected exit 2 with '{expect}', got {:?}: {stderr}",
                f.display(),
                out.status.code()
            ));
        }
    }
    println!(
        "bad-input corpus: {} cases, {} failures",
        files.len(),
        failures.len()
    );
    assert!(files.len() >= 36, "corpus shrank to {}", files.len());
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn malformed_set_override_exits_2() {
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/seed/fe_fe_single_500.toml");
    let out = splat()
        .arg("check")
        .arg(&case)
        .args(["--set", "particle.velocity"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stderr}");
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr.contains("KEY=VALUE"));
    let out = splat()
        .arg("check")
        .arg(&case)
        .args(["--set", "particle.velocity=-3"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stderr}");
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr.contains("particle.velocity"));
}

#[test]
fn missing_case_file_exits_2() {
    let out = splat()
        .args(["check", "no/such/case.toml"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stderr}");
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr.contains("no/such/case.toml") && stderr.contains("cannot read"));
}

#[test]
fn unknown_subcommand_and_bad_threads_exit_2() {
    let out = splat().args(["frobnicate"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = splat().args(["run", "--threads", "0"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stderr}");
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr.contains("--threads"));
}
