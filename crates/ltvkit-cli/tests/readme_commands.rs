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
