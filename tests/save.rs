//! Saving never loses data: the previous version and its backup survive every failure, and a
//! save keeps the file's mode, its symlinks and its read-only mark.

use std::fs;
use std::io::ErrorKind;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use drape::view::document::write_backup;
use drape::view::{backup_path, write_atomic, SaveError};

/// A fresh folder under the system temp dir, removed when the test ends (pass or fail).
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "drape-save-{}-{}-{name}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).expect("create the test folder");
        Self(dir)
    }

    fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// The names in the folder, sorted.
    fn names(&self) -> Vec<String> {
        names_in(&self.0)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = fs::read_dir(dir)
        .expect("list the test folder")
        .map(|e| {
            e.expect("read a folder entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    names.sort();
    names
}

fn no_temporaries(dir: &Path) {
    let names = names_in(dir);
    assert!(
        names.iter().all(|n| !n.ends_with(".tmp")),
        "temporary files left in {}: {names:?}",
        dir.display()
    );
}

/// Bytes that no text conversion would keep intact, longer than any single copy buffer.
fn binary(seed: u8, len: usize) -> Vec<u8> {
    (0..len)
        .map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed))
        .collect()
}

#[test]
fn a_save_keeps_the_previous_content_in_bak_exactly() {
    let dir = TempDir::new("exact");
    let p = dir.join("scene.ron");
    let old = binary(7, 300_000);
    fs::write(&p, &old).unwrap();
    write_atomic(&p, b"new").unwrap();
    assert_eq!(fs::read(&p).unwrap(), b"new");
    assert_eq!(backup_path(&p), dir.join("scene.ron.bak"));
    assert_eq!(fs::read(backup_path(&p)).unwrap(), old);
    assert_eq!(dir.names(), ["scene.ron", "scene.ron.bak"]);
}

#[test]
fn a_second_save_replaces_bak_with_the_first_saved_content() {
    let dir = TempDir::new("second");
    let p = dir.join("scene.ron");
    fs::write(&p, "original").unwrap();
    write_atomic(&p, b"first save").unwrap();
    assert_eq!(fs::read(backup_path(&p)).unwrap(), b"original");
    write_atomic(&p, b"second save").unwrap();
    assert_eq!(fs::read(&p).unwrap(), b"second save");
    assert_eq!(fs::read(backup_path(&p)).unwrap(), b"first save");
    assert_eq!(dir.names(), ["scene.ron", "scene.ron.bak"]);
}

#[test]
fn no_temporary_files_remain_after_saves() {
    let dir = TempDir::new("clean");
    let p = dir.join("scene.ron");
    write_atomic(&p, b"created").unwrap();
    assert_eq!(
        dir.names(),
        ["scene.ron"],
        "nothing to back up the first time"
    );
    for k in 0..5 {
        write_atomic(&p, format!("save {k}").as_bytes()).unwrap();
    }
    assert_eq!(fs::read(&p).unwrap(), b"save 4");
    assert_eq!(fs::read(backup_path(&p)).unwrap(), b"save 3");
    assert_eq!(dir.names(), ["scene.ron", "scene.ron.bak"]);
}

#[test]
fn saves_at_once_in_one_process_do_not_share_temporary_files() {
    let dir = TempDir::new("threads");
    let p = dir.join("scene.ron");
    fs::write(&p, "original").unwrap();
    let texts: Vec<Vec<String>> = (0..8)
        .map(|t| (0..20).map(|k| format!("thread {t} save {k}")).collect())
        .collect();
    std::thread::scope(|s| {
        for mine in &texts {
            let p = &p;
            s.spawn(move || {
                for text in mine {
                    write_atomic(p, text.as_bytes()).unwrap();
                }
            });
        }
    });
    let last = fs::read_to_string(&p).unwrap();
    let bak = fs::read_to_string(backup_path(&p)).unwrap();
    let written = |s: &str| texts.iter().flatten().any(|t| t == s);
    assert!(written(&last), "{last:?}");
    assert!(written(&bak) || bak == "original", "{bak:?}");
    assert_eq!(dir.names(), ["scene.ron", "scene.ron.bak"]);
}

#[cfg(unix)]
#[test]
fn mode_0640_survives_a_save() {
    use std::os::unix::fs::PermissionsExt;
    let dir = TempDir::new("mode");
    let p = dir.join("scene.ron");
    fs::write(&p, "old").unwrap();
    fs::set_permissions(&p, fs::Permissions::from_mode(0o640)).unwrap();
    write_atomic(&p, b"new").unwrap();
    assert_eq!(fs::read(&p).unwrap(), b"new");
    let mode = |p: &Path| fs::metadata(p).unwrap().permissions().mode() & 0o7777;
    assert_eq!(mode(&p), 0o640, "{:o}", mode(&p));
    assert_eq!(mode(&backup_path(&p)), 0o640, "the backup stays as private");
    // And again, now that a backup exists to be replaced.
    write_atomic(&p, b"newer").unwrap();
    assert_eq!(mode(&p), 0o640);
    assert_eq!(fs::read(backup_path(&p)).unwrap(), b"new");
}

#[test]
fn a_read_only_file_is_refused_and_nothing_changes() {
    let dir = TempDir::new("readonly");
    let p = dir.join("scene.ron");
    fs::write(&p, "keep me").unwrap();
    fs::write(backup_path(&p), "keep me too").unwrap();
    let mut ro = fs::metadata(&p).unwrap().permissions();
    ro.set_readonly(true);
    fs::set_permissions(&p, ro.clone()).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        fs::set_permissions(&p, fs::Permissions::from_mode(0o444)).unwrap();
    }

    let err = write_atomic(&p, b"overwritten").unwrap_err();
    assert_eq!(err.kind(), ErrorKind::PermissionDenied, "{err}");
    let msg = err.to_string();
    assert!(msg.contains(&p.display().to_string()), "{msg}");
    assert!(msg.contains("is read-only"), "{msg}");

    assert_eq!(fs::read(&p).unwrap(), b"keep me");
    assert_eq!(fs::read(backup_path(&p)).unwrap(), b"keep me too");
    assert_eq!(fs::metadata(&p).unwrap().permissions(), ro);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(
            fs::metadata(&p).unwrap().permissions().mode() & 0o7777,
            0o444
        );
    }
    assert_eq!(dir.names(), ["scene.ron", "scene.ron.bak"]);

    // The viewer shows the refusal once, naming the file once.
    let shown = SaveError::Io {
        path: p.clone(),
        source: err,
    }
    .to_string();
    assert_eq!(
        shown.matches(&p.display().to_string()).count(),
        1,
        "{shown}"
    );
    assert!(shown.contains("is read-only"), "{shown}");
    assert!(std::error::Error::source(&SaveError::Builtin).is_none());
}

#[test]
fn an_os_error_is_shown_once_with_its_file() {
    let dir = TempDir::new("oserror");
    let p = dir.join("missing/scene.ron");
    let err = write_atomic(&p, b"x").unwrap_err();
    assert_eq!(err.kind(), ErrorKind::NotFound);
    let e = SaveError::Io {
        path: p.clone(),
        source: err,
    };
    let shown = e.to_string();
    assert!(shown.starts_with(&format!("{}: ", p.display())), "{shown}");
    // The reason is in the message, so it is not also a source to be printed again.
    assert!(std::error::Error::source(&e).is_none());
    assert!(dir.names().is_empty(), "{:?}", dir.names());
}

#[cfg(unix)]
#[test]
fn saving_through_a_symlink_updates_its_target_and_keeps_the_link() {
    let dir = TempDir::new("symlink");
    let real = dir.join("real");
    let links = dir.join("links");
    fs::create_dir_all(&real).unwrap();
    fs::create_dir_all(&links).unwrap();
    let target = real.join("scene.ron");
    fs::write(&target, "old").unwrap();
    // A relative link, and a link to that link.
    let link = links.join("scene.ron");
    std::os::unix::fs::symlink("../real/scene.ron", &link).unwrap();
    let link2 = links.join("again.ron");
    std::os::unix::fs::symlink(&link, &link2).unwrap();

    write_atomic(&link, b"new").unwrap();
    assert_eq!(fs::read(&target).unwrap(), b"new");
    assert!(fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(
        fs::read_link(&link).unwrap(),
        Path::new("../real/scene.ron")
    );
    // The backup lies beside the link, where the user opened the scene.
    assert_eq!(backup_path(&link), links.join("scene.ron.bak"));
    assert_eq!(fs::read(backup_path(&link)).unwrap(), b"old");
    assert!(!fs::symlink_metadata(backup_path(&link))
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(names_in(&real), ["scene.ron"]);

    write_atomic(&link2, b"newer").unwrap();
    assert_eq!(fs::read(&target).unwrap(), b"newer");
    assert!(fs::symlink_metadata(&link2)
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(fs::read(backup_path(&link2)).unwrap(), b"new");
    assert_eq!(names_in(&real), ["scene.ron"]);
    assert_eq!(
        names_in(&links),
        ["again.ron", "again.ron.bak", "scene.ron", "scene.ron.bak"]
    );
}

#[cfg(unix)]
#[test]
fn saving_through_a_dangling_symlink_creates_its_target() {
    let dir = TempDir::new("dangling");
    let link = dir.join("scene.ron");
    std::os::unix::fs::symlink("new.ron", &link).unwrap();
    write_atomic(&link, b"created").unwrap();
    assert_eq!(fs::read(dir.join("new.ron")).unwrap(), b"created");
    assert!(fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(dir.names(), ["new.ron", "scene.ron"]);
}

#[cfg(unix)]
#[test]
fn a_symlink_loop_is_an_error_not_a_hang() {
    let dir = TempDir::new("loop");
    let a = dir.join("a.ron");
    let b = dir.join("b.ron");
    std::os::unix::fs::symlink(&b, &a).unwrap();
    std::os::unix::fs::symlink(&a, &b).unwrap();
    let err = write_atomic(&a, b"x").unwrap_err();
    assert!(err.to_string().contains("symbolic links"), "{err}");
    assert_eq!(dir.names(), ["a.ron", "b.ron"]);
}

#[test]
fn a_failed_backup_leaves_the_old_backup_intact() {
    let dir = TempDir::new("backupfail");
    // Opening a folder succeeds but reading it fails, as a full disk would fail the copy
    // after the temporary backup was created.
    let p = dir.join("scene.ron");
    fs::create_dir(&p).unwrap();
    fs::write(backup_path(&p), "precious").unwrap();
    assert!(write_backup(&p).is_err());
    assert_eq!(fs::read(backup_path(&p)).unwrap(), b"precious");
    no_temporaries(&dir.0);
    assert_eq!(dir.names(), ["scene.ron", "scene.ron.bak"]);

    // And the save itself refuses a folder without touching anything.
    assert!(write_atomic(&p, b"x").is_err());
    assert!(fs::metadata(&p).unwrap().is_dir());
    assert_eq!(fs::read(backup_path(&p)).unwrap(), b"precious");
    assert_eq!(dir.names(), ["scene.ron", "scene.ron.bak"]);
}

#[test]
fn write_backup_replaces_the_backup_atomically() {
    let dir = TempDir::new("backup");
    let p = dir.join("scene.ron");
    fs::write(&p, binary(3, 100_000)).unwrap();
    fs::write(backup_path(&p), "older").unwrap();
    assert_eq!(write_backup(&p).unwrap(), backup_path(&p));
    assert_eq!(fs::read(backup_path(&p)).unwrap(), binary(3, 100_000));
    assert_eq!(fs::read(&p).unwrap(), binary(3, 100_000));
    assert_eq!(dir.names(), ["scene.ron", "scene.ron.bak"]);
}
