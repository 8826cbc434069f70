//! The methods the server answers, read from the services' own
//! descriptor sets, so that the metric labels of a call (service, method,
//! streaming type) never drift from the protos.

use std::collections::HashMap;
use std::sync::Arc;

use prost::Message;
use prost_types::FileDescriptorSet;

use crate::service::pb;

/// A method's metric labels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Method {
    /// Full proto name, `motioncost.v1.ClipService`.
    pub service: Arc<str>,
    pub name: Arc<str>,
    /// `unary`, `client_stream`, `server_stream` or `bidi_stream`.
    pub kind: &'static str,
}

/// Methods by request path (`/motioncost.v1.ClipService/Upload`).
#[derive(Debug)]
pub struct Methods {
    by_path: HashMap<String, Method>,
    /// What a path of no known method counts as: one label set however
    /// many paths a caller makes up.
    unknown: Method,
}

impl Methods {
    /// The methods of every service [`crate::service::start`] serves: ours,
    /// health and both reflection versions.
    ///
    /// # Errors
    /// A descriptor set does not decode (a build problem).
    pub fn served() -> Result<Self, prost::DecodeError> {
        Self::from_descriptor_sets(&[
            pb::FILE_DESCRIPTOR_SET,
            tonic_health::pb::FILE_DESCRIPTOR_SET,
            tonic_reflection::pb::v1::FILE_DESCRIPTOR_SET,
            tonic_reflection::pb::v1alpha::FILE_DESCRIPTOR_SET,
        ])
    }

    /// The methods of the services in encoded `FileDescriptorSet`s.
    ///
    /// # Errors
    /// A set does not decode.
    pub fn from_descriptor_sets(sets: &[&[u8]]) -> Result<Self, prost::DecodeError> {
        let mut by_path = HashMap::new();
        for set in sets {
            for file in FileDescriptorSet::decode(*set)?.file {
                for service in &file.service {
                    let full = match file.package() {
                        "" => service.name().to_string(),
                        package => format!("{package}.{}", service.name()),
                    };
                    let full: Arc<str> = full.into();
                    for method in &service.method {
                        let kind = match (method.client_streaming(), method.server_streaming()) {
                            (false, false) => "unary",
                            (true, false) => "client_stream",
                            (false, true) => "server_stream",
                            (true, true) => "bidi_stream",
                        };
                        let found =
                            Method { service: Arc::clone(&full), name: method.name().into(), kind };
                        by_path.insert(format!("/{full}/{}", method.name()), found);
                    }
                }
            }
        }
        let unknown = Method { service: "unknown".into(), name: "unknown".into(), kind: "unary" };
        Ok(Self { by_path, unknown })
    }

    pub fn find(&self, path: &str) -> &Method {
        self.by_path.get(path).unwrap_or(&self.unknown)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_served_method_has_its_streaming_type_and_strangers_share_one() {
        let methods = Methods::served().unwrap();
        let kind = |path: &str| methods.find(path).kind;
        assert_eq!(kind("/motioncost.v1.ClipService/GetClip"), "unary");
        assert_eq!(kind("/motioncost.v1.ClipService/Upload"), "client_stream");
        assert_eq!(kind("/motioncost.v1.GraphService/BuildGraph"), "server_stream");
        assert_eq!(kind("/motioncost.v1.GraphService/ValidateClass"), "server_stream");
        assert_eq!(kind("/motioncost.v1.QueryService/PathCost"), "bidi_stream");
        assert_eq!(kind("/grpc.health.v1.Health/Watch"), "server_stream");
        let reflection = methods.find("/grpc.reflection.v1.ServerReflection/ServerReflectionInfo");
        assert_eq!(&*reflection.service, "grpc.reflection.v1.ServerReflection");
        assert_eq!(reflection.kind, "bidi_stream");
        let upload = methods.find("/motioncost.v1.ClipService/Upload");
        assert_eq!((&*upload.service, &*upload.name), ("motioncost.v1.ClipService", "Upload"));
        let made_up = methods.find("/motioncost.v1.ClipService/Nope");
        assert_eq!(made_up, methods.find("/x/y"));
        assert_eq!(&*made_up.name, "unknown");
    }
}
