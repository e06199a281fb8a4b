//! The per-vertex (μ, ν) map the coordinate-map network regresses, in the `map-mesh` JSON
//! format, and its identity hash (`coordmap_id`) that ties a model to the map it was trained on.

use std::path::Path;

use serde::Deserialize;

use crate::InferError;

/// Latitude μ and longitude ν per vertex of the atlas topology; `None` outside the mapped region.
#[derive(Debug, Clone, PartialEq)]
pub struct AtlasMap {
    pub north: u32,
    pub south: u32,
    pub latitude: Vec<Option<f64>>,
    pub longitude: Vec<Option<f64>>,
}

#[derive(Deserialize)]
struct MapJson {
    north: u32,
    south: u32,
    latitude: Vec<Option<f64>>,
    longitude: Vec<Option<f64>>,
}

impl AtlasMap {
    /// Parse the `map-mesh` JSON (`{"north", "south", "latitude", "longitude", ...}`); `origin`
    /// names the source in errors.
    pub fn from_json(origin: &str, text: &[u8]) -> Result<AtlasMap, InferError> {
        let j: MapJson = serde_json::from_slice(text)
            .map_err(|e| InferError::map(origin, format!("not a map-mesh JSON file ({e})")))?;
        let map = AtlasMap {
            north: j.north,
            south: j.south,
            latitude: j.latitude,
            longitude: j.longitude,
        };
        map.validate(origin)?;
        Ok(map)
    }

    /// A map from its parts, validated as a map file is (`origin` names them in errors).
    pub fn from_parts(
        origin: &str,
        north: u32,
        south: u32,
        latitude: Vec<Option<f64>>,
        longitude: Vec<Option<f64>>,
    ) -> Result<AtlasMap, InferError> {
        let map = AtlasMap {
            north,
            south,
            latitude,
            longitude,
        };
        map.validate(origin)?;
        Ok(map)
    }

    pub fn read(path: &Path) -> Result<AtlasMap, InferError> {
        let bytes = std::fs::read(path).map_err(|source| InferError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&path.display().to_string(), &bytes)
    }

    fn validate(&self, origin: &str) -> Result<(), InferError> {
        let n = self.latitude.len();
        if n == 0 || self.longitude.len() != n {
            return Err(InferError::map(
                origin,
                format!(
                    "latitude and longitude must have one entry per vertex (got {} and {})",
                    n,
                    self.longitude.len()
                ),
            ));
        }
        if self.north as usize >= n || self.south as usize >= n || self.north == self.south {
            return Err(InferError::map(
                origin,
                format!("invalid poles north {} / south {}", self.north, self.south),
            ));
        }
        for (i, (a, b)) in self.latitude.iter().zip(&self.longitude).enumerate() {
            if a.is_some() != b.is_some() {
                return Err(InferError::map(
                    origin,
                    format!("vertex {i} has only one of latitude / longitude"),
                ));
            }
            for x in a.iter().chain(b.iter()) {
                if !(x.is_finite() && (-1e-9..=1.0 + 1e-9).contains(x)) {
                    return Err(InferError::map(
                        origin,
                        format!("vertex {i} has a coordinate {x} outside [0, 1]"),
                    ));
                }
            }
        }
        if self.region().len() < 3 {
            return Err(InferError::map(origin, "fewer than 3 vertices are mapped"));
        }
        Ok(())
    }

    pub fn num_vertices(&self) -> usize {
        self.latitude.len()
    }

    /// The mapped vertices (both coordinates defined), ascending.
    pub fn region(&self) -> Vec<u32> {
        (0..self.latitude.len() as u32)
            .filter(|&i| {
                self.latitude[i as usize].is_some() && self.longitude[i as usize].is_some()
            })
            .collect()
    }

    /// `(μ, ν)` of a vertex, when it is mapped.
    #[inline]
    pub fn uv(&self, v: usize) -> Option<(f64, f64)> {
        Some((self.latitude[v]?, self.longitude[v]?))
    }
}

/// FNV-1a 64-bit over the little-endian bytes of north, south, the region size and sorted
/// indices, the triangle count and every triangle's indices (docs/model_contract.md), as
/// lowercase hex. A model trained on one map refuses a mesh whose topology or map differs.
pub fn coordmap_id(triangles: &[[u32; 3]], north: u32, south: u32, region: &[u32]) -> String {
    let mut sorted = region.to_vec();
    sorted.sort_unstable();
    let mut words = Vec::with_capacity(4 + sorted.len() + 3 * triangles.len());
    words.extend([north, south, sorted.len() as u32]);
    words.extend(&sorted);
    words.push(triangles.len() as u32);
    words.extend(triangles.iter().flatten());
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    format!("{:016x}", fnv1a64(&bytes))
}

/// FNV-1a, 64-bit (Fowler, Noll, Vo): xor each byte in, then multiply by the FNV prime.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
        // The id hashes u32 words little-endian: north = 1, south = 0, no region, no triangles.
        let bytes = [1u8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        assert_eq!(
            coordmap_id(&[], 1, 0, &[]),
            format!("{:016x}", fnv1a64(&bytes))
        );
    }

    #[test]
    fn id_depends_on_order_of_triangles_not_of_region() {
        let f = [[0, 1, 2], [2, 1, 3]];
        let a = coordmap_id(&f, 0, 3, &[0, 1, 2, 3]);
        assert_eq!(a, coordmap_id(&f, 0, 3, &[3, 1, 0, 2]));
        assert_ne!(a, coordmap_id(&[[2, 1, 3], [0, 1, 2]], 0, 3, &[0, 1, 2, 3]));
        assert_ne!(a, coordmap_id(&f, 3, 0, &[0, 1, 2, 3]));
        assert_ne!(a, coordmap_id(&f, 0, 3, &[0, 1, 2]));
        assert_eq!(a.len(), 16);
    }

    #[test]
    fn map_json_is_validated() {
        let ok = br#"{"north": 0, "south": 2, "latitude": [0, 0.5, 1, null], "longitude": [0.1, 0.2, 0.3, null], "meridian": []}"#;
        let m = AtlasMap::from_json("m.json", ok).unwrap();
        assert_eq!(m.region(), vec![0, 1, 2]);
        assert_eq!(m.uv(1), Some((0.5, 0.2)));
        assert_eq!(m.uv(3), None);
        let bad = [
            &br#"{"north": 0, "south": 2, "latitude": [0, 0.5, 1], "longitude": [0.1, 0.2]}"#[..],
            br#"{"north": 0, "south": 9, "latitude": [0, 0.5, 1], "longitude": [0.1, 0.2, 0.3]}"#,
            br#"{"north": 0, "south": 2, "latitude": [0, 1.5, 1], "longitude": [0.1, 0.2, 0.3]}"#,
            br#"{"north": 0, "south": 2, "latitude": [0, null, 1], "longitude": [0.1, 0.2, 0.3]}"#,
            br#"not json"#,
        ];
        for b in bad {
            let e = AtlasMap::from_json("m.json", b).unwrap_err();
            assert!(e.to_string().starts_with("m.json: "), "{e}");
        }
    }
}
