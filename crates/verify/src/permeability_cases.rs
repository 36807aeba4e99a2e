//! Verification cases of virtual permeability (periodic unit cells).

use crate::Case;

pub fn cases() -> Vec<Case> {
    Vec::new()
}
