//! Prints the stability table of STABILITY.md: every failure mode of `docs/DESIGN.md` provoked, measured
//! against an exhaustive fine-step march, with and without its guard, on the CPU backend.
//!
//! `cargo run -p nif-render --profile ci --example stability_table [-- SIZE [GROUP]]` (default
//! 128, every group; `GROUP` one of lipschitz, kappa, cascade, grazing, degenerate, refine).

use nif_render::cpu::CpuRenderer;
use nif_render::stability::{
    all_rows, cascade_rows, degenerate_rows, grazing_rows, kappa_rows, lipschitz_rows,
    markdown_table, refine_rows,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let size = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 128,
    };
    let started = std::time::Instant::now();
    let rows = match std::env::args().nth(2).as_deref() {
        None => all_rows(size)?,
        Some("lipschitz") => lipschitz_rows(size)?,
        Some("kappa") => kappa_rows(size)?,
        Some("cascade") => cascade_rows(size)?,
        Some("grazing") => grazing_rows(size)?,
        Some("degenerate") => degenerate_rows(size)?,
        Some("refine") => refine_rows(size)?,
        Some(g) => return Err(format!("unknown group {g:?}").into()),
    };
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
