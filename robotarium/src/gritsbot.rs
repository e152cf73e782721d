//! The GRITSbot as the Robotarium's simulator (`rps`) models it: a unicycle stepped at the
//! testbed's time step, its speed and wheel limits, and the near-identity map that turns the
//! single-integrator velocity a robot wants into (v, omega).
//!
//! ```
//! use robotarium::gritsbot::{si_point, si_to_uni, unicycle_step, Pose, PROJECTION_DISTANCE};
//! let pose: Pose = [0.0, 0.0, 0.0];
//! let (v, w) = si_to_uni([0.1, 0.0], pose, PROJECTION_DISTANCE); // straight ahead
//! assert_eq!((v, w), (0.1, 0.0));
//! let next = unicycle_step(pose, v, w);
//! assert!((next[0] - 0.0033).abs() < 1e-15);
//! assert_eq!(si_point(pose, PROJECTION_DISTANCE), [0.05, 0.0]);
//! ```

/// A robot's pose: centre x, y (m) and heading theta (rad, in (-pi, pi]).
pub type Pose = [f64; 3];

/// Seconds per Robotarium iteration (`time_step`).
pub const DT: f64 = 0.033;
/// The robot's diameter (m).
pub const ROBOT_DIAMETER: f64 = 0.11;
/// Wheel radius (m).
pub const WHEEL_RADIUS: f64 = 0.016;
/// Distance between the wheels (m).
pub const BASE_LENGTH: f64 = 0.105;
/// The linear speed limit (m/s).
pub const MAX_LINEAR_VELOCITY: f64 = 0.2;
/// The angular speed limit of `set_velocities` (rad/s): 2 (r / d) (v_max / r), about 3.64.
pub const MAX_ANGULAR_VELOCITY: f64 = 2.0 * (WHEEL_RADIUS / ROBOT_DIAMETER) * (MAX_LINEAR_VELOCITY / WHEEL_RADIUS);
/// A wheel's speed limit (rad/s): v_max / r = 12.5; above it `rps` counts an actuator error.
pub const MAX_WHEEL_VELOCITY: f64 = MAX_LINEAR_VELOCITY / WHEEL_RADIUS;
/// How far ahead of the centre the controlled point lies (m), as `create_si_to_uni_mapping`.
pub const PROJECTION_DISTANCE: f64 = 0.05;
/// The map's cap on omega (rad/s), `create_si_to_uni_mapping`'s default.
pub const ANGULAR_VELOCITY_LIMIT: f64 = std::f64::consts::PI;

/// One Robotarium iteration of a unicycle at `pose` driven at (v, omega), as `rps`'s `step()`:
/// x += dt cos(theta) v, y += dt sin(theta) v, theta += dt omega, wrapped by atan2.
pub fn unicycle_step(pose: Pose, v: f64, omega: f64) -> Pose {
    let [x, y, th] = pose;
    let th2 = th + DT * omega;
    [x + DT * th.cos() * v, y + DT * th.sin() * v, th2.sin().atan2(th2.cos())]
}

/// `set_velocities`' thresholds: |v| at most the linear limit, |omega| at most the angular one.
pub fn clip_velocities(v: f64, omega: f64) -> (f64, f64) {
    let clip = |x: f64, m: f64| if x.abs() > m { m * x.signum() } else { x };
    (clip(v, MAX_LINEAR_VELOCITY), clip(omega, MAX_ANGULAR_VELOCITY))
}

/// The wheel speeds (left, right; rad/s) of (v, omega), as `rps`'s `_uni_to_diff`.
pub fn wheel_speeds(v: f64, omega: f64) -> (f64, f64) {
    let (r, l) = (WHEEL_RADIUS, BASE_LENGTH);
    ((2.0 * v - l * omega) / (2.0 * r), (2.0 * v + l * omega) / (2.0 * r))
}

/// The distance between the wheels in the current Robotarium (m): its actuator check uses it,
/// the PyPI simulator's uses [`BASE_LENGTH`]; the wheel limit keeps to the wider, so both pass.
pub const CURRENT_BASE_LENGTH: f64 = 0.11;

/// (v, omega) scaled down together until neither wheel exceeds [`MAX_WHEEL_VELOCITY`] (at
/// either base length, and a hair below, so that rounding cannot tip a wheel over): the
/// robot keeps its path's curvature and slows down, and the Robotarium counts no actuator
/// error.
pub fn wheel_limit(v: f64, omega: f64) -> (f64, f64) {
    let (r, l) = (WHEEL_RADIUS, CURRENT_BASE_LENGTH.max(BASE_LENGTH));
    let m = ((2.0 * v - l * omega) / (2.0 * r)).abs().max(((2.0 * v + l * omega) / (2.0 * r)).abs());
    if m > MAX_WHEEL_VELOCITY {
        let s = MAX_WHEEL_VELOCITY / m * (1.0 - 1e-12);
        (v * s, omega * s)
    } else {
        (v, omega)
    }
}

/// The single-integrator point a unicycle at `pose` controls: `d` ahead of its centre
/// (`uni_to_si_states`).
pub fn si_point(pose: Pose, d: f64) -> [f64; 2] {
    [pose[0] + d * pose[2].cos(), pose[1] + d * pose[2].sin()]
}

/// The unicycle command (v, omega) that moves the point `d` ahead of the centre at the
/// single-integrator velocity `dxi` (`create_si_to_uni_mapping`'s map, omega capped at
/// [`ANGULAR_VELOCITY_LIMIT`]).
pub fn si_to_uni(dxi: [f64; 2], pose: Pose, d: f64) -> (f64, f64) {
    let (c, s) = (pose[2].cos(), pose[2].sin());
    let v = c * dxi[0] + s * dxi[1];
    let w = (1.0 / d) * (-s * dxi[0] + c * dxi[1]);
    (v, w.clamp(-ANGULAR_VELOCITY_LIMIT, ANGULAR_VELOCITY_LIMIT))
}

/// The point of `pose` that the current Robotarium's collision check uses: 0.025 m ahead of
/// the centre; two such points closer than [`STRICT_COLLISION_DIAMETER`] are a collision.
pub fn strict_collision_point(pose: Pose) -> [f64; 2] {
    si_point(pose, STRICT_COLLISION_OFFSET)
}

/// The current Robotarium's collision offset (m).
pub const STRICT_COLLISION_OFFSET: f64 = 0.025;
/// The current Robotarium's collision diameter (m).
pub const STRICT_COLLISION_DIAMETER: f64 = 0.135;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wheel_limit_keeps_the_curvature_and_meets_the_limit() {
        let (v, w) = wheel_limit(0.1, 3.0);
        let (a, b) = wheel_speeds(v, w);
        assert!(a.abs().max(b.abs()) < MAX_WHEEL_VELOCITY, "the PyPI check passes");
        let wide = |v: f64, w: f64| (2.0 * v + CURRENT_BASE_LENGTH * w) / (2.0 * WHEEL_RADIUS);
        assert!(wide(v, w) < MAX_WHEEL_VELOCITY && wide(v, w) > MAX_WHEEL_VELOCITY * (1.0 - 1e-9), "the current one too, at its limit");
        assert!((w / v - 30.0).abs() < 1e-12);
        assert_eq!(wheel_limit(0.1, 0.5), (0.1, 0.5), "within the limit nothing changes");
    }

    #[test]
    fn the_map_turns_towards_a_sideways_velocity() {
        let (v, w) = si_to_uni([0.0, 0.01], [0.0, 0.0, 0.0], PROJECTION_DISTANCE);
        assert_eq!(v, 0.0);
        assert!((w - 0.2).abs() < 1e-15);
        // a large sideways wish is capped at pi
        assert_eq!(si_to_uni([0.0, -1.0], [0.0, 0.0, 0.0], PROJECTION_DISTANCE).1, -ANGULAR_VELOCITY_LIMIT);
    }

    #[test]
    fn headings_stay_wrapped() {
        let p = unicycle_step([0.0, 0.0, 3.1], 0.0, 3.0);
        assert!(p[2] < 0.0 && p[2] > -std::f64::consts::PI, "{p:?}");
    }
}
