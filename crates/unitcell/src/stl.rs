//! Closed triangulated surfaces (STL, ASCII or binary) and their inside test.

use crate::UnitCellError;

/// A triangulated surface (m); the triangles' orientation does not matter for the inside test.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TriangleMesh {
    pub triangles: Vec<[[f64; 3]; 3]>,
}

impl TriangleMesh {
    /// Parses an STL file: binary (80-byte header, u32 count, 50 bytes per facet) when the size
    /// matches the count, ASCII (`solid .. facet .. vertex x y z .. endsolid`) otherwise.
    pub fn from_stl(bytes: &[u8]) -> Result<Self, UnitCellError> {
        if bytes.len() >= 84 {
            let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
            if bytes.len() == 84 + 50 * n {
                return Ok(Self::from_binary(&bytes[84..], n));
            }
        }
        let text = std::str::from_utf8(bytes).map_err(|_| {
            UnitCellError::Geometry(format!(
                "STL of {} bytes is neither binary (84 + 50 n bytes) nor ASCII text",
                bytes.len()
            ))
        })?;
        Self::from_ascii(text)
    }

    fn from_binary(body: &[u8], n: usize) -> Self {
        let f = |o: usize| f32::from_le_bytes([body[o], body[o + 1], body[o + 2], body[o + 3]]);
        let triangles = (0..n)
            .map(|t| {
                let base = 50 * t + 12;
                std::array::from_fn(|v| std::array::from_fn(|k| f(base + 12 * v + 4 * k) as f64))
            })
            .collect();
        Self { triangles }
    }

    fn from_ascii(text: &str) -> Result<Self, UnitCellError> {
        let mut words = text.split_whitespace();
        if words.next().map(|w| w.to_ascii_lowercase()) != Some("solid".into()) {
            return Err(UnitCellError::Geometry(
                "ASCII STL must start with `solid`".into(),
            ));
        }
        let mut vertices: Vec<[f64; 3]> = Vec::new();
        let mut triangles = Vec::new();
        for (line, l) in (1usize..).zip(text.lines()) {
            let mut w = l.split_whitespace();
            if w.next().map(|s| s.eq_ignore_ascii_case("vertex")) == Some(true) {
                let mut v = [0.0; 3];
                for x in &mut v {
                    *x = w.next().and_then(|s| s.parse().ok()).ok_or_else(|| {
                        UnitCellError::Geometry(format!(
                            "ASCII STL line {line}: expected `vertex x y z`, found `{}`",
                            l.trim()
                        ))
                    })?;
                }
                vertices.push(v);
            } else if l.trim_start().to_ascii_lowercase().starts_with("endfacet") {
                if vertices.len() != 3 {
                    return Err(UnitCellError::Geometry(format!(
                        "ASCII STL line {line}: a facet needs 3 vertices, found {}",
                        vertices.len()
                    )));
                }
                triangles.push([vertices[0], vertices[1], vertices[2]]);
                vertices.clear();
            }
        }
        if triangles.is_empty() {
            return Err(UnitCellError::Geometry("ASCII STL holds no facet".into()));
        }
        Ok(Self { triangles })
    }

    /// Generalised winding number of the surface around `x` (Jacobson et al. 2013): the sum of
    /// the signed solid angles of the triangles (Van Oosterom & Strackee 1983) over `4 pi`;
    /// +-1 inside a closed surface, 0 outside.
    pub fn winding_number(&self, x: [f64; 3]) -> f64 {
        let sub = |a: [f64; 3]| [a[0] - x[0], a[1] - x[1], a[2] - x[2]];
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let norm = |a: [f64; 3]| dot(a, a).sqrt();
        let mut omega = 0.0;
        for t in &self.triangles {
            let (a, b, c) = (sub(t[0]), sub(t[1]), sub(t[2]));
            let (la, lb, lc) = (norm(a), norm(b), norm(c));
            let cross = [
                b[1] * c[2] - b[2] * c[1],
                b[2] * c[0] - b[0] * c[2],
                b[0] * c[1] - b[1] * c[0],
            ];
            let num = dot(a, cross);
            let den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
            omega += 2.0 * num.atan2(den);
        }
        omega / (4.0 * std::f64::consts::PI)
    }

    /// True when `x` (m) is inside the closed surface (|winding number| > 1/2).
    pub fn contains(&self, x: [f64; 3]) -> bool {
        self.winding_number(x).abs() > 0.5
    }

    /// Writes the mesh as binary STL (for tests and tools).
    pub fn to_binary_stl(&self) -> Vec<u8> {
        let mut out = vec![0u8; 80];
        out.extend_from_slice(&(self.triangles.len() as u32).to_le_bytes());
        for t in &self.triangles {
            out.extend_from_slice(&[0u8; 12]);
            for v in t {
                for x in v {
                    out.extend_from_slice(&(*x as f32).to_le_bytes());
                }
            }
            out.extend_from_slice(&[0u8; 2]);
        }
        out
    }

    /// The closed surface of the box `min..max` (m), 12 triangles.
    pub fn cuboid(min: [f64; 3], max: [f64; 3]) -> Self {
        let p = |i: usize| {
            [
                if i & 1 == 0 { min[0] } else { max[0] },
                if i & 2 == 0 { min[1] } else { max[1] },
                if i & 4 == 0 { min[2] } else { max[2] },
            ]
        };
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut triangles = Vec::new();
        for q in quads {
            triangles.push([p(q[0]), p(q[1]), p(q[2])]);
            triangles.push([p(q[0]), p(q[2]), p(q[3])]);
        }
        Self { triangles }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_round_trip_and_inside() {
        let m = TriangleMesh::cuboid([0.2, 0.2, 0.2], [0.8, 0.6, 0.7]);
        let back = TriangleMesh::from_stl(&m.to_binary_stl()).unwrap();
        assert_eq!(back.triangles.len(), 12);
        assert!((back.winding_number([0.5, 0.4, 0.5]).abs() - 1.0).abs() < 1e-6);
        assert!(back.winding_number([0.9, 0.4, 0.5]).abs() < 1e-6);
        assert!(!back.contains([0.5, 0.65, 0.5]));
    }

    #[test]
    fn ascii_parse_and_errors() {
        let m = TriangleMesh::cuboid([0.0; 3], [1.0; 3]);
        let mut s = String::from("solid box\n");
        for t in &m.triangles {
            s.push_str(" facet normal 0 0 0\n  outer loop\n");
            for v in t {
                s.push_str(&format!("   vertex {} {} {}\n", v[0], v[1], v[2]));
            }
            s.push_str("  endloop\n endfacet\n");
        }
        s.push_str("endsolid box\n");
        let a = TriangleMesh::from_stl(s.as_bytes()).unwrap();
        assert_eq!(a, m);
        let e = TriangleMesh::from_stl(b"solid x\n facet\n vertex 1 2\n endfacet\n").unwrap_err();
        assert!(e.to_string().contains("vertex x y z"), "{e}");
        assert!(TriangleMesh::from_stl(b"hello").is_err());
    }
}
