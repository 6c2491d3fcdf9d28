//! Where a remote command came from, as far as the bridge can tell (`docs/wire.md`).
//!
//! Three things are logged with every command and echoed in its reply:
//! - the sender id the command declares (its `sender` field);
//! - the Zenoh session id the sender declares in the query's attachment, and whether that
//!   session is one of the bridge's direct peers right now (a command relayed by a router, or
//!   one that names a session it does not come from, is not);
//! - the users that could have sent it, when authentication is on: Zenoh 1.10 authenticates
//!   user/password sessions but does not tell the application which user a message came from,
//!   so the bridge reads its own access-control list and names the users it lets query the
//!   command's key. With no list (or one that allows by default) any authenticated user could.

use serde_json::Value;
use zenoh::key_expr::KeyExpr;

pub use strata_wire::{Attachment, Origin};

/// The bridge's authentication and access-control settings, read once from its Zenoh config.
#[derive(Debug, Clone, PartialEq)]
pub struct Access {
    /// Whether user/password authentication is on.
    pub authenticated: bool,
    /// When an access-control list denies by default: its rules on incoming queries.
    pub query_rules: Option<Vec<QueryRule>>,
}

/// One access-control rule on incoming queries, with the users it applies to.
#[derive(Debug, Clone, PartialEq)]
pub struct QueryRule {
    /// Allow (or deny).
    pub allow: bool,
    /// The key expressions it covers.
    pub key_exprs: Vec<String>,
    /// The users of the subjects its policies name.
    pub users: Vec<String>,
}

impl Access {
    /// Reads the settings from the bridge's Zenoh config.
    pub fn of(config: &zenoh::Config) -> Self {
        let get = |key: &str| {
            config
                .get_json(key)
                .ok()
                .and_then(|s| serde_json::from_str::<Value>(&s).ok())
                .unwrap_or(Value::Null)
        };
        let usrpwd = get("transport/auth/usrpwd");
        let authenticated = usrpwd.get("dictionary_file").is_some_and(|v| !v.is_null());
        Self {
            authenticated,
            query_rules: query_rules(&get("access_control")),
        }
    }

    /// Who could have sent a query on `key`, in words. As Zenoh decides: a user may when an
    /// allow rule of theirs covers the whole key and no deny rule of theirs does.
    pub fn who(&self, key: &str) -> String {
        if !self.authenticated {
            return "anyone (no authentication)".into();
        }
        let Some(rules) = &self.query_rules else {
            return "an authenticated user (Zenoh does not say which)".into();
        };
        let Ok(key) = KeyExpr::try_from(key) else {
            return "an authenticated user".into();
        };
        let covering = |allow: bool| -> Vec<&str> {
            rules
                .iter()
                .filter(|r| r.allow == allow)
                .filter(|r| {
                    r.key_exprs
                        .iter()
                        .filter_map(|e| KeyExpr::try_from(e.as_str()).ok())
                        .any(|e| e.includes(&key))
                })
                .flat_map(|r| r.users.iter().map(String::as_str))
                .collect()
        };
        let denied = covering(false);
        let mut users: Vec<&str> = covering(true)
            .into_iter()
            .filter(|u| !denied.contains(u))
            .collect();
        users.sort_unstable();
        users.dedup();
        format!("one of [{}] (by the access-control list)", users.join(", "))
    }
}

/// The rules on incoming queries of an enabled, deny-by-default access-control list, with the
/// users of the subjects their policies name; `None` when there is no such list.
fn query_rules(acl: &Value) -> Option<Vec<QueryRule>> {
    if acl.get("enabled") != Some(&Value::Bool(true))
        || acl.get("default_permission").and_then(Value::as_str) != Some("deny")
    {
        return None;
    }
    let strings = |v: Option<&Value>| -> Vec<String> {
        v.and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|s| s.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default()
    };
    let list = |name: &str| acl.get(name).and_then(Value::as_array).cloned();
    let by_id = |items: &[Value], id: &str| {
        items
            .iter()
            .find(|i| i.get("id").and_then(Value::as_str) == Some(id))
            .cloned()
    };
    let rules = list("rules").unwrap_or_default();
    let subjects = list("subjects").unwrap_or_default();
    let mut out = Vec::new();
    for policy in list("policies").unwrap_or_default() {
        let users: Vec<String> = strings(policy.get("subjects"))
            .iter()
            .filter_map(|id| by_id(&subjects, id))
            .flat_map(|s| strings(s.get("usernames")))
            .collect();
        for id in strings(policy.get("rules")) {
            let Some(rule) = by_id(&rules, &id) else {
                continue;
            };
            let flows = strings(rule.get("flows"));
            if strings(rule.get("messages")).iter().any(|m| m == "query")
                && (flows.is_empty() || flows.iter().any(|f| f == "ingress"))
            {
                out.push(QueryRule {
                    allow: rule.get("permission").and_then(Value::as_str) == Some("allow"),
                    key_exprs: strings(rule.get("key_exprs")),
                    users: users.clone(),
                });
            }
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(json5: &str) -> zenoh::Config {
        zenoh::Config::from_json5(json5).unwrap()
    }

    const ACL: &str = r#"{
      transport: { auth: { usrpwd: { user: "r1", password: "pw", dictionary_file: "/nonexistent" } } },
      access_control: {
        enabled: true,
        default_permission: "deny",
        rules: [
          { id: "watch", permission: "allow", flows: ["ingress", "egress"],
            messages: ["put", "query", "reply"], key_exprs: ["strata/r1/*"] },
          { id: "command", permission: "allow", flows: ["ingress"],
            messages: ["query"], key_exprs: ["strata/r1/cmd/*"] },
          { id: "no_release", permission: "deny", flows: ["ingress"], messages: ["query"],
            key_exprs: ["strata/r1/cmd/estop"] },
        ],
        subjects: [
          { id: "viewers", usernames: ["viewer", "operator"] },
          { id: "operators", usernames: ["operator", "admin"] },
          { id: "trainees", usernames: ["admin"] },
        ],
        policies: [
          { rules: ["watch"], subjects: ["viewers"] },
          { rules: ["command"], subjects: ["operators"] },
          { rules: ["no_release"], subjects: ["trainees"] },
        ],
      },
    }"#;

    #[test]
    fn the_access_control_list_names_who_may_send_a_command() {
        let access = Access::of(&config(ACL));
        assert!(access.authenticated);
        // `strata/r1/*` covers one chunk only: viewers cannot query commands.
        assert_eq!(
            access.who("strata/r1/cmd/goal"),
            "one of [admin, operator] (by the access-control list)"
        );
        // A deny rule wins over an allow rule, as in Zenoh.
        assert_eq!(
            access.who("strata/r1/cmd/estop"),
            "one of [operator] (by the access-control list)"
        );
        assert_eq!(
            access.who("strata/r1/pose"),
            "one of [operator, viewer] (by the access-control list)"
        );
        assert_eq!(
            access.who("strata/r2/cmd/goal"),
            "one of [] (by the access-control list)"
        );
    }

    #[test]
    fn without_authentication_or_a_deny_by_default_list_the_user_is_not_narrowed() {
        assert_eq!(
            Access::of(&zenoh::Config::default()).who("strata/r1/cmd/goal"),
            "anyone (no authentication)"
        );
        let open = ACL.replace(
            r#"default_permission: "deny""#,
            r#"default_permission: "allow""#,
        );
        assert_eq!(
            Access::of(&config(&open)).who("strata/r1/cmd/goal"),
            "an authenticated user (Zenoh does not say which)"
        );
    }
}
