//! What a replay process killed with -9 leaves in shared memory, and its removal. The
//! killed process is this test binary run again as a child, which binds a real
//! replay service and waits to be killed.
//!
//! Each replay's files lie in the namespace of its `service.name`, which the launcher
//! removes after a run. And while a run goes on, the cleanup of dead nodes also
//! removes the node of a process killed while it created a service tag (iceoryx2 0.10
//! alone leaves that one for good), and leaves a live node's tag in the making alone.

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use iceoryx2::prelude::*;
use unload_replay::ReplayConfig;
use unload_replay::transport::ipc::{IpcNamespace, IpcServer, cleanup_stale};

/// The tests compare the files of all of shared memory: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// Set in the child: the service name it binds before it waits to be killed.
const CHILD_SERVICE: &str = "UNLOAD_LEFTOVERS_CHILD_SERVICE";

fn config(name: &str) -> ReplayConfig {
    ReplayConfig::from_toml_str(&format!(
        "[service]\nname = \"{name}\"\nsnapshot_path = \"\"\nmax_actors = 2\n"
    ))
    .unwrap()
}

fn name(test: &str) -> String {
    format!("unload-test/leftovers-{}-{test}", std::process::id())
}

/// Every file in /dev/shm and under iceoryx2's root.
fn ipc_files() -> BTreeSet<PathBuf> {
    fn collect(dir: &Path, out: &mut BTreeSet<PathBuf>) {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            match entry.file_type() {
                Ok(kind) if kind.is_dir() => collect(&entry.path(), out),
                _ => drop(out.insert(entry.path())),
            }
        }
    }
    let mut files = BTreeSet::new();
    collect(Path::new("/dev/shm"), &mut files);
    let root = Config::global_config().global.root_path().to_string();
    collect(Path::new(&root), &mut files);
    files
}

/// The child's part: binds the replay service, says so, waits.
#[test]
fn child_binds_a_replay_and_waits_to_be_killed() {
    let Ok(name) = std::env::var(CHILD_SERVICE) else {
        return;
    };
    let _server = IpcServer::bind(&config(&name)).unwrap();
    println!("\nbound");
    std::thread::park();
}

/// Runs the child on `name` until it has bound its replay, then kills it with -9.
fn kill_a_replay_of(name: &str) {
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_binds_a_replay_and_waits_to_be_killed"])
        .args(["--nocapture", "--test-threads", "1"])
        .env(CHILD_SERVICE, name)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    while line.trim() != "bound" {
        line.clear();
        assert!(lines.read_line(&mut line).unwrap() > 0, "the child ended");
    }
    child.kill().unwrap();
    child.wait().unwrap();
}

#[test]
fn a_killed_replay_leaves_files_only_in_its_namespace_and_their_removal_takes_them_all() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    set_log_level(LogLevel::Error);
    let (killed, alive) = (name("killed"), name("alive"));
    let other = IpcServer::bind(&config(&alive)).unwrap();
    let alive_files: Vec<PathBuf> = {
        let alive = IpcNamespace::of(&config(&alive).service);
        ipc_files().into_iter().filter(|p| alive.holds(p)).collect()
    };
    assert!(!alive_files.is_empty(), "a live replay has files");
    let before = ipc_files();
    kill_a_replay_of(&killed);
    // Other tests may run beside this one, each in a namespace of its own: a file of no
    // namespace is what must not appear.
    let left: BTreeSet<PathBuf> = ipc_files().difference(&before).cloned().collect();
    let namespace = IpcNamespace::of(&config(&killed).service);
    let mine: Vec<&PathBuf> = left.iter().filter(|p| namespace.holds(p)).collect();
    assert!(!mine.is_empty(), "a replay killed with -9 left no file");
    let outside: Vec<&PathBuf> = left
        .iter()
        .filter(|p| IpcNamespace::owning(p).is_none())
        .collect();
    assert!(outside.is_empty(), "outside any namespace: {outside:?}");

    assert_eq!(namespace.remove().unwrap(), mine.len());
    let now = ipc_files();
    assert!(
        !now.iter().any(|p| namespace.holds(p)),
        "the removal left some of the killed replay's files"
    );
    assert!(
        alive_files.iter().all(|p| now.contains(p)),
        "the removal took the live replay's files"
    );
    drop(other);
    IpcNamespace::of(&config(&alive).service).remove().unwrap();
}

#[test]
fn a_dead_node_with_an_unfinished_service_tag_is_cleaned_up_and_a_live_one_is_left_alone() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    set_log_level(LogLevel::Error);
    let name = name("unfinished-tag");
    kill_a_replay_of(&name);
    let namespace = IpcNamespace::of(&config(&name).service);
    let iceoryx2 = namespace.iceoryx2_config().unwrap();
    let nodes = PathBuf::from(iceoryx2.global.node_dir().to_string());
    let node_dirs = || -> Vec<PathBuf> {
        let entries = std::fs::read_dir(&nodes).unwrap().flatten();
        entries.map(|e| e.path()).filter(|p| p.is_dir()).collect()
    };
    let dead = match &node_dirs()[..] {
        [dead] => dead.clone(),
        dirs => panic!("the killed replay had one node, not {dirs:?}"),
    };
    let unfinished_tag = |node: &Path| {
        // Where a kill during the creation of a service tag leaves it: empty, read-write.
        let tag = node.join(format!(
            "{}{:040x}.service_tag",
            namespace.file_prefix(),
            0xdead
        ));
        std::fs::write(&tag, b"").unwrap();
        std::fs::set_permissions(&tag, std::fs::Permissions::from_mode(0o600)).unwrap();
        tag
    };
    unfinished_tag(&dead);

    // A new replay on the name cleans up as it starts, and the dead node goes.
    let live = IpcServer::bind(&config(&name)).unwrap();
    let monitors = || -> Vec<PathBuf> {
        let entries = std::fs::read_dir(&nodes)
            .unwrap()
            .flatten()
            .map(|e| e.path());
        entries.filter(|p| p.is_file()).collect()
    };
    let dead_id = dead.file_name().unwrap().to_string_lossy().into_owned();
    let dead_monitors: Vec<_> = monitors()
        .into_iter()
        .filter(|p| p.to_string_lossy().contains(&dead_id))
        .collect();
    assert_eq!(
        dead_monitors,
        Vec::<PathBuf>::new(),
        "the dead node's monitor is left"
    );
    let live_node = match &node_dirs()[..] {
        [live_node] if *live_node != dead => live_node.clone(),
        dirs => panic!("not only the new replay's node: {dirs:?}"),
    };

    // A live node's tag in the making is left to it.
    let live_tag = unfinished_tag(&live_node);
    cleanup_stale(&config(&name)).unwrap();
    assert!(
        live_tag.exists(),
        "a live node's tag in the making was removed"
    );
    drop(live);
    namespace.remove().unwrap();
}

#[test]
fn a_namespace_without_a_live_node_left_alone_for_a_minute_is_removed_and_a_live_one_is_not() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    set_log_level(LogLevel::Error);
    let (killed, alive, cleaner) = (name("abandoned"), name("in-use"), name("cleaner"));
    let just_killed = name("just-killed");
    kill_a_replay_of(&killed);
    kill_a_replay_of(&just_killed);
    let live = IpcServer::bind(&config(&alive)).unwrap();
    let long_ago = std::time::SystemTime::now() - IpcNamespace::LEFT_ALONE - Duration::from_secs(1);
    let age = |name: &str| {
        let namespace = IpcNamespace::of(&config(name).service);
        let nodes = namespace
            .iceoryx2_config()
            .unwrap()
            .global
            .node_dir()
            .to_string();
        let directory = std::fs::File::open(nodes).unwrap();
        directory.set_modified(long_ago).unwrap();
        namespace
    };
    let (abandoned, in_use) = (age(&killed), age(&alive));

    cleanup_stale(&config(&cleaner)).unwrap();
    assert!(
        !abandoned.root().exists(),
        "the abandoned namespace is left"
    );
    let prefix = abandoned.file_prefix().to_owned();
    let in_shm: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .collect();
    assert!(in_shm.is_empty(), "its shared memory is left: {in_shm:?}");
    assert!(in_use.root().exists(), "a namespace in use was removed");
    let fresh = IpcNamespace::of(&config(&just_killed).service);
    assert!(
        fresh.root().exists(),
        "a namespace changed within the minute was removed"
    );

    drop(live);
    for namespace in [in_use, fresh, IpcNamespace::of(&config(&cleaner).service)] {
        namespace.remove().unwrap();
    }
}
