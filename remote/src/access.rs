//! The head's Zenoh access control on mutual TLS (QUIC) links: deny by default; each certificate
//! may query only its own role's services, and no peer may declare a queryable,
//! publish or subscribe, so no peer can answer in the head's place or relay another.
//!
//! | certificate | may query |
//! | --- | --- |
//! | `actor-N` (N a remote actor id) | `config`, `weights`, `actor/N/*` |
//! | `learner` (with `--remote-learner`) | `config`, `learner/*` |
//!
//! Zenoh drops a message that no rule allows before it reaches the bridge; the
//! sender sees no answer. On plain TCP (loopback, or `--insecure-plaintext`) no peer
//! has an identity: every peer may query, and none may declare, publish or subscribe.

use serde_json::{Value, json};
use unload_launcher::zenoh_link::{CertRole, Protocol};

use super::wire::actor_key;

/// The key expressions `role` may query (the head answers on the same keys).
pub fn allowed_keys(role: CertRole) -> Vec<String> {
    let own = match role {
        CertRole::Head => return Vec::new(),
        CertRole::Actor(id) => vec![super::key("weights"), super::key(&actor_key(id, "*"))],
        CertRole::Learner => vec![super::key(super::learner_host::LEARNER_KEYS)],
    };
    std::iter::once(super::key("config")).chain(own).collect()
}

/// What peers may send on plain TCP: everything but declarations, publications and
/// subscriptions.
const PLAINTEXT_DENIED: [&str; 7] = [
    "declare_queryable",
    "declare_subscriber",
    "put",
    "delete",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

/// The `access_control` section of the head's Zenoh config on a link of `protocol`,
/// for remote actor ids `actor_ids` and, when `remote_learner`, the learner.
pub fn access_control(
    protocol: Protocol,
    actor_ids: std::ops::Range<u32>,
    remote_learner: bool,
) -> Value {
    if protocol == Protocol::Tcp {
        return json!({
            "enabled": true,
            "default_permission": "allow",
            "rules": [{
                "id": "no-declarations", "permission": "deny", "flows": ["ingress"],
                "messages": PLAINTEXT_DENIED, "key_exprs": ["**"],
            }],
            "subjects": [{ "id": "every-peer" }],
            "policies": [{ "rules": ["no-declarations"], "subjects": ["every-peer"] }],
        });
    }
    let roles = actor_ids
        .map(CertRole::Actor)
        .chain(remote_learner.then_some(CertRole::Learner));
    // A client routes a query only to a queryable it knows of: every role may learn of
    // the head's (what it may ask are its own rules below).
    let mut rules = vec![json!({
        "id": "head-services", "permission": "allow", "flows": ["egress"],
        "messages": ["declare_queryable"], "key_exprs": [super::key("**")],
    })];
    let (mut subjects, mut policies) = (Vec::new(), Vec::new());
    for role in roles {
        let name = role.common_name();
        let keys = allowed_keys(role);
        rules.push(json!({
            "id": format!("{name}-queries"), "permission": "allow", "flows": ["ingress"],
            "messages": ["query"], "key_exprs": keys,
        }));
        rules.push(json!({
            "id": format!("{name}-replies"), "permission": "allow", "flows": ["egress"],
            "messages": ["reply"], "key_exprs": keys,
        }));
        subjects.push(json!({ "id": name, "cert_common_names": [name] }));
        policies.push(json!({
            "rules": [format!("{name}-queries"), format!("{name}-replies"), "head-services"],
            "subjects": [name],
        }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_role_reaches_only_its_own_keys() {
        let actor = allowed_keys(CertRole::Actor(3));
        assert_eq!(
            actor,
            ["unload/config", "unload/weights", "unload/actor/3/*"]
        );
        assert!(!actor.iter().any(|k| k.contains("learner")));
        let learner = allowed_keys(CertRole::Learner);
        assert_eq!(learner, ["unload/config", "unload/learner/*"]);
        assert!(allowed_keys(CertRole::Head).is_empty());
        let acl = access_control(Protocol::Quic, 2..4, false);
        assert_eq!(acl["default_permission"], "deny");
        assert_eq!(acl["subjects"].as_array().unwrap().len(), 2);
        let with_learner = access_control(Protocol::Quic, 2..4, true);
        assert_eq!(with_learner["subjects"][2]["id"], "learner");
        let plaintext = access_control(Protocol::Tcp, 2..4, true);
        assert_eq!(plaintext["rules"][0]["permission"], "deny");
    }
}
