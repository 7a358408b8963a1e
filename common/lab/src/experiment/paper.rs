//! The paper's figures (section 5 of García-Samartín, Rieker and
//! Barrientos), set beside ours in every report.

/// Forward model on 40 points: mean, median, standard deviation, mm.
pub const FK_MEAN_MM: f64 = 4.27;
pub const FK_MEDIAN_MM: f64 = 2.72;
pub const FK_STD_MM: f64 = 1.99;
/// Inverse model: mean, median, standard deviation, mm.
pub const IK_MEAN_MM: f64 = 10.78;
pub const IK_MEDIAN_MM: f64 = 9.22;
pub const IK_STD_MM: f64 = 5.98;
/// Plane experiment with the tip held parallel: every error below this, mm.
pub const IK_PLANE_PARALLEL_MAX_MM: f64 = 7.0;
/// Plane experiment without the constraint: accuracy, mm.
pub const IK_PLANE_FREE_MM: f64 = 20.0;
/// Payload experiment: the grams and the mean errors, mm.
pub const PAYLOAD_G: [f64; 4] = [55.0, 90.0, 130.0, 155.0];
pub const PAYLOAD_MEAN_MM: [f64; 4] = [5.11, 4.40, 8.61, 10.01];
/// Bending of one segment at full inflation, degrees.
pub const BENDING_MAX_DEG: f64 = 40.0;
/// Three-segment workspace box, mm, and the Euler angle ranges (Z, Y, X), degrees.
pub const WORKSPACE_BOX_MM: [f64; 3] = [200.0, 200.0, 100.0];
pub const WORKSPACE_EULER_DEG: [[f64; 2]; 3] = [[37.0, 111.0], [-42.0, 40.0], [-130.0, 57.0]];
/// The factors the paper found at 1.2 bar.
pub const DEFLATION_FACTOR: f64 = 1.45;
pub const TRANSITION_FACTOR: f64 = 1.2;
