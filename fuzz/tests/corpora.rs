//! Replays every committed corpus through its target: none may panic, every target has
//! seeds, and each seed (a real message or file) is accepted.

use std::path::Path;

#[test]
fn every_committed_input_returns_from_its_target() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus");
    for (name, target) in unload_fuzz::TARGETS {
        let dir = corpus.join(name);
        let inputs: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("no corpus {}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        assert!(
            inputs.iter().any(|p| p
                .file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("seed-")),
            "{name}: no seed in {}",
            dir.display()
        );
        for input in &inputs {
            let bytes = std::fs::read(input).unwrap();
            let accepted = std::panic::catch_unwind(|| target(&bytes))
                .unwrap_or_else(|_| panic!("{name} panicked on {}", input.display()));
            let seed = input
                .file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("seed-");
            assert!(
                accepted || !seed,
                "{name}: its seed {} is not a valid input (the seeds are real messages and files)",
                input.display()
            );
        }
        eprintln!("{name}: {} inputs replayed", inputs.len());
    }
}
