//! Compresses a dataset into a `.nif` file at a compression ratio:
//! `cargo run --release -p nif-train --example compress_file -- ../shared/data/hydrogen.vti h.nif 50`.

use nif_train::{CompressOptions, Quiet, compress};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, output, rest @ ..] = args.as_slice() else {
        return Err("usage: compress_file INPUT OUTPUT.nif [RATIO]".into());
    };
    let ratio = rest.first().map_or(Ok(50.0), |r| r.parse())?;
    let opts = CompressOptions {
        ratio,
        output: output.into(), // checkpoints, if asked for, go next to it
        ..CompressOptions::default()
    };
    let (file, summary) = compress(input.as_ref(), &opts, &mut Quiet)?;
    file.write(output.as_ref())?;
    println!(
        "{} parameters, ratio {:.1}, {:.1} dB PSNR, {:.1} s",
        summary.parameters, summary.ratio, summary.psnr_db, summary.seconds
    );
    Ok(())
}
