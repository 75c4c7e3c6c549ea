//! The OPC UA server: endpoints and security, the operators' authentication, the machine's
//! node manager (the methods know the calling user), the value updates and the events.

use crate::baseline::{baseline_path, load_baseline};
use crate::feed::{Feed, FeedSettings, Snapshot};
use crate::model::{self, MACHINE_NAMESPACE_URI, UPDATE_PERIOD_S};
use crate::telemetry::{Command, spawn_feed, utc_offset_ns};
use crate::users::{Role, User, load_users, verify_password};
use crate::{GatewayError, GatewaySettings, MachineIdentity, SpeedTable};
use async_trait::async_trait;
use lathe_telemetry::RequestKind;
use opcua::core::sync::RwLock;
use opcua::crypto::SecurityPolicy;
use opcua::nodes::{BaseEventType, Event};
use opcua::server::address_space::AddressSpace;
use opcua::server::authenticator::{
    AuthManager, Password, UserToken, user_pass_security_policy_id,
};
use opcua::server::diagnostics::NamespaceMetadata;
use opcua::server::node_manager::memory::{
    InMemoryNodeManager, InMemoryNodeManagerBuilder, InMemoryNodeManagerImpl,
};
use opcua::server::node_manager::{MethodCall, RequestContext, ServerContext};
use opcua::server::{
    ANONYMOUS_USER_TOKEN_ID, Server, ServerBuilder, ServerEndpoint, ServerHandle, SubscriptionCache,
};
use opcua::types::{
    ByteString, Error, MessageSecurityMode, NodeId, ObjectId, StatusCode, UAString,
    UserTokenPolicy, UserTokenType, Variant,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tracing::{info, warn};

/// Anonymous reads; the users of the file log in with their password; operators may call the
/// methods.
struct GatewayAuth {
    users: Vec<User>,
}

impl GatewayAuth {
    fn role(&self, token: &UserToken) -> Option<Role> {
        self.users
            .iter()
            .find(|u| u.name == token.0)
            .map(|u| u.role)
    }
}

#[async_trait]
impl AuthManager for GatewayAuth {
    async fn authenticate_anonymous_token(&self, _endpoint: &ServerEndpoint) -> Result<(), Error> {
        Ok(())
    }

    async fn authenticate_username_identity_token(
        &self,
        endpoint: &ServerEndpoint,
        username: &str,
        password: &Password,
    ) -> Result<UserToken, Error> {
        let rejected = || {
            Error::new(
                StatusCode::BadUserAccessDenied,
                format!("cannot authenticate {username:?}"),
            )
        };
        if endpoint.security_policy() == SecurityPolicy::None {
            return Err(rejected());
        }
        let Some(user) = self.users.iter().find(|u| u.name == username).cloned() else {
            warn!("login refused: no user {username:?}");
            return Err(rejected());
        };
        let password = password.get().to_string();
        // PBKDF2 takes a fraction of a second: off the async workers.
        let ok = tokio::task::spawn_blocking(move || verify_password(&password, &user.hash))
            .await
            .unwrap_or(false);
        if ok {
            info!("user {username:?} logged in");
            Ok(UserToken(username.to_string()))
        } else {
            warn!("login refused: wrong password for {username:?}");
            Err(rejected())
        }
    }

    fn is_user_executable(&self, token: &UserToken, _method_id: &NodeId) -> bool {
        !token.is_anonymous() && self.role(token) == Some(Role::Operator)
    }

    fn user_token_policies(&self, endpoint: &ServerEndpoint) -> Vec<UserTokenPolicy> {
        let mut policies = vec![UserTokenPolicy {
            policy_id: UAString::from("anonymous"),
            token_type: UserTokenType::Anonymous,
            issued_token_type: UAString::null(),
            issuer_endpoint_url: UAString::null(),
            security_policy_uri: UAString::null(),
        }];
        // Passwords only over a signed and encrypted channel's key material, never over None.
        if endpoint.security_policy() != SecurityPolicy::None && !self.users.is_empty() {
            policies.push(UserTokenPolicy {
                policy_id: user_pass_security_policy_id(endpoint),
                token_type: UserTokenType::UserName,
                issued_token_type: UAString::null(),
                issuer_endpoint_url: UAString::null(),
                security_policy_uri: UAString::null(),
            });
        }
        policies
    }
}

/// The machine's node manager: the in-memory address space, and the methods, which send the
/// caller's request to the daemon.
struct MachineNodes {
    ns: u16,
    commands: std::sync::mpsc::Sender<Command>,
    namespaces: Vec<NamespaceMetadata>,
}

impl MachineNodes {
    /// The request a method call asks for and its argument, or why it cannot be sent.
    fn request_of(&self, method: &MethodCall) -> Result<(RequestKind, f64), StatusCode> {
        let id = method.method_id();
        let is = |name: &str| id == &model::node(self.ns, name);
        if is("ResetFault") {
            Ok((RequestKind::ResetFault, 0.0))
        } else if is("RequestStop") {
            Ok((RequestKind::RequestStop, 0.0))
        } else if is("SetSpindleSpeed") {
            match method.arguments() {
                [Variant::Double(rpm)] if rpm.is_finite() && *rpm >= 0.0 => {
                    Ok((RequestKind::SetSpindleSpeed, *rpm))
                }
                [Variant::Double(_)] => Err(StatusCode::BadOutOfRange),
                [] => Err(StatusCode::BadArgumentsMissing),
                [_] => Err(StatusCode::BadTypeMismatch),
                _ => Err(StatusCode::BadTooManyArguments),
            }
        } else {
            Err(StatusCode::BadMethodInvalid)
        }
    }

    /// Hands the request to the feed thread and waits for its answer (2 s at most).
    async fn send(&self, kind: RequestKind, value: f64, user: &str) -> StatusCode {
        let (reply, answer) = tokio::sync::oneshot::channel();
        let sent = self.commands.send(Command {
            kind,
            value,
            user: user.to_string(),
            reply,
        });
        match (
            sent,
            tokio::time::timeout(Duration::from_secs(2), answer).await,
        ) {
            (Ok(()), Ok(Ok(Ok(n)))) if n > 0 => StatusCode::Good,
            (Ok(()), Ok(Ok(Ok(_)))) => {
                warn!("{} by {user:?}: no daemon listens", kind.name());
                StatusCode::BadNoCommunication
            }
            (Ok(()), Ok(Ok(Err(e)))) => {
                warn!("{} by {user:?} not sent: {e}", kind.name());
                StatusCode::BadCommunicationError
            }
            _ => StatusCode::BadInternalError,
        }
    }
}

#[async_trait]
impl InMemoryNodeManagerImpl for MachineNodes {
    async fn init(&self, _address_space: &mut AddressSpace, _context: ServerContext) {}

    fn name(&self) -> &str {
        "lathe-avc machine"
    }

    fn namespaces(&self) -> Vec<NamespaceMetadata> {
        self.namespaces.clone()
    }

    async fn call(
        &self,
        context: &RequestContext,
        _address_space: &RwLock<AddressSpace>,
        methods_to_call: &mut [&mut &mut MethodCall],
    ) -> Result<(), StatusCode> {
        for method in methods_to_call {
            // The address space already refused anonymous and non-operators
            // (GatewayAuth::is_user_executable: BadUserAccessDenied); check again here.
            if context.token.is_anonymous() {
                method.set_status(StatusCode::BadUserAccessDenied);
                continue;
            }
            let status = match self.request_of(method) {
                Ok((kind, value)) => self.send(kind, value, &context.token.0).await,
                Err(status) => status,
            };
            method.set_outputs(Vec::new());
            method.set_status(status);
        }
        Ok(())
    }
}

fn parse_endpoint(url: &str) -> Result<(String, u16), GatewayError> {
    let err = |reason: &str| GatewayError::Setting {
        key: "--endpoint",
        reason: format!("{url:?}: {reason}"),
    };
    let rest = url
        .strip_prefix("opc.tcp://")
        .ok_or_else(|| err("expected opc.tcp://HOST:PORT"))?;
    let rest = rest.trim_end_matches('/');
    let (host, port) = rest
        .rsplit_once(':')
        .ok_or_else(|| err("expected opc.tcp://HOST:PORT"))?;
    let port: u16 = port
        .parse()
        .map_err(|_| err("the port is not a number 1-65535"))?;
    if host.is_empty() || port == 0 {
        return Err(err("expected opc.tcp://HOST:PORT"));
    }
    Ok((host.trim_matches(['[', ']']).to_string(), port))
}

/// The machine's name, as the generated certificate carries it (gethostname(2): the unit's
/// `ProcSubset=pid` hides /proc/sys).
fn hostname() -> String {
    opcua::crypto::hostname()
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into())
}

/// Runs the gateway until SIGINT/SIGTERM: the feed thread and the OPC UA server. `speeds` is
/// the controlled depth limit over spindle speed of the configuration (the recommended speed
/// comes from it).
pub fn run(
    settings: GatewaySettings,
    identity: MachineIdentity,
    speeds: SpeedTable,
) -> Result<(), GatewayError> {
    if !(settings.offline_timeout_s.is_finite() && settings.offline_timeout_s > UPDATE_PERIOD_S) {
        return Err(GatewayError::Setting {
            key: "gateway.offline_timeout_s",
            reason: format!(
                "{} s: expected more than the update period, {UPDATE_PERIOD_S} s",
                settings.offline_timeout_s
            ),
        });
    }
    let (host, port) = parse_endpoint(&settings.endpoint_url)?;
    let users = match &settings.users_file {
        Some(path) => load_users(path)?,
        None => Vec::new(),
    };
    let path = baseline_path(&settings.state_dir, &settings.service_name);
    let baseline = load_baseline(&path)?;
    let feed = Feed::new(
        FeedSettings {
            update_period_ns: (UPDATE_PERIOD_S * 1e9) as u64,
            short_bins: 10,
            long_bins: 100,
            offline_timeout_ns: (settings.offline_timeout_s * 1e9) as u64,
            baseline_path: Some(path),
        },
        baseline,
    );
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("lathe-gateway-ua")
        .enable_all()
        .build()
        .map_err(|source| GatewayError::Io {
            context: "starting the tokio runtime".into(),
            source,
        })?;
    runtime.block_on(serve(settings, identity, speeds, users, feed, host, port))
}

/// The endpoints: Basic256Sha256, Aes128Sha256RsaOaep and Aes256Sha256RsaPss, each Sign and
/// SignAndEncrypt; None only when allowed.
fn endpoints(allow_insecure_none: bool) -> Vec<(&'static str, ServerEndpoint)> {
    let path = "/";
    let anonymous: &[&str] = &[ANONYMOUS_USER_TOKEN_ID];
    use MessageSecurityMode::{None as Plain, Sign, SignAndEncrypt};
    use SecurityPolicy::{Aes128Sha256RsaOaep, Aes256Sha256RsaPss, Basic256Sha256};
    let mut endpoints: Vec<(&str, ServerEndpoint)> = [
        ("basic256sha256_sign", Basic256Sha256, Sign),
        (
            "basic256sha256_sign_encrypt",
            Basic256Sha256,
            SignAndEncrypt,
        ),
        ("aes128sha256rsaoaep_sign", Aes128Sha256RsaOaep, Sign),
        (
            "aes128sha256rsaoaep_sign_encrypt",
            Aes128Sha256RsaOaep,
            SignAndEncrypt,
        ),
        ("aes256sha256rsapss_sign", Aes256Sha256RsaPss, Sign),
        (
            "aes256sha256rsapss_sign_encrypt",
            Aes256Sha256RsaPss,
            SignAndEncrypt,
        ),
    ]
    .into_iter()
    .map(|(id, policy, mode)| (id, ServerEndpoint::from((path, policy, mode, anonymous))))
    .collect();
    if allow_insecure_none {
        warn!(
            "gateway.allow_insecure_none = true: the None endpoint is offered (no signing, no encryption, anonymous only)"
        );
        endpoints.push((
            "none",
            ServerEndpoint::from((path, SecurityPolicy::None, Plain, anonymous)),
        ));
    }
    endpoints
}

/// The server with its endpoints, authenticator and the machine's node manager (whose methods
/// send on `commands`).
fn build_server(
    settings: &GatewaySettings,
    users: Vec<User>,
    host: String,
    port: u16,
    commands: std::sync::mpsc::Sender<Command>,
) -> Result<(Server, ServerHandle), GatewayError> {
    let namespaces = vec![NamespaceMetadata {
        namespace_uri: MACHINE_NAMESPACE_URI.to_string(),
        ..Default::default()
    }];
    let node_manager =
        InMemoryNodeManagerBuilder::new(move |context: ServerContext, space: &mut AddressSpace| {
            let mut namespaces = namespaces;
            {
                let mut type_tree = context.type_tree.write();
                for ns in &mut namespaces {
                    ns.namespace_index =
                        type_tree.namespaces_mut().add_namespace(&ns.namespace_uri);
                }
            }
            for ns in &namespaces {
                space.add_namespace(&ns.namespace_uri, ns.namespace_index);
            }
            let ns = namespaces[0].namespace_index;
            MachineNodes {
                ns,
                commands,
                namespaces,
            }
        });
    let mut builder = ServerBuilder::new()
        .application_name("lathe-avc gateway")
        .application_uri(format!("urn:lathe-avc:gateway:{}", hostname()))
        .product_uri("urn:lathe-avc")
        .create_sample_keypair(true)
        .certificate_path("own/cert.der")
        .private_key_path("private/private.pem")
        .pki_dir(settings.pki_dir.clone())
        .trust_client_certs(settings.trust_all_client_certificates)
        .host(host)
        .port(port)
        .discovery_urls(vec![settings.endpoint_url.clone()])
        .with_authenticator(Arc::new(GatewayAuth { users }))
        .with_node_manager(node_manager);
    if settings.trust_all_client_certificates {
        warn!(
            "gateway.trust_all_client_certificates = true: every client certificate is trusted (commissioning only)"
        );
    }
    for (id, endpoint) in endpoints(settings.allow_insecure_none) {
        builder = builder.add_endpoint(id, endpoint);
    }
    builder.build().map_err(GatewayError::Server)
}

/// The machine's namespace index and node manager, its model built.
fn machine_model(
    handle: &ServerHandle,
    identity: &MachineIdentity,
) -> Result<(u16, Arc<InMemoryNodeManager<MachineNodes>>), GatewayError> {
    let ns = handle
        .get_namespace_index(MACHINE_NAMESPACE_URI)
        .ok_or_else(|| GatewayError::Server("the machine namespace was not registered".into()))?;
    let manager = handle
        .node_managers()
        .get_of_type::<InMemoryNodeManager<MachineNodes>>()
        .ok_or_else(|| GatewayError::Server("the machine node manager is missing".into()))?;
    {
        let mut space = manager.address_space().write();
        model::build(&mut space, ns, identity);
    }
    Ok((ns, manager))
}

async fn serve(
    settings: GatewaySettings,
    identity: MachineIdentity,
    speeds: SpeedTable,
    users: Vec<User>,
    feed: Feed,
    host: String,
    port: u16,
) -> Result<(), GatewayError> {
    let (commands_tx, commands_rx) = std::sync::mpsc::channel::<Command>();
    let (snap_tx, mut snap_rx) = tokio::sync::mpsc::unbounded_channel::<Snapshot>();
    let stop = Arc::new(AtomicBool::new(false));
    let (server, handle) = build_server(&settings, users, host, port, commands_tx.clone())?;
    let (ns, manager) = machine_model(&handle, &identity)?;

    let feed_thread = spawn_feed(
        settings.service_name.clone(),
        feed,
        snap_tx,
        commands_rx,
        Arc::clone(&stop),
    )?;
    let subscriptions = handle.subscriptions().clone();
    let updater = {
        let manager = Arc::clone(&manager);
        tokio::spawn(async move {
            while let Some(snapshot) = snap_rx.recv().await {
                publish(&manager, &subscriptions, ns, &snapshot, &speeds);
            }
        })
    };
    let shutdown = {
        let handle = handle.clone();
        tokio::spawn(async move {
            wait_for_signal().await;
            info!("stopping the gateway");
            handle.cancel();
        })
    };
    info!(
        "OPC UA gateway on {} (telemetry {:?}), namespace {MACHINE_NAMESPACE_URI} = ns={ns}",
        settings.endpoint_url, settings.service_name
    );
    let served = server.run().await;
    stop.store(true, Ordering::Release);
    shutdown.abort();
    updater.abort();
    drop(commands_tx);
    let fed = tokio::task::spawn_blocking(move || feed_thread.join())
        .await
        .map_err(|e| GatewayError::Server(format!("joining the feed thread: {e}")))?;
    served.map_err(GatewayError::Server)?;
    match fed {
        Ok(r) => r,
        Err(_) => Err(GatewayError::Server("the feed thread panicked".into())),
    }
}

async fn wait_for_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    match (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) {
        (Ok(mut term), Ok(mut int)) => {
            tokio::select! {
                _ = term.recv() => {}
                _ = int.recv() => {}
            }
        }
        _ => {
            warn!("cannot install the signal handlers: the gateway stops only when killed");
            std::future::pending::<()>().await
        }
    }
}

fn publish(
    manager: &InMemoryNodeManager<MachineNodes>,
    subscriptions: &SubscriptionCache,
    ns: u16,
    snapshot: &Snapshot,
    speeds: &SpeedTable,
) {
    let offset = utc_offset_ns();
    let recommendation = speeds.recommend(snapshot.spindle_speed_rpm);
    let values = model::values(ns, snapshot, offset, recommendation);
    if let Err(e) = manager.set_values(
        subscriptions,
        values.iter().map(|(id, v)| (id, None, v.clone())),
    ) {
        warn!("updating the values failed: {e}");
    }
    let machine = model::node(ns, "");
    for e in &snapshot.events {
        info!("event: {}", e.message);
        let event = BaseEventType::new(
            ObjectTypeId_BaseEventType(),
            ByteString::from(rand::random::<[u8; 16]>().to_vec()),
            e.message.as_str(),
            model::utc_of_monotonic(e.monotonic_ns, offset),
        )
        .set_source_node(machine.clone())
        .set_source_name(UAString::from("Machine"))
        .set_severity(e.severity);
        let server: NodeId = ObjectId::Server.into();
        subscriptions.notify_events(
            [
                (&event as &dyn Event, &machine),
                (&event as &dyn Event, &server),
            ]
            .into_iter(),
        );
    }
}

#[allow(non_snake_case)]
fn ObjectTypeId_BaseEventType() -> NodeId {
    opcua::types::ObjectTypeId::BaseEventType.into()
}

#[cfg(test)]
mod tests {
    use super::parse_endpoint;

    #[test]
    fn endpoints_parse() {
        assert_eq!(
            parse_endpoint("opc.tcp://0.0.0.0:4840").unwrap(),
            ("0.0.0.0".to_string(), 4840)
        );
        assert!(parse_endpoint("http://x:1").is_err());
        assert!(parse_endpoint("opc.tcp://x:0").is_err());
    }
}
