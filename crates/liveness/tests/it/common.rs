//! The fixtures of the learned families, loaded once.

use ds_models::{LpvDs, LpvDsParameters, StableNode, StableNodeParameters};
use liveness::{Domain, Models};
use std::sync::OnceLock;

fn fixture<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let path = format!(
        "{}/../../fixtures/models/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The LPV-DS and Neural ODE learned on JShape.
pub fn learned() -> &'static (LpvDs<2>, StableNode<2>) {
    static MODELS: OnceLock<(LpvDs<2>, StableNode<2>)> = OnceLock::new();
    MODELS.get_or_init(|| {
        (
            LpvDs::new(fixture::<LpvDsParameters<2>>("lpvds_jshape.json")).unwrap(),
            StableNode::new(fixture::<StableNodeParameters>("node_jshape.json")).unwrap(),
        )
    })
}

/// The models as `cargo xtask liveness` passes them: the learned start box is the box of the
/// LPV-DS's Gaussian means grown by 10% on every side.
pub fn models() -> Models<'static> {
    let (lpvds, node) = learned();
    Models {
        lpvds: Some(lpvds),
        node: Some(node),
        learned_domain: Domain::around(&lpvds.parameters().means, 0.1).unwrap(),
    }
}
