//! Writes the seed corpora into `fuzz/corpus/` (run once; the corpora are committed).

fn main() -> anyhow::Result<()> {
    let corpus = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus");
    unload_fuzz::seeds::write_all(&corpus)?;
    println!("seeds written to {}", corpus.display());
    Ok(())
}
