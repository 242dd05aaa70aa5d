//! The paper's conditions on the patrol, as property tests in `cargo test`.

use std::sync::LazyLock;

use formation_core::Scenario;
use formation_verify::testing::*;
use formation_verify::VerifyOptions;
use patrol::{mass_bounds, patrol};
use proptest::prelude::*;

static PATROL: LazyLock<Scenario> = LazyLock::new(patrol);

proptest! {
    /// (19): V̇ = rhs(19) ≤ 0 at every state within 2 (m, rad) of the formation.
    #[test]
    fn lyapunov_decreases_near_the_formation(state in states_near_formation(&PATROL, 2.0)) {
        assert_lyapunov_decrease(&PATROL, &state)?;
    }

    /// (19) from every start in the declared box.
    #[test]
    fn lyapunov_decreases_from_the_start_box(state in states_in_start_box(&PATROL)) {
        assert_lyapunov_decrease(&PATROL, &state)?;
    }

    /// Section 5 (a)–(d): the projection keeps the mass estimate in its bounds.
    #[test]
    fn projection_properties_hold((pi, estimate) in projection_inputs(mass_bounds())) {
        assert_projection_properties(&mass_bounds(), pi, estimate)?;
    }
}

/// Every applicable claim of `formation verify` is proved or held (fewer samples
/// than the default 10000, to keep CI short).
#[test]
fn claims_hold() {
    let options = VerifyOptions { samples: Some(1000), ..VerifyOptions::default() };
    assert_claims_hold(&PATROL, &options).unwrap();
}
