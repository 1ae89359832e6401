//! Writes the simulated reference study (24 participants, planted effects) into a folder, to
//! try `analysis report` on:
//!
//! ```sh
//! cargo run -p mien-tests --example simulated_study -- target/simulated-results
//! cargo run --release -p analysis -- report target/simulated-results --out target/simulated-report
//! ```

fn main() {
    let root = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "target/simulated-results".to_owned());
    let answers = mien_tests::write_sessions(std::path::Path::new(&root));
    println!(
        "wrote 24 sessions ({} main trials) under {root}",
        answers.len()
    );
}
