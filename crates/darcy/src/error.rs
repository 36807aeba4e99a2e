//! Errors of the Darcy filling solver: every variant says what was expected and what was found.

use thiserror::Error;

/// Everything that can go wrong when building a mesh, validating a problem or filling it.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DarcyError {
    /// A Gmsh file could not be read (truncated, unsupported version, bad section...).
    #[error("gmsh file, line {line}: {message}")]
    MeshFormat { line: usize, message: String },
    /// A Gmsh element is invalid (unknown node tag, unsupported type, bad shape).
    #[error("gmsh element tag {element_tag}: {message}")]
    MeshElement { element_tag: u64, message: String },
    /// An element refers to a node that does not exist.
    #[error("element {element}: node index {node} out of range (mesh has {node_count} nodes)")]
    NodeIndex {
        element: usize,
        node: usize,
        node_count: usize,
    },
    /// An element has (near) zero area/volume.
    #[error(
        "element {element} ({kind}) is degenerate: measure {measure:e} (expected > {threshold:e})"
    )]
    DegenerateElement {
        element: usize,
        kind: &'static str,
        measure: f64,
        threshold: f64,
    },
    /// An element has a negative Jacobian (tet with negative volume, self-intersecting quad).
    #[error(
        "element {element} ({kind}) is inverted: Jacobian determinant {jacobian:e} (expected > 0)"
    )]
    InvertedElement {
        element: usize,
        kind: &'static str,
        jacobian: f64,
    },
    /// A per-node or per-element field has the wrong length.
    #[error("field `{field}` has {found} entries, expected {expected}")]
    FieldLength {
        field: String,
        expected: usize,
        found: usize,
    },
    /// A node index given in a node set / inlet / vent is out of range.
    #[error("{owner}: node index {node} out of range (mesh has {node_count} nodes)")]
    NodeOutOfRange {
        owner: String,
        node: usize,
        node_count: usize,
    },
    /// An element index given in an element set is out of range.
    #[error("{owner}: element index {element} out of range (mesh has {element_count} elements)")]
    ElementOutOfRange {
        owner: String,
        element: usize,
        element_count: usize,
    },
    /// The permeability of an element (projected onto its plane for shells) is not SPD.
    #[error(
        "element {element}: permeability tensor is not symmetric positive definite ({reason})"
    )]
    NonSpdPermeability { element: usize, reason: String },
    /// Porosity outside (0, 1].
    #[error("element {element}: porosity {value} outside (0, 1]")]
    Porosity { element: usize, value: f64 },
    /// Shell thickness not positive.
    #[error("element {element}: thickness {value} m, expected > 0")]
    Thickness { element: usize, value: f64 },
    /// A scalar parameter is out of its range.
    #[error("parameter `{name}` = {value}: expected {expected}")]
    Parameter {
        name: String,
        expected: String,
        value: f64,
    },
    /// An inlet or vent without nodes.
    #[error("{owner} has no nodes")]
    EmptyNodeSet { owner: String },
    /// A named node/element set does not exist.
    #[error("no {what} set named `{name}` (available: {available})")]
    UnknownSet {
        what: &'static str,
        name: String,
        available: String,
    },
    /// The built-in mesher could not build the requested geometry.
    #[error("mesher: {0}")]
    Mesher(String),
    /// The sparse pressure solve failed (e.g. a filled region without any pressure condition).
    #[error("pressure solve at t = {time} s failed: {message}")]
    Solve { time: f64, message: String },
    /// `step` was called after the fill ended.
    #[error("the fill is already complete (t = {time} s)")]
    Finished { time: f64 },
}
