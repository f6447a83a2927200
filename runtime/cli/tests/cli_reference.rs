//! The command-line reference of the user guide, `docs/src/reference/cli.md`, is the binary's own
//! `--help` of every subcommand, so it cannot drift from the code: this test renders it and fails
//! when the file differs, naming the command that rewrites it:
//!
//!     WINDMPC_BLESS=1 cargo test --release -p windmpc --test cli_reference
//!
//! Rendered from the default build (the simulator's subcommands included) and the default model
//! file; other builds skip the comparison.
use std::path::PathBuf;
use std::process::Command;

const BLESS: &str = "WINDMPC_BLESS=1 cargo test --release -p windmpc --test cli_reference";

/// `windmpc ARGS... --help`, as the user sees it.
fn help(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_windmpc")).args(args).arg("--help").output().unwrap();
    assert!(out.status.success(), "windmpc {} --help failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// The subcommands a help text lists under `Commands:` (without `help`).
fn subcommands(help: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut inside = false;
    for line in help.lines() {
        if line.trim_end() == "Commands:" {
            inside = true;
            continue;
        }
        if inside {
            if !line.starts_with("  ") {
                break;
            }
            // A name at two spaces' indent; a wrapped description is indented further.
            if line.starts_with("   ") {
                continue;
            }
            if let Some(name) = line.split_whitespace().next()
                && name != "help"
            {
                out.push(name.to_string());
            }
        }
    }
    out
}

/// The reference page: every command's help, depth first.
fn render() -> String {
    let mut page = String::from(
        "# The command line\n\n\
         Every subcommand's `--help`, as the binary prints it (the default build, with the \
         simulator). This page is generated: `runtime/cli/tests/cli_reference.rs` fails when it \
         differs from the binary, and\n\n    ",
    );
    page.push_str(BLESS);
    page.push_str(
        "\n\nrewrites it. The lean onboard build (`--no-default-features`) has `solve`, `bench`, \
         `pitot` and `fly` only.\n",
    );
    let mut stack = vec![Vec::<String>::new()];
    while let Some(path) = stack.pop() {
        let args: Vec<&str> = path.iter().map(String::as_str).collect();
        let text = help(&args);
        let title = std::iter::once("windmpc").chain(args.iter().copied()).collect::<Vec<_>>().join(" ");
        page.push_str(&format!("\n## {title}\n\n```text\n{}\n```\n", text.trim_end()));
        for sub in subcommands(&text).into_iter().rev() {
            let mut next = path.clone();
            next.push(sub);
            stack.push(next);
        }
    }
    page
}

#[test]
fn the_reference_is_the_binarys_help() {
    if !mpc_generated::generated::MODEL_PATH.ends_with("models/s500.toml") {
        eprintln!("skipped: the reference is rendered from models/s500.toml's build");
        return;
    }
    let page = render();
    assert!(page.contains("## windmpc sim merge"), "nested subcommands not found:\n{page}");
    assert!(page.contains("## windmpc fly\n"), "fly not found");
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/src/reference/cli.md");
    if std::env::var_os("WINDMPC_BLESS").is_some() {
        std::fs::write(&file, &page).unwrap();
        return;
    }
    let on_disk = std::fs::read_to_string(&file).unwrap_or_default();
    if on_disk != page {
        let line = on_disk.lines().zip(page.lines()).position(|(a, b)| a != b).map_or(0, |i| i + 1);
        panic!(
            "{} is stale (first difference at line {line}): a subcommand's --help changed. Regenerate it with\n    {BLESS}",
            file.display()
        );
    }
}
