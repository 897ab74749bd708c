//! The server side of Foxglove's WebSocket protocol (`foxglove.websocket.v1`, foxglove/ws-protocol
//! `docs/spec.md`): JSON text messages with an `op`, and binary messages whose first byte is an
//! opcode followed by little-endian fields.

use axum::extract::ws::{Message, Utf8Bytes};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

/// The subprotocols spoken, preferred first: the protocol's name, and the name the Foxglove
/// SDK gives the same wire protocol (newer Foxglove apps offer that one).
pub const SUBPROTOCOLS: [&str; 2] = ["foxglove.websocket.v1", "foxglove.sdk.v1"];

/// Status levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Information.
    Info = 0,
    /// Something the client should know (e.g. it dropped messages).
    Warning = 1,
    /// A request failed.
    Error = 2,
}

/// A channel as advertised.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Channel {
    /// Channel id, unique on the connection.
    pub id: u32,
    /// Topic name.
    pub topic: String,
    /// Message encoding.
    pub encoding: &'static str,
    /// Schema name.
    pub schema_name: &'static str,
    /// Schema text.
    pub schema: &'static str,
    /// Schema encoding.
    pub schema_encoding: &'static str,
}

/// A service's request or response description.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct ServiceSchema {
    /// Message encoding.
    pub encoding: &'static str,
    /// Schema name.
    pub schema_name: String,
    /// Schema encoding.
    pub schema_encoding: &'static str,
    /// Schema text.
    pub schema: String,
}

/// A service as advertised.
#[derive(Debug, Clone, Serialize)]
pub struct Service {
    /// Service id.
    pub id: u32,
    /// Name.
    pub name: &'static str,
    /// Type name.
    #[serde(rename = "type")]
    pub kind: String,
    /// The request.
    pub request: ServiceSchema,
    /// The response.
    pub response: ServiceSchema,
}

fn text(v: Value) -> Message {
    Message::Text(Utf8Bytes::from(v.to_string()))
}

/// `serverInfo`.
pub fn server_info(capabilities: &[&str], session_id: &str) -> Message {
    text(json!({
        "op": "serverInfo",
        "name": concat!("gimbald ", env!("CARGO_PKG_VERSION")),
        "capabilities": capabilities,
        "supportedEncodings": ["json"],
        "metadata": {},
        "sessionId": session_id,
    }))
}

/// `status`, with an id when it can later be removed.
pub fn status(level: Level, message: &str, id: Option<&str>) -> Message {
    let mut v = json!({"op": "status", "level": level as u8, "message": message});
    if let Some(id) = id {
        v["id"] = json!(id);
    }
    text(v)
}

/// `advertise`.
pub fn advertise(channels: &[Channel]) -> Message {
    text(json!({"op": "advertise", "channels": channels}))
}

/// `unadvertise`.
pub fn unadvertise(ids: &[u32]) -> Message {
    text(json!({"op": "unadvertise", "channelIds": ids}))
}

/// `advertiseServices`.
pub fn advertise_services(services: &[Service]) -> Message {
    text(json!({"op": "advertiseServices", "services": services}))
}

/// `serviceCallFailure`.
pub fn service_call_failure(service_id: u32, call_id: u32, message: &str) -> Message {
    text(json!({
        "op": "serviceCallFailure",
        "serviceId": service_id,
        "callId": call_id,
        "message": message,
    }))
}

/// Binary `messageData` (opcode 1): subscription id, timestamp (ns), payload.
pub fn message_data(subscription: u32, timestamp: u64, payload: &[u8]) -> Message {
    let mut b = Vec::with_capacity(13 + payload.len());
    b.push(1);
    b.extend_from_slice(&subscription.to_le_bytes());
    b.extend_from_slice(&timestamp.to_le_bytes());
    b.extend_from_slice(payload);
    Message::Binary(b.into())
}

/// Binary `time` (opcode 2): the server's clock, ns.
pub fn time(timestamp: u64) -> Message {
    let mut b = Vec::with_capacity(9);
    b.push(2);
    b.extend_from_slice(&timestamp.to_le_bytes());
    Message::Binary(b.into())
}

/// Binary `serviceCallResponse` (opcode 3): service id, call id, encoding, payload.
pub fn service_call_response(service: u32, call: u32, encoding: &str, payload: &[u8]) -> Message {
    let mut b = Vec::with_capacity(13 + encoding.len() + payload.len());
    b.push(3);
    b.extend_from_slice(&service.to_le_bytes());
    b.extend_from_slice(&call.to_le_bytes());
    b.extend_from_slice(&(encoding.len() as u32).to_le_bytes());
    b.extend_from_slice(encoding.as_bytes());
    b.extend_from_slice(payload);
    Message::Binary(b.into())
}

/// A subscription request.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Subscription {
    /// The client's id for it.
    pub id: u32,
    /// The channel.
    pub channel_id: u32,
}

/// A channel the client advertises (to publish on).
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ClientChannel {
    /// The client's id for it.
    pub id: u32,
    /// Topic.
    pub topic: String,
    /// Message encoding.
    pub encoding: String,
    /// Schema name (unused).
    #[serde(default)]
    pub schema_name: Option<String>,
}

/// A JSON message from the client.
#[derive(Debug, Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
pub enum ClientOp {
    /// Subscribe to channels.
    Subscribe {
        /// What to subscribe.
        subscriptions: Vec<Subscription>,
    },
    /// End subscriptions.
    Unsubscribe {
        /// The client's ids.
        #[serde(rename = "subscriptionIds")]
        subscription_ids: Vec<u32>,
    },
    /// Advertise channels to publish on.
    Advertise {
        /// The channels.
        channels: Vec<ClientChannel>,
    },
    /// Withdraw advertised channels.
    Unadvertise {
        /// Their ids.
        #[serde(rename = "channelIds")]
        channel_ids: Vec<u32>,
    },
}

/// A binary message from the client.
#[derive(Debug, PartialEq)]
pub enum ClientBinary<'a> {
    /// `clientPublish` (opcode 1).
    Publish {
        /// The client's channel.
        channel: u32,
        /// The message.
        payload: &'a [u8],
    },
    /// `serviceCallRequest` (opcode 2).
    ServiceCall {
        /// Service id.
        service: u32,
        /// The client's call id.
        call: u32,
        /// Request encoding.
        encoding: &'a str,
        /// The request.
        payload: &'a [u8],
    },
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}

/// Parse a binary client message; `Err` says what is wrong with it.
pub fn parse_binary(b: &[u8]) -> Result<ClientBinary<'_>, String> {
    match b.first() {
        Some(1) => {
            let channel = u32_at(b, 1).ok_or("clientPublish shorter than its header")?;
            Ok(ClientBinary::Publish {
                channel,
                payload: &b[5..],
            })
        }
        Some(2) => {
            let (Some(service), Some(call), Some(len)) = (u32_at(b, 1), u32_at(b, 5), u32_at(b, 9))
            else {
                return Err("serviceCallRequest shorter than its header".into());
            };
            let end = 13usize
                .checked_add(len as usize)
                .filter(|&e| e <= b.len())
                .ok_or("serviceCallRequest encoding runs past the message")?;
            let encoding = std::str::from_utf8(&b[13..end])
                .map_err(|_| "serviceCallRequest encoding is not UTF-8")?;
            Ok(ClientBinary::ServiceCall {
                service,
                call,
                encoding,
                payload: &b[end..],
            })
        }
        Some(op) => Err(format!("unknown binary opcode {op}")),
        None => Err("empty binary message".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_requests_parse_and_bad_ones_say_why() {
        let mut b = vec![2];
        b.extend_from_slice(&7u32.to_le_bytes());
        b.extend_from_slice(&9u32.to_le_bytes());
        b.extend_from_slice(&4u32.to_le_bytes());
        b.extend_from_slice(b"json{}");
        assert_eq!(
            parse_binary(&b),
            Ok(ClientBinary::ServiceCall {
                service: 7,
                call: 9,
                encoding: "json",
                payload: b"{}",
            })
        );
        b[9] = 200; // the encoding's length runs past the end
        assert!(parse_binary(&b).is_err());
        assert!(parse_binary(&[1, 0]).is_err());
        assert!(parse_binary(&[9]).is_err());
        assert!(parse_binary(&[]).is_err());
        assert_eq!(
            parse_binary(&[1, 3, 0, 0, 0, b'x']),
            Ok(ClientBinary::Publish {
                channel: 3,
                payload: b"x",
            })
        );
    }
}
