//! Coupled micro/nano scenes: an FE parent with SPH sub-domains exchanging
//! data through handshake regions. (Being built: see issue 4.)

use crate::case::{Case, CaseError, LoadedCase};
use crate::scene::Assembled;

/// Check the `[coupling]` tables of a coupled case.
pub fn validate(lc: &LoadedCase) -> Result<(), CaseError> {
    Err(CaseError::new(
        lc.file(),
        "kind",
        "coupled cases are not available in this build yet",
    ))
}

/// Build a coupled scene.
pub fn build(lc: &LoadedCase) -> Result<Assembled, CaseError> {
    validate(lc).map(|_| unreachable!())
}

/// Element + particle count estimate (memory check).
pub fn estimate_size(_case: &Case) -> usize {
    0
}
