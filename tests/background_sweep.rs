//! `validation/les-sweep-background.sh --park`, run in a scratch git
//! repository that holds a copy of the script: it commits the checkpoints of
//! the cases in progress (ignored files, so that a fresh clone resumes them),
//! says when there is nothing new, and commits nothing else.

use std::path::Path;
use std::process::{Command, Output};

fn git(repo: &Path, args: &[&str]) -> Output {
    let o = Command::new("git")
        .arg("-C")
        .arg(repo)
        .args(args)
        .env("GIT_AUTHOR_NAME", "test")
        .env("GIT_AUTHOR_EMAIL", "test@example.org")
        .env("GIT_COMMITTER_NAME", "test")
        .env("GIT_COMMITTER_EMAIL", "test@example.org")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "git {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn park(repo: &Path) -> Output {
    Command::new("bash")
        .arg(repo.join("validation/les-sweep-background.sh"))
        .arg("--park")
        .env("GIT_AUTHOR_NAME", "test")
        .env("GIT_AUTHOR_EMAIL", "test@example.org")
        .env("GIT_COMMITTER_NAME", "test")
        .env("GIT_COMMITTER_EMAIL", "test@example.org")
        .env_remove("OUT")
        .output()
        .unwrap()
}

/// The script and the repository's .gitignore, copied into `repo`.
fn copy_script(repo: &Path) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::create_dir_all(repo.join("validation")).unwrap();
    std::fs::copy(
        root.join("validation/les-sweep-background.sh"),
        repo.join("validation/les-sweep-background.sh"),
    )
    .unwrap();
    std::fs::copy(root.join(".gitignore"), repo.join(".gitignore")).unwrap();
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn parking_commits_the_checkpoints_in_progress_and_only_them() {
    let dir = tempfile::tempdir().unwrap();
    let repo = dir.path();
    copy_script(repo);
    let cases = repo.join("data/les-sweep/cases");
    std::fs::create_dir_all(&cases).unwrap();
    std::fs::write(cases.join("c0000.csv"), "case\nc0000\n").unwrap();
    git(repo, &["init", "-q"]);
    git(repo, &["add", "."]);
    git(repo, &["commit", "-q", "-m", "start"]);
    // Nothing in progress.
    let o = park(repo);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("no checkpoint to park"), "{}", text(&o));
    // Two cases in progress (ignored files), and an unrelated change that
    // parking must leave alone.
    std::fs::write(cases.join("c0001.checkpoint.bin"), [1u8; 64]).unwrap();
    std::fs::write(cases.join("c0002.checkpoint.bin"), [2u8; 64]).unwrap();
    std::fs::write(repo.join("notes.txt"), "not part of it\n").unwrap();
    let status = git(repo, &["status", "--porcelain"]);
    assert!(
        !String::from_utf8_lossy(&status.stdout).contains("checkpoint"),
        "checkpoints are ignored until parked"
    );
    let o = park(repo);
    assert!(o.status.success(), "{}", text(&o));
    let files = git(repo, &["show", "--name-status", "--format=%s", "HEAD"]);
    let shown = String::from_utf8_lossy(&files.stdout);
    assert!(shown.contains("park checkpoints"), "{shown}");
    assert!(
        shown.contains("A\tdata/les-sweep/cases/c0001.checkpoint.bin"),
        "{shown}"
    );
    assert!(
        shown.contains("A\tdata/les-sweep/cases/c0002.checkpoint.bin"),
        "{shown}"
    );
    assert!(!shown.contains("notes.txt"), "{shown}");
    // Parking again with nothing new changes nothing and is no error.
    let head = git(repo, &["rev-parse", "HEAD"]).stdout;
    let o = park(repo);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("already parked"), "{}", text(&o));
    assert_eq!(git(repo, &["rev-parse", "HEAD"]).stdout, head);
    // A newer checkpoint of a parked case is parked again.
    std::fs::write(cases.join("c0001.checkpoint.bin"), [3u8; 64]).unwrap();
    let o = park(repo);
    assert!(o.status.success(), "{}", text(&o));
    assert_ne!(git(repo, &["rev-parse", "HEAD"]).stdout, head);
    let parked = git(
        repo,
        &["show", "HEAD:data/les-sweep/cases/c0001.checkpoint.bin"],
    )
    .stdout;
    assert_eq!(parked, vec![3u8; 64]);
}

#[test]
fn pinning_records_the_commit_whose_binary_runs_the_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let repo = dir.path();
    copy_script(repo);
    std::fs::write(repo.join("notes.txt"), "one\n").unwrap();
    git(repo, &["init", "-q"]);
    git(repo, &["add", "."]);
    git(repo, &["commit", "-q", "-m", "first"]);
    let first = String::from_utf8(git(repo, &["rev-parse", "HEAD"]).stdout).unwrap();
    std::fs::write(repo.join("notes.txt"), "two\n").unwrap();
    git(repo, &["commit", "-q", "-am", "second"]);
    let pin = |args: &[&str]| {
        Command::new("bash")
            .arg(repo.join("validation/les-sweep-background.sh"))
            .args(args)
            .env("GIT_AUTHOR_NAME", "test")
            .env("GIT_AUTHOR_EMAIL", "test@example.org")
            .env("GIT_COMMITTER_NAME", "test")
            .env("GIT_COMMITTER_EMAIL", "test@example.org")
            .env("OUT", "data/les-resolution")
            .output()
            .unwrap()
    };
    // The first commit, by a short name, into the directory OUT names.
    let o = pin(&["--pin", "HEAD~1"]);
    assert!(o.status.success(), "{}", text(&o));
    let file = repo.join("data/les-resolution/build-commit");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), first);
    let shown = git(repo, &["show", "--name-only", "--format=%s", "HEAD"]);
    let shown = String::from_utf8_lossy(&shown.stdout);
    assert!(shown.contains("pin data/les-resolution"), "{shown}");
    assert!(
        shown.contains("data/les-resolution/build-commit"),
        "{shown}"
    );
    assert!(!shown.contains("notes.txt"), "{shown}");
    // Not a commit: refused, the pin unchanged.
    let o = pin(&["--pin", "no-such-commit"]);
    assert!(!o.status.success());
    assert_eq!(std::fs::read_to_string(&file).unwrap(), first);
}
