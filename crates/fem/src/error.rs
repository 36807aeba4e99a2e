//! Errors of the `fem` crate: every variant says what was expected and what was found.

/// Everything that can go wrong while building or running an explicit FE model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FemError {
    #[error("unsupported dimension {0}: expected D = 2 (4-node quadrilaterals, plane strain) or D = 3 (8-node hexahedra)")]
    UnsupportedDimension(usize),
    #[error(
        "connectivity has {len} entries, expected a multiple of {per_element} nodes per element"
    )]
    ConnectivityLength { len: usize, per_element: usize },
    #[error(
        "element {element} refers to node {node}, expected an index below the node count {n_nodes}"
    )]
    BadNodeIndex {
        element: usize,
        node: usize,
        n_nodes: usize,
    },
    #[error("element {element} is inverted or degenerate: Jacobian determinant {det:e} at its corner (or Gauss point) {corner}, expected > 0 (corners must be ordered counter-clockwise / hexahedron bottom face counter-clockwise seen from the top)")]
    InvertedElement {
        element: usize,
        corner: usize,
        det: f64,
    },
    #[error("nodal mass {mass} kg on node {node}: expected a finite mass >= 0 on a node below the node count {n_nodes}")]
    BadNodalMass {
        node: usize,
        mass: f64,
        n_nodes: usize,
    },
    #[error("node {node} has a non-finite coordinate, expected finite coordinates in m")]
    NonFiniteNode { node: usize },
    #[error("set '{set}' refers to {kind} {index}, expected an index below {count}")]
    BadSetIndex {
        set: String,
        kind: &'static str,
        index: usize,
        count: usize,
    },
    #[error("unknown node set '{name}' (known: {known})")]
    UnknownNodeSet { name: String, known: String },
    #[error("unknown element set '{name}' (known: {known})")]
    UnknownElementSet { name: String, known: String },
    #[error("material of element set '{set}': {field} must be {expected}, found {found}")]
    InvalidMaterial {
        set: String,
        field: &'static str,
        expected: &'static str,
        found: f64,
    },
    #[error("element {element} has no material: expected it in one element set given to FeModel::add_part")]
    MissingMaterial { element: usize },
    #[error("element {element} has two materials (element sets '{first}' and '{second}'), expected exactly one")]
    DuplicateMaterial {
        element: usize,
        first: String,
        second: String,
    },
    #[error("{what}: component {component} out of range, expected 0..{dim}")]
    BadComponent {
        what: &'static str,
        component: usize,
        dim: usize,
    },
    #[error("node {node} component {component} is constrained twice with different motions, expected at most one prescribed velocity per degree of freedom (repeating Fixed is allowed)")]
    ConflictingConstraint { node: usize, component: usize },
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
    #[error("the solution became non-finite at step {step} (t = {time:e} s) with dt = {dt:e} s; the stable time step is {stable:e} s")]
    Unstable {
        step: u64,
        time: f64,
        dt: f64,
        stable: f64,
    },
    #[error("Gmsh file: {0}")]
    Gmsh(String),
}
