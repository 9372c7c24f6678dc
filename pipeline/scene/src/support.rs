//! Whether pressing an object tips it: the support rule shared by the scene source's labels
//! and the picking benchmark's execution model (its rule 4).
//!
//! The cup pushes down with the approach force at the grasp centre before the seal forms. The
//! object stays put when the resultant of that push and its weight (at the centre of mass)
//! falls inside its support polygon, the convex hull of where it is held from below
//! ([`crate::physics::Physics::support_points`]), by at least [`SUPPORT_MARGIN_M`]. Otherwise
//! it tips, and the grasp fails however good its seal would have been.

use crate::field::TrueObject;
use suction_grasp::math::Vec2;

/// How far inside the support polygon the load must fall by default (m).
pub const SUPPORT_MARGIN_M: f64 = 0.002;

/// Convex hull of 2D points, counter-clockwise (Andrew's monotone chain).
pub fn convex_hull_2d(points: &[Vec2]) -> Vec<Vec2> {
    let mut p: Vec<Vec2> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: Vec2, a: Vec2, b: Vec2| (a - o).perp_dot(b - o);
    let mut hull: Vec<Vec2> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vec2>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Signed distance (m) from `q` to the boundary of the convex polygon `hull` (positive
/// inside); for fewer than three points, minus the distance to the point or segment.
pub fn inside_distance(hull: &[Vec2], q: Vec2) -> f64 {
    match hull.len() {
        0 => f64::NEG_INFINITY,
        1 => -(q - hull[0]).length(),
        2 => {
            let (a, b) = (hull[0], hull[1]);
            let t = ((q - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
            -(q - (a + (b - a) * t)).length()
        }
        n => (0..n)
            .map(|i| {
                let (a, b) = (hull[i], hull[(i + 1) % n]);
                (b - a).perp_dot(q - a) / (b - a).length()
            })
            .fold(f64::INFINITY, f64::min),
    }
}

/// How far (m) inside the support polygon `hull` of `object` (the [`convex_hull_2d`] of its
/// support points, made once per object however many pushes are tested) the resultant of its
/// weight and a push of `approach_force_n` down at `xy` falls: negative outside, minus
/// infinity when nothing holds it from below.
pub fn support_inside(
    object: &TrueObject<'_>,
    hull: &[Vec2],
    xy: Vec2,
    approach_force_n: f64,
) -> f64 {
    let w = object.mass_kg * suction_grasp::hold::G;
    let com = object.center_of_mass().truncate();
    let resultant = (com * w + xy * approach_force_n) / (w + approach_force_n);
    inside_distance(hull, resultant)
}

/// Whether pushing `object` at `xy` tips it, given its support points `support`:
/// [`support_inside`] falls short of `margin_m`. Returns how far short (m; infinite when
/// nothing supports it).
pub fn tips(
    object: &TrueObject<'_>,
    support: &[Vec2],
    xy: Vec2,
    approach_force_n: f64,
    margin_m: f64,
) -> Option<f64> {
    let inside = support_inside(object, &convex_hull_2d(support), xy, approach_force_n);
    (inside < margin_m).then_some(margin_m - inside)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hull_drops_inner_points_and_the_distance_is_signed() {
        let square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.5, 0.5), (0.2, 0.7)]
            .map(|(x, y)| Vec2::new(x, y));
        let hull = convex_hull_2d(&square);
        assert_eq!(hull.len(), 4);
        assert!((inside_distance(&hull, Vec2::new(0.5, 0.25)) - 0.25).abs() < 1e-12);
        assert!((inside_distance(&hull, Vec2::new(1.5, 0.5)) + 0.5).abs() < 1e-12);
        assert_eq!(inside_distance(&[], Vec2::ZERO), f64::NEG_INFINITY);
        let segment = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0)];
        assert!((inside_distance(&segment, Vec2::new(0.5, 0.1)) + 0.1).abs() < 1e-12);
    }
}
