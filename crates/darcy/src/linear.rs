//! Sparse SPD pressure system on the filled region: the full-mesh conductance matrix is
//! assembled once; each step extracts the rows/columns of the unknown nodes and factorises them
//! with faer's supernodal Cholesky (a factorisation is reused while the unknown set is unchanged).
//! The fill-reducing ordering (AMD) is computed once for the whole mesh and restricted to each
//! step's unknowns, so a step pays only the symbolic elimination tree and the numeric factor.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::perm::PermRef;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

use crate::Mesh;

/// Symmetric conductance matrix of the whole mesh in compressed-column form (full pattern).
pub(crate) struct Conductance {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    pub values: Vec<f64>,
    /// AMD elimination order of the whole mesh: `order[k]` is the k-th node eliminated.
    pub order: Vec<usize>,
}

impl Conductance {
    /// Assembles `sum_e S_e` (element conductances `S_e`, m^3/(Pa s)).
    pub fn assemble(mesh: &Mesh, element_matrices: &[[[f64; 4]; 4]]) -> Conductance {
        let n = mesh.nodes.len();
        let mut neighbours: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
        for el in &mesh.elements {
            for &a in el.nodes() {
                for &b in el.nodes() {
                    neighbours[b].push(a);
                }
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for col in neighbours.iter_mut() {
            col.sort_unstable();
            col.dedup();
            row_idx.extend_from_slice(col);
            col_ptr.push(row_idx.len());
        }
        let mut values = vec![0.0; row_idx.len()];
        for (el, s) in mesh.elements.iter().zip(element_matrices) {
            let nodes = el.nodes();
            for (lb, &b) in nodes.iter().enumerate() {
                let col = &row_idx[col_ptr[b]..col_ptr[b + 1]];
                for (la, &a) in nodes.iter().enumerate() {
                    let k = col
                        .binary_search(&a)
                        .expect("pattern holds every element pair");
                    values[col_ptr[b] + k] += s[la][lb];
                }
            }
        }
        let order = amd_order(n, &col_ptr, &row_idx);
        Conductance {
            n,
            col_ptr,
            row_idx,
            values,
            order,
        }
    }

    /// `y = A x`.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        for (j, yj) in y.iter_mut().enumerate() {
            let mut s = 0.0;
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                s += self.values[k] * x[self.row_idx[k]];
            }
            *yj = s; // symmetric: column j = row j
        }
    }

    /// Neighbours of node `j` (including itself).
    pub fn neighbours(&self, j: usize) -> &[usize] {
        &self.row_idx[self.col_ptr[j]..self.col_ptr[j + 1]]
    }
}

/// AMD ordering of a symmetric pattern (identity if AMD fails, e.g. out of memory).
fn amd_order(n: usize, col_ptr: &[usize], row_idx: &[usize]) -> Vec<usize> {
    let identity: Vec<usize> = (0..n).collect();
    if n == 0 {
        return identity;
    }
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let sym = SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx);
    let Ok(mut mem) = MemBuffer::try_new(amd::order_scratch::<usize>(n, row_idx.len())) else {
        return identity;
    };
    match amd::order(
        &mut perm,
        &mut perm_inv,
        sym,
        amd::Control::default(),
        MemStack::new(&mut mem),
    ) {
        Ok(_) => perm,
        Err(_) => identity,
    }
}

/// The factorised reduced system of one unknown set.
pub(crate) struct ReducedSystem {
    /// dof index per node (`usize::MAX` for Dirichlet nodes).
    pub dof: Vec<usize>,
    symbolic: SymbolicCholesky<usize>,
    values: Vec<f64>,
}

impl ReducedSystem {
    /// Extracts and factorises the unknown rows/columns (`dof[i] != usize::MAX`).
    /// `par`: parallelism of the numeric factorisation (`Par::Seq` or `Par::rayon(n)`).
    pub fn factorize(
        a: &Conductance,
        dof: Vec<usize>,
        n_dof: usize,
        par: Par,
    ) -> Result<ReducedSystem, String> {
        let mut col_ptr = Vec::with_capacity(n_dof + 1);
        let mut row_idx = Vec::new();
        let mut values = Vec::new();
        col_ptr.push(0usize);
        for j in 0..a.n {
            if dof[j] == usize::MAX {
                continue;
            }
            for k in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[k];
                if i >= j && dof[i] != usize::MAX {
                    row_idx.push(dof[i]);
                    values.push(a.values[k]);
                }
            }
            col_ptr.push(row_idx.len());
        }
        // The global elimination order restricted to the unknowns.
        let fwd: Vec<usize> = a
            .order
            .iter()
            .filter(|&&node| dof[node] != usize::MAX)
            .map(|&node| dof[node])
            .collect();
        let mut inv = vec![0usize; n_dof];
        for (k, &d) in fwd.iter().enumerate() {
            inv[d] = k;
        }
        let perm = PermRef::new_checked(&fwd, &inv, n_dof);
        let sym = SymbolicSparseColMatRef::new_checked(n_dof, n_dof, &col_ptr, None, &row_idx);
        let mat = SparseColMatRef::new(sym, &values);
        let symbolic = factorize_symbolic_cholesky(
            sym,
            Side::Lower,
            SymmetricOrdering::Custom(perm),
            Default::default(),
        )
        .map_err(|e| format!("symbolic Cholesky: {e:?}"))?;
        let mut l_values = vec![0.0; symbolic.len_val()];
        let mut mem = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|e| format!("Cholesky workspace: {e:?}"))?;
        symbolic
            .factorize_numeric_llt::<f64>(&mut l_values, mat, Side::Lower, Default::default(), par, MemStack::new(&mut mem), Default::default())
            .map_err(|e| format!("numeric Cholesky ({n_dof} unknowns): {e:?} (a filled region without any imposed pressure?)"))?;
        Ok(ReducedSystem {
            dof,
            symbolic,
            values: l_values,
        })
    }

    /// Solves in place: `rhs` (length n_dof) becomes the solution.
    pub fn solve(&self, rhs: &mut [f64]) {
        let n = rhs.len();
        let par = Par::Seq;
        let mut mem = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(1, par));
        let m = MatMut::from_column_major_slice_mut(rhs, n, 1);
        LltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            m,
            par,
            MemStack::new(&mut mem),
        );
    }
}
