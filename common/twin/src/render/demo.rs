//! A plausible arm shape without the physics, for benches, examples and
//! tests of the renderer: one constant-curvature arc hanging from the base,
//! a 30 mm beacon rod along the tip's tangent, and the three spheres.

use paul_common::msg::Spheres;

/// Length of the hanging arc (3 segments of 100 mm and their connectors), mm.
const ARC_MM: f64 = 360.0;
/// Beacon rod, mm.
const ROD_MM: f64 = 30.0;
/// Distance of the red and blue spheres from the green one, mm.
const ARM_SPREAD_MM: f64 = 30.0;

/// The backbone (base to tip, 5 mm steps) and sphere centres of an
/// arm bent by `bend_deg` in the vertical plane at azimuth `azimuth_deg`.
/// Green sits at the rod's end; red and blue 30 mm from it, at right angles
/// to each other and to the tip's tangent.
pub fn demo_arm(bend_deg: f64, azimuth_deg: f64) -> (Vec<[f64; 3]>, Spheres) {
    let theta = bend_deg.to_radians();
    let (sp, cp) = azimuth_deg.to_radians().sin_cos();
    let at = |s: f64| -> [f64; 3] {
        let (r, z) = if theta.abs() < 1e-9 {
            (0.0, -s)
        } else {
            let k = theta / ARC_MM;
            ((1.0 - (k * s).cos()) / k, -(k * s).sin() / k)
        };
        [r * cp, r * sp, z]
    };
    let n = (ARC_MM / 5.0) as usize;
    let backbone: Vec<[f64; 3]> = (0..=n).map(|i| at(i as f64 * 5.0)).collect();
    let (st, ct) = theta.sin_cos();
    let tangent = [st * cp, st * sp, -ct];
    let tip = at(ARC_MM);
    let green = add(tip, tangent, ROD_MM);
    // In the bending plane, perpendicular to the tangent; and out of it.
    let normal = [ct * cp, ct * sp, st];
    let binormal = [-sp, cp, 0.0];
    let spheres = Spheres {
        green,
        red: add(green, normal, ARM_SPREAD_MM),
        blue: add(green, binormal, ARM_SPREAD_MM),
    };
    (backbone, spheres)
}

fn add(p: [f64; 3], d: [f64; 3], s: f64) -> [f64; 3] {
    [p[0] + s * d[0], p[1] + s * d[1], p[2] + s * d[2]]
}
