//! Verification cases of porous resin filling with SPH.

use crate::Case;

pub fn cases() -> Vec<Case> {
    Vec::new()
}
