//! The merge's grid: clusters filed by the cell of their first centroid,
//! so the cluster a new point merges with is found in O(1).

use std::collections::HashMap;

use nalgebra::Vector3;

use crate::intersect::Cluster;

/// Clusters filed by the cell of their first centroid, a cell packed into
/// one u64. Cells are four merge distances wide, so the 2 x 2 x 2 cells
/// around a query hold every cluster filed within two merge distances: a
/// centroid that drifted up to one merge distance from where it was filed
/// is still found. Each cell holds the head of a list threaded through
/// `next`, so filing allocates nothing per cell.
#[derive(Debug, Default)]
pub(super) struct Grid {
    pub(super) heads: HashMap<u64, u32, std::hash::BuildHasherDefault<CellHasher>>,
    pub(super) next: Vec<u32>,
    pub(super) size: f64,
}

const END: u32 = u32::MAX;

/// `floor` as an integer without the libm call.
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t - 1 } else { t }
}

impl Grid {
    fn cell(&self, p: &Vector3<f64>) -> [i64; 3] {
        [
            floor_i64(p.x / self.size),
            floor_i64(p.y / self.size),
            floor_i64(p.z / self.size),
        ]
    }

    fn key(c: [i64; 3]) -> u64 {
        let part = |v: i64| (v.wrapping_add(1 << 20) as u64) & 0x1f_ffff;
        (part(c[0]) << 42) | (part(c[1]) << 21) | part(c[2])
    }

    /// The earliest cluster whose running centroid lies within `d` of `c`.
    pub(super) fn find(&self, clusters: &[Cluster], c: &Vector3<f64>, d: f64) -> Option<usize> {
        let home = self.cell(&c.add_scalar(-2.0 * d));
        let mut found: Option<usize> = None;
        for dx in 0..=1 {
            for dy in 0..=1 {
                for dz in 0..=1 {
                    let key = Grid::key([home[0] + dx, home[1] + dy, home[2] + dz]);
                    let mut k = self.heads.get(&key).copied().unwrap_or(END);
                    while k != END {
                        let ku = k as usize;
                        if (clusters[ku].centroid() - c).norm() < d && found.is_none_or(|f| ku < f)
                        {
                            found = Some(ku);
                        }
                        k = self.next[ku];
                    }
                }
            }
        }
        found
    }

    /// Files cluster `k` (the next one: clusters are filed in order).
    pub(super) fn file(&mut self, c: &Vector3<f64>, k: usize) {
        let key = Grid::key(self.cell(c));
        let head = self.heads.entry(key).or_insert(END);
        self.next.push(*head);
        *head = k as u32;
    }
}

/// Fibonacci hashing of the packed cell key: grid lookups are the hot
/// path, and the keys come from our own arithmetic, so no DoS-resistant
/// hash is needed.
#[derive(Debug, Default)]
pub(super) struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0 ^ v).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}
