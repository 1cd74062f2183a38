//! Multi-process training with real processes: `unload replay`, two `unload actor`
//! processes running the real simulator, and `unload learner`, over iceoryx2 shared
//! memory, with weights shared through a file. The actors act with weights the learner
//! published after it started, and everything stops cleanly on SIGTERM.

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};

const UNLOAD: &str = env!("CARGO_BIN_EXE_unload");

/// Kills the child if the test fails before it is reaped.
struct Reaped(Option<Child>);

impl Reaped {
    fn spawn(args: &[&str], dir: &Path) -> Self {
        let child = Command::new(UNLOAD)
            .args(args)
            .current_dir(dir)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        Self(Some(child))
    }

    fn terminate(&mut self) -> Output {
        let child = self.0.take().unwrap();
        let sent = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(sent.success(), "kill -TERM failed");
        child.wait_with_output().unwrap()
    }

    fn wait(&mut self) -> Output {
        self.0.take().unwrap().wait_with_output().unwrap()
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn summary(output: &Output, what: &str) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{what} failed:\n{}\n{stdout}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("{what}: {e}: {stdout}"))
}

#[test]
fn actors_and_learner_processes_train_through_the_replay_service() {
    let dir = std::env::temp_dir().join(format!("unload-processes-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let quick = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/train/quick.toml"),
    )
    .unwrap();
    let train = quick
        .replace("width_divisor = 4", "width_divisor = 8")
        .replace("batch_size = 16", "batch_size = 8")
        .replace("random_steps = 300", "random_steps = 40");
    std::fs::write(dir.join("train.toml"), train).unwrap();
    std::fs::write(
        dir.join("replay.toml"),
        "[rate_limiter]\nmin_size = 40\nsamples_per_insert = 8.0\ntolerance = 400.0\n[service]\nsnapshot_path = \"\"\n",
    )
    .unwrap();
    let name = format!("unload-test-processes-{}", std::process::id());

    let mut replay = Reaped::spawn(
        &["replay", "--config", "replay.toml", "--name", &name],
        &dir,
    );
    let mut learner = Reaped::spawn(
        &[
            "learner",
            "--config",
            "train.toml",
            "--replay-name",
            &name,
            "--out",
            "out",
            "--updates",
            "30",
            "--checkpoint-every",
            "10",
        ],
        &dir,
    );
    let mut actors: Vec<Reaped> = (0..2)
        .map(|id| {
            let id = id.to_string();
            Reaped::spawn(
                &[
                    "actor",
                    "--config",
                    "train.toml",
                    "--replay-name",
                    &name,
                    "--weights",
                    "out/weights.bin",
                    "--id",
                    &id,
                    "--seed",
                    &id,
                ],
                &dir,
            )
        })
        .collect();

    let learned = summary(&learner.wait(), "learner");
    assert_eq!(learned["updates"], 30, "{learned}");
    assert!(dir.join("out/checkpoint").is_dir());
    let mut newest = 0;
    for (id, actor) in actors.iter_mut().enumerate() {
        let acted = summary(&actor.terminate(), &format!("actor {id}"));
        assert!(acted["env_steps"].as_u64().unwrap() > 0, "{acted}");
        newest = newest.max(acted["weights_version"].as_u64().unwrap());
    }
    assert!(
        newest > 0,
        "no actor picked up weights the learner published after its start"
    );
    let served = summary(&replay.terminate(), "replay");
    assert_eq!(served["lost"], 0, "{served}");
    assert!(
        served["priority_updates"].as_u64().unwrap() >= 30 * 8,
        "{served}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
