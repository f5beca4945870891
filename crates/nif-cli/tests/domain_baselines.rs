//! `nif eval --domain-baselines` through the real binary: compress the disk quickly, then compare
//! its neural SDF with the exact boundary, the decimated boundary and the bounding sphere.

mod common;
use common::{disk_in_tempdir, eval, num, stdout_json, text};

#[test]
fn disk_domain_baselines() {
    let (dir, src, c) = disk_in_tempdir();
    let d = dir.path();
    let domain_bytes = 4.0 * num(&c, "domain_parameters");
    assert!(domain_bytes > 0.0, "{c}");

    let v = stdout_json(&eval(
        d,
        "d.nif",
        &src,
        &[
            "--json",
            "--size",
            "40x40",
            "--cameras",
            "2",
            "--grid",
            "32",
            "--domain-baselines",
        ],
    ));
    let rows = v["domain_baselines"]
        .as_array()
        .unwrap_or_else(|| panic!("no domain_baselines array: {v}"));
    let names: Vec<&str> = rows.iter().filter_map(|r| r["name"].as_str()).collect();
    assert_eq!(
        names,
        [
            "exact-mesh",
            "decimated-mesh",
            "bounding-sphere",
            "neural-sdf"
        ]
    );
    for r in rows {
        for k in [
            "bytes",
            "sign_accuracy",
            "sign_accuracy_near",
            "sign_accuracy_uniform",
            "iou",
            "chamfer",
            "hit_pixels",
            "outside_pixels",
            "missing_pixels",
            "extra_pixels",
            "image_iou_vs_exact",
        ] {
            assert!(r[k].is_number(), "{k} in {r}");
        }
        let (s, iou) = (num(r, "sign_accuracy"), num(r, "iou"));
        assert!(
            (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&iou),
            "{r}"
        );
        assert!(num(r, "outside_pixels") <= num(r, "hit_pixels"), "{r}");
        assert!(num(r, "hit_pixels") <= 2.0 * 40.0 * 40.0, "{r}");
    }
    let [exact, dec, sphere, neural] = [0, 1, 2, 3].map(|i| &rows[i]);
    // The exact boundary is the truth: every sign right, no artefacts, nothing missing.
    assert_eq!(num(exact, "sign_accuracy"), 1.0, "{exact}");
    assert!(num(exact, "iou") > 0.999, "{exact}");
    assert!(
        num(exact, "hit_pixels") > 50.0,
        "the isosurface shows: {exact}"
    );
    assert_eq!(num(exact, "outside_pixels"), 0.0, "{exact}");
    assert_eq!(num(exact, "missing_pixels"), 0.0, "{exact}");
    // The decimated boundary fits the neural SDF's bytes, and far fewer than the exact mesh.
    assert_eq!(num(neural, "bytes"), domain_bytes, "{neural}");
    assert!(num(dec, "bytes") <= domain_bytes, "{dec}");
    assert!(num(dec, "bytes") < num(exact, "bytes") / 4.0, "{dec}");
    assert!(num(dec, "triangles") >= 4.0, "{dec}");
    // The bounding sphere shows the isosurface where there is no data (Fig. 1).
    assert!(
        num(sphere, "outside_pixels") > 10.0
            && num(sphere, "outside_pixels") > num(exact, "outside_pixels"),
        "{sphere}"
    );
    assert!(num(sphere, "iou") < num(exact, "iou"), "{sphere}");

    // The text output has the table.
    let t = text(&eval(
        d,
        "d.nif",
        &src,
        &["--cameras", "0", "--grid", "24", "--domain-baselines"],
    ));
    assert!(
        t.contains("domain baselines") && t.contains("decimated-mesh") && t.contains("n/a"),
        "{t}"
    );
}
