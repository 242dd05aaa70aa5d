//! The derivative orders paths are evaluated to, apart from [`crate::path`] so that
//! [`crate::jet`] (which paths use) can size its series without depending on paths.

/// The highest derivative order any path in the toolkit is asked for:
/// the dynamic controller needs ξ''' and a body-frame offset one more of ξ₀.
pub const MAX_ORDER: usize = 4;
