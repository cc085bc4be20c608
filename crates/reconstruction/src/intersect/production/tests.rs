//! The production search against the reference: the windows find every
//! pair, the points are the reference's, a fan misses no ray.

use super::windows::Group;
use super::*;
use crate::intersect::pairs_reference;
use nalgebra::Unit;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `markers` random markers in the studio cylinder seen by a ring of
/// `cameras` (3 m out, 2.2 m up), 0.3 mm of noise on each ray, plus
/// `ghosts` random rays per camera; the last camera's rays start a
/// millimetre apart (no shared centre) when `scattered`.
fn scene(cameras: usize, markers: usize, ghosts: usize, scattered: bool, seed: u64) -> Vec<RayObs> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let c = Point3::new(0.605, 0.4235, 0.0);
    let points: Vec<Point3<f64>> = (0..markers)
        .map(|_| {
            let (r, a) = (
                rng.random::<f64>().sqrt(),
                rng.random::<f64>() * std::f64::consts::TAU,
            );
            c + Vector3::new(r * a.cos(), r * a.sin(), 0.1 + 1.9 * rng.random::<f64>())
        })
        .collect();
    let mut rays = Vec::new();
    for k in 0..cameras {
        let a = k as f64 / cameras as f64 * std::f64::consts::TAU;
        let origin = c + Vector3::new(3.0 * a.cos(), 3.0 * a.sin(), 2.2);
        let jitter = |rng: &mut ChaCha8Rng, s: f64| {
            Vector3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            ) * s
        };
        let mut push = |o: Point3<f64>, d: Vector3<f64>| {
            rays.push(RayObs {
                spotter_id: k as u16 + 1,
                origin_m: o,
                direction: Unit::new_normalize(d),
            });
        };
        for p in &points {
            let o = if scattered && k + 1 == cameras {
                origin + jitter(&mut rng, 0.002)
            } else {
                origin
            };
            push(o, (p + jitter(&mut rng, 0.0006)) - o);
        }
        for _ in 0..ghosts {
            let target = c + Vector3::new(0.0, 0.0, 1.0) + jitter(&mut rng, 2.0);
            push(origin, target - origin);
        }
    }
    rays
}

fn pair_set(pairs: &[Pair]) -> Vec<(usize, usize, Approach)> {
    let mut v: Vec<_> = pairs.iter().map(|p| (p.a, p.b, p.approach)).collect();
    v.sort_by_key(|x| (x.0, x.1));
    v
}

#[test]
fn the_windows_find_every_pair_the_reference_finds() {
    let cfg = IntersectConfig::default();
    for (cameras, markers, ghosts, scattered) in [
        (6, 13, 0, false),
        (6, 80, 3, false),
        (16, 40, 2, false),
        (4, 30, 0, true),
        // Few rays a spotter: every pair by the lines' distance.
        (8, 3, 1, false),
    ] {
        for seed in 0..3 {
            let rays = scene(cameras, markers, ghosts, scattered, seed);
            let reference = pair_set(&pairs_reference(&rays, &cfg));
            assert!(reference.len() >= markers, "a scene with meeting rays");
            assert_eq!(
                pair_set(&pairs(&rays, &cfg)),
                reference,
                "{cameras} cameras, {markers} markers, seed {seed}"
            );
        }
    }
}

#[test]
fn production_finds_the_references_points_on_clean_scenes() {
    let cfg = IntersectConfig::default();
    for (cameras, markers) in [(6, 13), (12, 30), (16, 13)] {
        let rays = scene(cameras, markers, 0, false, 5);
        let a = super::super::intersect(&rays, &cfg, super::super::Method::Reference);
        let b = intersect(&rays, &cfg);
        let case = format!("{cameras} cameras, {markers} markers");
        assert_eq!(a.twoway, b.twoway, "{case}");
        assert!(b.threeway.iter().all(|p| a.threeway.contains(p)), "{case}");
        // Left out only: chance meetings of rays of other points.
        for p in a.threeway.iter().filter(|p| !b.threeway.contains(p)) {
            assert!(
                p.rays
                    .iter()
                    .all(|r| b.threeway.iter().any(|q| q.rays.contains(r))),
                "{case}: {p:?} left out"
            );
        }
        let markers_found = b
            .threeway
            .iter()
            .filter(|p| p.rays.len() == cameras)
            .count();
        assert_eq!(markers_found, markers, "{case}");
    }
}

proptest! {
    #[test]
    fn a_fan_finds_every_ray_that_passes_near_a_point(
        seed in 0u64..1000,
        rays_n in 1usize..60,
        px in -1.5f64..2.5, py in -1.5f64..2.5, pz in -0.5f64..2.5,
        radius in 0.001f64..0.2,
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let origin = Point3::new(3.0, 0.5, 2.2);
        let rays: Vec<RayObs> = (0..rays_n)
            .map(|_| {
                let target = Point3::new(
                    rng.random::<f64>() * 4.0 - 1.5,
                    rng.random::<f64>() * 4.0 - 1.5,
                    rng.random::<f64>() * 3.0 - 0.5,
                );
                RayObs { spotter_id: 1, origin_m: origin, direction: Unit::new_normalize(target - origin) }
            })
            .collect();
        let group = Group { rays: (0..rays_n).collect(), origin, same_origin: true };
        let fan = Fan::new(&rays, &group);
        let p = Point3::new(px, py, pz);
        let mut found = Vec::new();
        fan.near(&p, radius, &mut found);
        for (i, r) in rays.iter().enumerate() {
            let v = p - r.origin_m;
            let along = v.dot(&r.direction);
            let off = (v - r.direction.into_inner() * along).norm();
            if along > 0.0 && off <= radius {
                prop_assert!(found.contains(&i), "ray {} passes {} m from the point", i, off);
            }
        }
    }
}
