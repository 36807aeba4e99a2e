//! Errors of the `contact` crate: every variant says what was expected and what was found.

/// Everything that can go wrong while building or evaluating a penalty contact.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContactError {
    #[error(
        "unsupported dimension {0}: expected D = 2 (segment faces) or D = 3 (quadrilateral faces)"
    )]
    UnsupportedDimension(usize),
    #[error("face {face} has {found} nodes, expected {expected} for D = {dim}")]
    FaceNodeCount {
        face: usize,
        expected: usize,
        found: usize,
        dim: usize,
    },
    #[error("face {face} refers to node {node}, expected an index below the node count {n_nodes}")]
    BadFaceNode {
        face: usize,
        node: usize,
        n_nodes: usize,
    },
    #[error("invalid {what}: expected {expected}, found {found}")]
    InvalidParameter {
        what: &'static str,
        expected: &'static str,
        found: f64,
    },
    #[error("{what} has length {found}, expected {expected}")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("{what} {index} is not finite (expected finite SI values)")]
    NonFinite { what: &'static str, index: usize },
    #[error("particle mass {index} is {found} kg, expected finite and > 0")]
    BadMass { index: usize, found: f64 },
    #[error(
        "FE node {node} carries contact stiffness but has mass {found} kg, expected finite and > 0"
    )]
    BadNodeMass { node: usize, found: f64 },
    #[error("contact pair refers to particle {particle} and face {face}, expected indices below {n_particles} particles and {n_faces} faces")]
    BadPair {
        particle: usize,
        face: usize,
        n_particles: usize,
        n_faces: usize,
    },
    #[error("face set: {0}")]
    Mesh(#[from] fem::FemError),
}
