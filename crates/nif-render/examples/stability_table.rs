//! Prints the stability table of STABILITY.md: every failure mode of `docs/DESIGN.md` provoked, measured
//! against an exhaustive fine-step march, with and without its guard, on the CPU backend.
//!
//! `cargo run -p nif-render --profile ci --example stability_table [-- SIZE]` (default 128).

use nif_render::cpu::CpuRenderer;
use nif_render::stability::{all_rows, markdown_table};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let size = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 128,
    };
    let started = std::time::Instant::now();
    let rows = all_rows(size)?;
    println!(
        "Device: CPU backend, {}; {size}×{size} pixels.\n",
        nif_render::Renderer::device(&CpuRenderer::new())
    );
    print!("{}", markdown_table(&rows));
    eprintln!(
        "{} rows in {:.1} s",
        rows.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
