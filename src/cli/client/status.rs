//! gRPC errors as people read them: the status code, the server's message
//! and, for INVALID_ARGUMENT, each field the server named and why.

use tonic::Status;
use tonic_types::StatusExt;

/// An error that prints the code, message and any `BadRequest` field
/// violations of `status`.
pub fn status_error(status: Status) -> anyhow::Error {
    anyhow::anyhow!(describe(&status))
}

fn describe(status: &Status) -> String {
    let mut text = format!("server said {:?}: {}", status.code(), status.message());
    if let Some(bad) = status.get_details_bad_request() {
        for v in &bad.field_violations {
            text.push_str(&format!("\n  {}: {}", v.field, v.description));
        }
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::Code;
    use tonic_types::{ErrorDetails, StatusExt};

    #[test]
    fn code_message_and_field_violations() {
        let details = ErrorDetails::with_bad_request_violation("options.grid.cells", "must be > 0");
        let status = Status::with_error_details(Code::InvalidArgument, "bad grid", details);
        let text = describe(&status);
        assert!(text.contains("InvalidArgument: bad grid"), "{text}");
        assert!(text.contains("options.grid.cells: must be > 0"), "{text}");
        assert_eq!(describe(&Status::not_found("no class")), "server said NotFound: no class");
    }
}
