//! Requests to the daemon over iceoryx2: the operator's fault reset and graceful stop, sent by a
//! non-real-time client (the OPC UA gateway) and read by the daemon's supervisor thread (never
//! by the control thread).
//!
//! The service is publish-subscribe `<service_name>/requests` with the `repr(C)`
//! [`ControlRequest`] (56 bytes, no padding, type name [`CONTROL_REQUEST_TYPE_NAME`]). Both ends
//! open it or create it with the same settings, so either may start first:
//! * `history_size` 0: a request is for the daemon that runs now; a daemon that starts later
//!   never acts on an old one.
//! * `enable_safe_overflow(true)`, a subscriber buffer of [`REQUEST_BUFFER`]: a sender never
//!   blocks; the daemon polls every 10-100 ms and requests are rare.
//! * up to [`REQUEST_MAX_PUBLISHERS`] senders (gateways, tools) and [`REQUEST_MAX_SUBSCRIBERS`]
//!   subscribers (the daemon, a test).
//!
//! [`RequestSender::send`] says how many subscribers got the request, so a sender knows when no
//! daemon listens (the gateway answers the method call with `BadNoCommunication`).

use super::TelemetryError;
use super::service::{self, Ipc, iox_err};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;

/// Suffix of the request service name.
pub const REQUEST_SERVICE_SUFFIX: &str = "/requests";
/// The iceoryx2 type name of [`ControlRequest`].
pub const CONTROL_REQUEST_TYPE_NAME: &str = "lathe_avc_ControlRequest_v2";
/// Requests a subscriber buffers between two polls.
pub const REQUEST_BUFFER: usize = 16;
/// Senders the service admits at once.
pub const REQUEST_MAX_PUBLISHERS: usize = 4;
/// Subscribers the service admits at once.
pub const REQUEST_MAX_SUBSCRIBERS: usize = 4;
/// Length of [`ControlRequest::user`], bytes.
pub const REQUEST_USER_LEN: usize = 32;

/// What a request asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestKind {
    /// Clear a latched fault: what SIGUSR1 does.
    ResetFault = 1,
    /// Stop gracefully: what SIGTERM does.
    RequestStop = 2,
    /// The spindle turns at [`ControlRequest::value`] rev/min (the CNC's or the gateway's
    /// word): the chatter detector takes it as its speed.
    SetSpindleSpeed = 3,
}

impl RequestKind {
    /// The kind of a wire value, `None` for values this build does not know.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            1 => Some(Self::ResetFault),
            2 => Some(Self::RequestStop),
            3 => Some(Self::SetSpindleSpeed),
            _ => None,
        }
    }

    /// Display name.
    pub fn name(self) -> &'static str {
        match self {
            Self::ResetFault => "ResetFault",
            Self::RequestStop => "RequestStop",
            Self::SetSpindleSpeed => "SetSpindleSpeed",
        }
    }
}

/// One request, as sent through shared memory.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("lathe_avc_ControlRequest_v2")]
#[repr(C)]
pub struct ControlRequest {
    /// [`RequestKind`] as u32.
    pub kind: u32,
    /// Zero (keeps the layout free of padding).
    pub reserved: u32,
    /// The sender's sequence number (for the log).
    pub sequence: u64,
    /// The requesting user's name, UTF-8, zero-padded (truncated at a character boundary).
    pub user: [u8; REQUEST_USER_LEN],
    /// The request's argument: SetSpindleSpeed's rev/min; 0 for the others.
    pub value: f64,
}

impl ControlRequest {
    /// A request of `kind` by `user`.
    pub fn new(kind: RequestKind, sequence: u64, user: &str) -> Self {
        let mut bytes = [0u8; REQUEST_USER_LEN];
        let mut end = user.len().min(REQUEST_USER_LEN);
        while !user.is_char_boundary(end) {
            end -= 1;
        }
        bytes[..end].copy_from_slice(&user.as_bytes()[..end]);
        Self {
            kind: kind as u32,
            reserved: 0,
            sequence,
            user: bytes,
            value: 0.0,
        }
    }

    /// The user name (lossy UTF-8, up to the first zero byte).
    pub fn user_name(&self) -> String {
        let end = self
            .user
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(REQUEST_USER_LEN);
        String::from_utf8_lossy(&self.user[..end]).into_owned()
    }
}

type RequestService = publish_subscribe::PortFactory<Ipc, ControlRequest, ()>;

/// A node named `node_name` and the request service of `telemetry_service` on it.
fn open_with_node(
    telemetry_service: &str,
    node_name: &str,
) -> Result<(Node<Ipc>, RequestService), TelemetryError> {
    service::bridge_log_level();
    let node = service::create_node(node_name)?;
    let service = open_or_create(&node, telemetry_service)?;
    Ok((node, service))
}

fn open_or_create(
    node: &Node<Ipc>,
    telemetry_service: &str,
) -> Result<RequestService, TelemetryError> {
    let name_text = format!("{telemetry_service}{REQUEST_SERVICE_SUFFIX}");
    let name = ServiceName::new(&name_text).map_err(|e| TelemetryError::ServiceName {
        name: name_text.clone(),
        reason: format!("{e:?}"),
    })?;
    node.service_builder(&name)
        .publish_subscribe::<ControlRequest>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(REQUEST_BUFFER)
        .history_size(0)
        .max_publishers(REQUEST_MAX_PUBLISHERS)
        .max_subscribers(REQUEST_MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(iox_err(format!(
            "opening or creating the request service {name_text:?}"
        )))
}

/// The daemon's end: polled by the supervisor thread. Not `Send` (iceoryx2 ports): create it
/// on the thread that polls it.
pub struct RequestReceiver {
    subscriber: Subscriber<Ipc, ControlRequest, ()>,
    _service: RequestService,
    _node: Node<Ipc>,
}

impl std::fmt::Debug for RequestReceiver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RequestReceiver").finish_non_exhaustive()
    }
}

impl RequestReceiver {
    /// Opens (or creates) `<telemetry_service>/requests` with its own node `node_name`.
    pub fn open(telemetry_service: &str, node_name: &str) -> Result<Self, TelemetryError> {
        let (node, service) = open_with_node(telemetry_service, node_name)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(REQUEST_BUFFER)
            .create()
            .map_err(iox_err(format!(
                "creating the request subscriber on {telemetry_service:?}{REQUEST_SERVICE_SUFFIX}"
            )))?;
        Ok(Self {
            subscriber,
            _service: service,
            _node: node,
        })
    }

    /// The next waiting request, if any.
    pub fn try_receive(&self) -> Result<Option<ControlRequest>, TelemetryError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(iox_err("receiving a control request")(e)),
        }
    }
}

/// A client's end (the gateway). Not `Send`: create it on the thread that sends.
pub struct RequestSender {
    publisher: Publisher<Ipc, ControlRequest, ()>,
    service: RequestService,
    _node: Node<Ipc>,
    sequence: u64,
}

impl std::fmt::Debug for RequestSender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RequestSender")
            .field("sequence", &self.sequence)
            .finish_non_exhaustive()
    }
}

impl RequestSender {
    /// Opens (or creates) `<telemetry_service>/requests` with its own node `node_name`.
    pub fn open(telemetry_service: &str, node_name: &str) -> Result<Self, TelemetryError> {
        let (node, service) = open_with_node(telemetry_service, node_name)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(iox_err(format!(
                "creating the request publisher on {telemetry_service:?}{REQUEST_SERVICE_SUFFIX}"
            )))?;
        Ok(Self {
            publisher,
            service,
            _node: node,
            sequence: 0,
        })
    }

    /// Subscribers (daemons) on the service now.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Sends a request of `kind` by `user`; the number of subscribers it reached (0: no daemon
    /// listens).
    pub fn send(&mut self, kind: RequestKind, user: &str) -> Result<usize, TelemetryError> {
        self.send_value(kind, 0.0, user)
    }

    /// [`RequestSender::send`] with an argument (SetSpindleSpeed: rev/min).
    pub fn send_value(
        &mut self,
        kind: RequestKind,
        value: f64,
        user: &str,
    ) -> Result<usize, TelemetryError> {
        self.sequence += 1;
        let mut request = ControlRequest::new(kind, self.sequence, user);
        request.value = value;
        self.publisher
            .send_copy(request)
            .map_err(iox_err(format!("sending a {} request", kind.name())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_request_has_no_padding_and_keeps_the_user() {
        assert_eq!(std::mem::size_of::<ControlRequest>(), 56);
        let r = ControlRequest::new(RequestKind::ResetFault, 7, "operator");
        assert_eq!(r.user_name(), "operator");
        assert_eq!(RequestKind::from_u32(r.kind), Some(RequestKind::ResetFault));
        let long = "ü".repeat(20);
        assert!(
            ControlRequest::new(RequestKind::RequestStop, 1, &long)
                .user_name()
                .len()
                <= 32
        );
    }
}
