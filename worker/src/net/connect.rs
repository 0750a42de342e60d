//! The worker's channel to its coordinator: the URL's scheme, TLS (a CA
//! file or the system roots), the bearer token on every call, and the
//! message-size limits; and which statuses mean "refused", not "retry".

use std::time::Duration;

use proto::render_client::RenderClient;
use proto::MAX_MESSAGE_BYTES;
use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::{Code, Request, Status};

use super::session::{SessionConfig, SessionError};

/// Adds the bearer token to every call.
#[derive(Clone)]
pub struct Auth(Option<MetadataValue<Ascii>>);

impl tonic::service::Interceptor for Auth {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        if let Some(v) = &self.0 {
            req.metadata_mut().insert("authorization", v.clone());
        }
        Ok(req)
    }
}

pub(super) type Client = RenderClient<InterceptedService<Channel, Auth>>;

pub(super) async fn connect(cfg: &SessionConfig) -> Result<Client, SessionError> {
    let url = cfg.coordinator.clone();
    let bad = |message: String| SessionError::BadUrl { url: url.clone(), message };
    if !(url.starts_with("http://") || url.starts_with("https://")) {
        return Err(bad("missing scheme".into()));
    }
    let mut ep =
        Endpoint::from_shared(url.clone()).map_err(|e| bad(e.to_string()))?.connect_timeout(Duration::from_secs(5));
    if url.starts_with("https://") {
        let mut tls = ClientTlsConfig::new();
        tls = match &cfg.tls_ca {
            Some(ca) => {
                let pem =
                    std::fs::read(ca).map_err(|e| SessionError::Tls(format!("cannot read {}: {e}", ca.display())))?;
                tls.ca_certificate(Certificate::from_pem(pem))
            }
            None => tls.with_native_roots(),
        };
        if let Some(d) = &cfg.tls_domain {
            tls = tls.domain_name(d.clone());
        }
        ep = ep.tls_config(tls).map_err(|e| SessionError::Tls(e.to_string()))?;
    }
    let channel = ep.connect().await.map_err(|e| {
        let message = error_chain(&e);
        if message.contains("certificate") {
            // retrying cannot help: the worker does not trust the coordinator
            SessionError::Tls(format!(
                "the coordinator's certificate was not accepted ({message}): give the worker the CA that signed it with --tls-ca (and --tls-domain if the URL's host is not a name in the certificate)"
            ))
        } else {
            SessionError::Unreachable { url: url.clone(), message }
        }
    })?;
    let auth = match &cfg.token {
        Some(t) => Some(
            format!("Bearer {t}")
                .parse()
                .map_err(|_| SessionError::Refused("the token has characters not allowed in a header".into()))?,
        ),
        None => None,
    };
    Ok(RenderClient::with_interceptor(channel, Auth(auth))
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES))
}

/// An error and its sources, "a: b: c" (tonic's transport errors say only
/// "transport error" at the top).
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut source = e.source();
    while let Some(inner) = source {
        s.push_str(": ");
        s.push_str(&inner.to_string());
        source = inner.source();
    }
    s
}

pub(super) fn refused(s: &Status) -> bool {
    matches!(
        s.code(),
        Code::Unauthenticated | Code::PermissionDenied | Code::FailedPrecondition | Code::InvalidArgument
    )
}
