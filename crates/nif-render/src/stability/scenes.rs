//! Scenes and cameras that provoke each failure mode of `docs/DESIGN.md`'s list, each with the truth it
//! is measured against (the builder's doc says what it provokes).

use nif_core::lipschitz::{lattice_lipschitz, value_net_lipschitz_bound};
use nif_core::nets::{DomainNet, DomainNetSpec, ValueNet, ValueNetSpec};
use nif_core::{
    AnalyticSdf, AnalyticValue, Camera, DomainSdf, Normalisation, Scene, ValueField, Vec3,
};

use crate::Result;

/// The identity normalisation (world = normalised) with values in `[vmin, vmax]`.
fn unit_norm(vmin: f32, vmax: f32) -> Normalisation {
    Normalisation {
        centre: [0.0; 3],
        radius: 1.0,
        vmin,
        vmax,
    }
}

/// Failure 1, analytic: a narrow Gaussian bump (σ = 0.04 normalised) placed halfway between the
/// points of a 17³ data lattice, in the cube domain, isovalue at half its peak; δ from a 129³
/// lattice, and L as preprocessing would find it on the 17³ lattice (far below the real slope).
pub fn thin_bump_scene() -> Result<Scene> {
    let r = 3f32.sqrt();
    let centre = [0.0625 * r; 3];
    let value = AnalyticValue::Gaussian {
        centre,
        sigma: 0.04 * r,
        amplitude: 1.0,
    };
    let mut scene = Scene::analytic(value, AnalyticSdf::unit_cube(), 0.5, 129)?;
    // The fine lattice misses the exact peak; the range is the field's, [0, 1].
    scene.norm.vmin = 0.0;
    scene.norm.vmax = 1.0;
    scene.lipschitz = lattice_lipschitz(&scene, 17);
    Ok(scene)
}

/// The exact gradient bound of [`thin_bump_scene`]'s field (normalised units).
pub fn thin_bump_true_lipschitz(scene: &Scene) -> f32 {
    match &scene.value {
        ValueField::Analytic(v) => {
            v.gradient_bound(Vec3::splat(-1.0), Vec3::splat(1.0))
                .unwrap_or(0.0)
                * scene.norm.slope_scale()
        }
        ValueField::Net(n) => value_net_lipschitz_bound(n),
    }
}

/// A camera looking at the bump of [`thin_bump_scene`] with a narrow field of view.
pub fn thin_bump_camera(size: u32) -> Camera {
    let c = Vec3::splat(0.0625);
    Camera::look_at(c + Vec3::new(1.2, 0.9, 2.4), c, Vec3::Y, 9.0, size, size)
}

/// Frequency of [`aliased_slab_net_scene`]'s wave: 1.1 × the one a 9³ lattice cannot see.
pub const SLAB_WAVE: f32 = 1.1 * 2.0 * std::f32::consts::PI / 0.25;

/// Failure 1, neural: a hand-set one-neuron value network `f = sin(k·x)` (k = [`SLAB_WAVE`]) in a
/// ball of radius 0.9, isovalue 0.9 (thin slabs where sin > 0.9), δ = 1/128. L is what a 9³ data
/// lattice measures: its spacing is nearly a period, so it sees almost no slope (aliasing).
pub fn aliased_slab_net_scene() -> Result<Scene> {
    let spec = ValueNetSpec {
        fourier: 0,
        width: 1,
        blocks: 0,
        omega0: 1.0,
    };
    let mut net = ValueNet::zeros(spec);
    net.first.weight = vec![SLAB_WAVE, 0.0, 0.0];
    net.out.weight = vec![1.0];
    let mut scene = Scene {
        value: ValueField::Net(net),
        domain: DomainSdf::Analytic(AnalyticSdf::Sphere {
            centre: [0.0; 3],
            radius: 0.9,
        }),
        norm: unit_norm(-1.0, 1.0),
        iso: 0.9,
        lipschitz: 0.0,
        step_delta: 1.0 / 128.0,
        bricks: None,
    };
    scene.lipschitz = lattice_lipschitz(&scene, 9);
    scene.validate()?;
    Ok(scene)
}

/// A camera looking across the slabs of [`aliased_slab_net_scene`].
pub fn slab_camera(size: u32) -> Camera {
    Camera::orbit(70.0, 15.0, 3.0, size, size)
}

/// Failure 2: a wall |x| ≤ w/2 (w = 0.06 normalised, about 4δ) whose SDF is a hand-set ReLU
/// network `c·(relu(x) + relu(−x) − w/2)` that overestimates the distance by `factor` = c, and an
/// isosurface (the plane x ≈ 0, a radial field centred far away) inside the wall. Returns the
/// neural scene and the exact one (the box SDF of the same wall), which is the truth.
pub fn overestimating_wall_scene(factor: f32) -> Result<(Scene, Scene)> {
    let w = 0.06;
    let mut net = DomainNet::zeros(DomainNetSpec {
        hidden_layers: 1,
        width: 2,
    });
    net.hidden[0].weight = vec![1.0, 0.0, 0.0, -1.0, 0.0, 0.0];
    net.out.weight = vec![factor, factor];
    net.out.bias = vec![-factor * w / 2.0];
    let value = AnalyticValue::Radial {
        centre: [-100.0, 0.0, 0.0],
    };
    let truth = Scene {
        value: ValueField::Analytic(value),
        domain: DomainSdf::Analytic(AnalyticSdf::Box {
            centre: [0.0; 3],
            half_extents: [w / 2.0, 2.0, 2.0],
        }),
        norm: unit_norm(99.0, 101.0),
        iso: 100.0,
        lipschitz: 1.0,
        step_delta: 1.0 / 64.0,
        bricks: None,
    };
    truth.validate()?;
    let neural = Scene {
        domain: DomainSdf::Net(net),
        ..truth.clone()
    };
    neural.validate()?;
    Ok((neural, truth))
}

/// A camera facing the wall of [`overestimating_wall_scene`], slightly oblique.
pub fn wall_camera(size: u32) -> Camera {
    Camera::orbit(75.0, 10.0, 3.0, size, size)
}

/// Failure 3: five bars 0.024 wide (under one fine pixel at 64², about a tenth of a coarse one) in
/// front of a box, and a sphere isosurface (radius 0.6) that crosses both. Coarse rays between
/// the bars hit the back of the sphere and hand that depth to the fine rays on the bars.
pub fn sub_pixel_bars_scene() -> Result<Scene> {
    let mut domain = AnalyticSdf::Box {
        centre: [0.0, 0.0, -0.6],
        half_extents: [0.8, 0.8, 0.3],
    };
    for y in [-0.3f32, -0.15, 0.0, 0.15, 0.3] {
        let bar = AnalyticSdf::Box {
            centre: [0.0, y, 0.55],
            half_extents: [0.45, 0.012, 0.12],
        };
        domain = domain.union(bar);
    }
    let scene = Scene {
        value: ValueField::Analytic(AnalyticValue::Radial { centre: [0.0; 3] }),
        domain: DomainSdf::Analytic(domain),
        norm: unit_norm(0.0, 1.0),
        iso: 0.6,
        lipschitz: 2.0,
        step_delta: 0.01,
        bricks: None,
    };
    scene.validate()?;
    Ok(scene)
}

/// The camera of [`sub_pixel_bars_scene`]: on the +z axis, looking at the bars.
pub fn bars_camera(size: u32) -> Camera {
    Camera::orbit(0.0, 0.0, 3.0, size, size)
}

/// Failure 4: a low box whose top face (y = 0) the camera's rays graze, touching (a seam at
/// x = −0.45) a taller box that holds the isosurface, a sheet x ≈ −0.5 of a radial field centred
/// at x = 3.5. Toward its rim the sheet curves to within δ of the tall box's front face, so it
/// meets the domain boundary at a grazing angle: rays whose first inside sample lands past it
/// (ε = δ puts it up to δ deep) never bracket the crossing.
pub fn grazing_face_scene() -> Result<Scene> {
    let low = AnalyticSdf::Box {
        centre: [0.1, -0.3, 0.0],
        half_extents: [0.55, 0.3, 0.6],
    };
    let tall = AnalyticSdf::Box {
        centre: [-0.55, 0.1, 0.0],
        half_extents: [0.1, 0.5, 0.5],
    };
    let scene = Scene {
        value: ValueField::Analytic(AnalyticValue::Radial {
            centre: [3.5, 0.0, 0.0],
        }),
        domain: DomainSdf::Analytic(low.union(tall)),
        norm: unit_norm(2.5, 4.5),
        iso: 4.0,
        lipschitz: 1.0,
        step_delta: 1.0 / 64.0,
        bricks: None,
    };
    scene.validate()?;
    Ok(scene)
}

/// The camera of [`grazing_face_scene`]: a hair above the low box's top face, looking along it.
pub fn grazing_camera(size: u32) -> Camera {
    let eye = Vec3::new(2.5, 0.04, 0.0);
    Camera::look_at(eye, Vec3::new(-1.0, 0.04, 0.0), Vec3::Y, 30.0, size, size)
}

/// Failure 5: a domain network whose output is +0.3 everywhere (an empty domain).
pub fn empty_domain_net_scene() -> Result<Scene> {
    let mut net = DomainNet::zeros(DomainNetSpec {
        hidden_layers: 2,
        width: 4,
    });
    net.out.bias = vec![0.3];
    let scene = Scene {
        domain: DomainSdf::Net(net),
        ..Scene::tangle()
    };
    scene.validate()?;
    Ok(scene)
}
