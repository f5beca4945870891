//! Renders a `.nif` file to a PNG with the backend `auto` picks:
//! `cargo run --release -p nif-render --example render_file -- demo.nif demo-example.png`.

use nif_core::{Camera, NifFile};
use nif_render::{BackendChoice, RenderSettings, create_renderer, output::write_png};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (Some(input), Some(output)) = (args.next(), args.next()) else {
        return Err("usage: render_file INPUT.nif OUTPUT.png".into());
    };
    let file = NifFile::read(input.as_ref())?;
    let camera = Camera::orbit(30.0, 20.0, 3.0, 512, 512);
    let mut chosen = create_renderer(BackendChoice::Auto)?;
    let settings = RenderSettings::default(); // combined: adaptive steps and the LoD cascade
    let frame = chosen.renderer.render(&file.scene, &camera, &settings)?;
    write_png(output.as_ref(), camera.width, camera.height, &frame.color)?;
    let s = &frame.stats;
    println!(
        "{}: {} hit pixels, {:.2} queries/pixel, {:.3} s",
        chosen.reason,
        s.hits,
        s.queries_per_pixel(),
        s.seconds
    );
    Ok(())
}
