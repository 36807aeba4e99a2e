//! Verification cases of the `contact` crate.

use crate::Case;

pub fn cases() -> Vec<Case> {
    Vec::new()
}
