//! The README's first screen names the test command, and `.ci/run` runs exactly it.

#[test]
fn ci_runs_the_readme_test_command() {
    let readme = include_str!("../../../README.md");
    let ci = include_str!("../../../.ci/run");
    let block = readme
        .split("```sh\n")
        .nth(1)
        .unwrap()
        .split("```")
        .next()
        .unwrap();
    let command = block
        .lines()
        .find(|l| l.starts_with("cargo test"))
        .expect("the README's first code block has the test command");
    assert!(command.contains("pytest"), "{command}");
    assert_eq!(ci.lines().filter(|l| *l == command).count(), 1, "{command}");
    assert_eq!(
        ci.trim_end().lines().last(),
        Some(command),
        "the test command ends .ci/run"
    );
}

/// `.ci/run` changes nothing outside the checkout: every Python package goes into its own
/// virtual environment under `target/`.
#[test]
fn ci_installs_python_packages_only_into_its_own_environment() {
    let ci = include_str!("../../../.ci/run");
    assert!(ci.contains("venv=\"target/ci-venv\""), "{ci}");
    let installs: Vec<&str> = ci.lines().filter(|l| l.contains("pip install")).collect();
    assert!(!installs.is_empty());
    for line in installs {
        assert!(
            line.trim_start()
                .starts_with("\"$venv/bin/python3\" -m pip install"),
            "{line}"
        );
    }
}
