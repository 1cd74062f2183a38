//! The Python package `unload_gym` (sim-py/), installed into `.venv` by
//! `scripts/setup_python.sh`: its unittest suite (Gymnasium's checker included; in the
//! slow tier, Stable-Baselines3's checker and a short DQN run), observations byte for byte
//! against `unload sim`, and the wheel in a fresh venv with only numpy and Gymnasium.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The project venv's python, which must hold the package.
fn python() -> PathBuf {
    let python = root().join(".venv/bin/python");
    let found = Command::new(&python)
        .args(["-c", "import unload_gym"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        found,
        "{} cannot import unload_gym: run ./scripts/setup_python.sh (./scripts/test.sh does)",
        python.display()
    );
    python
}

fn assert_success(what: &str, output: &Output) {
    assert!(
        output.status.success(),
        "{what} failed ({}):\n{}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Runs the unittest suite in `dir` (under sim-py/) and checks that it passed whole.
fn run_suite(dir: &str) {
    let output = Command::new(python())
        .args(["-m", "unittest", "discover", "-v", "-s"])
        .arg(root().join("sim-py").join(dir))
        .env("OMP_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert_success(&format!("python -m unittest (sim-py/{dir})"), &output);
    let report = String::from_utf8_lossy(&output.stderr);
    assert!(report.contains("OK"), "{report}");
    let ran: usize = report
        .lines()
        .find_map(|l| l.strip_prefix("Ran ")?.split(' ').next()?.parse().ok())
        .unwrap_or(0);
    assert!(ran > 0, "no test ran in sim-py/{dir}: {report}");
    assert!(
        !report.contains("skipped"),
        "no test may be skipped: {report}"
    );
}

#[test]
fn the_python_test_suite_passes() {
    run_suite("tests");
}

#[test]
#[ignore = "slow tier (scripts/test.sh --slow): Stable-Baselines3 imports torch and its CUDA libraries"]
fn stable_baselines3_checks_and_trains_on_the_env() {
    run_suite("tests_slow");
}

/// Every observation of an episode from Python equals the PNG `unload sim` saved for it.
#[test]
fn reset_and_step_from_python_give_the_observations_of_unload_sim_byte_for_byte() {
    let dir = common::fresh_dir("python-frames");
    let seed = "13";
    let sim = Command::new(env!("CARGO_BIN_EXE_unload"))
        .args([
            "sim",
            "--policy",
            "random-safe",
            "--seed",
            seed,
            "--save-frames",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert_success("unload sim", &sim);
    let script = format!(
        "import sys, unload_gym\n\
         env = unload_gym.UnloadEnv(); policy = unload_gym.Policy('random-safe', {seed})\n\
         obs, _ = env.reset(seed={seed}); frames = [obs]; done = False\n\
         while not done:\n\
         \x20   obs, _, done, _, _ = env.step(policy.act(env)); frames.append(obs)\n\
         for i, f in enumerate(frames): open(sys.argv[1] + f'/py{{i:03}}.rgb', 'wb').write(f.tobytes())\n"
    );
    let output = Command::new(python())
        .args(["-c", &script])
        .arg(&dir)
        .output()
        .unwrap();
    assert_success("the Python episode", &output);
    let mut compared = 0;
    for i in 0.. {
        let png = dir.join(format!("episode000_obs{i:03}.png"));
        let raw = dir.join(format!("py{i:03}.rgb"));
        if !png.exists() {
            assert!(
                !raw.exists(),
                "Python took more steps than unload sim ({i})"
            );
            break;
        }
        let expected = image::open(&png).unwrap().to_rgb8().into_raw();
        let got = std::fs::read(&raw).unwrap_or_else(|_| panic!("Python stopped before step {i}"));
        assert!(
            got == expected,
            "observation {i} differs from {}",
            png.display()
        );
        compared += 1;
    }
    assert!(compared > 10, "only {compared} observations compared");
}

/// `pip install` of the built wheel into a fresh venv brings only numpy and Gymnasium.
#[test]
fn the_wheel_installs_into_a_fresh_venv_with_only_numpy_and_gymnasium() {
    let wheels: Vec<PathBuf> = std::fs::read_dir(root().join("target/wheels"))
        .expect("target/wheels: run ./scripts/setup_python.sh")
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("unload_gym-")
        })
        .collect();
    assert_eq!(
        wheels.len(),
        1,
        "one unload_gym wheel in target/wheels: {wheels:?}"
    );
    let dir = common::fresh_dir("python-venv");
    let venv = dir.join("venv");
    let base = python_base();
    assert_success(
        "python -m venv",
        &Command::new(&base)
            .args(["-m", "venv"])
            .arg(&venv)
            .output()
            .unwrap(),
    );
    let pip = Command::new(venv.join("bin/pip"))
        .args(["install", "--quiet", "--disable-pip-version-check"])
        .arg(&wheels[0])
        .output()
        .unwrap();
    assert_success("pip install of the wheel", &pip);
    let script = "import importlib.metadata as m, gymnasium, unload_gym\n\
                  env = gymnasium.make('unload/Unload-v0')\n\
                  env.reset(seed=0); env.step(unload_gym.Policy('scripted').act(env))\n\
                  print(sorted(d.metadata['Name'].lower() for d in m.distributions()))";
    let run = Command::new(venv.join("bin/python"))
        .args(["-c", script])
        .output()
        .unwrap();
    assert_success("the fresh venv's episode", &run);
    let installed = String::from_utf8_lossy(&run.stdout);
    for name in ["'numpy'", "'gymnasium'", "'unload-gym'"] {
        assert!(installed.contains(name), "{name} missing: {installed}");
    }
    for name in ["torch", "stable"] {
        assert!(!installed.contains(name), "{name} came along: {installed}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The interpreter the project venv was made from (a fresh venv is made from it too).
fn python_base() -> PathBuf {
    let cfg = std::fs::read_to_string(root().join(".venv/pyvenv.cfg")).unwrap();
    let home = cfg
        .lines()
        .find_map(|l| l.strip_prefix("home = "))
        .expect("pyvenv.cfg names its home");
    Path::new(home.trim()).join("python3")
}
