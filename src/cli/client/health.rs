//! `client health`: the server's standard `grpc.health.v1` answers, the
//! overall entry and each motioncost service's, without grpcurl. The
//! command fails (exit 1) when any service asked about is not SERVING,
//! so a script or a probe can wait on it.

use anyhow::{Context, bail};
use clap::Args;
use serde_json::json;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};

use super::Channel;
use super::status::status_error;
use crate::cli::output::{Output, emit};
use crate::cli::table::Table;
use motioncost::service::server::SERVICES;

#[derive(Debug, Args)]
pub struct HealthArgs {
    /// Ask about this service alone, by its full proto name (e.g.
    /// motioncost.v1.QueryService); default the overall entry and every
    /// motioncost service.
    #[arg(long)]
    pub service: Option<String>,
    #[arg(long)]
    pub json: bool,
}

pub async fn run(channel: Channel, args: &HealthArgs) -> anyhow::Result<()> {
    let mut client = HealthClient::new(channel);
    let asked: Vec<&str> = match &args.service {
        Some(service) => vec![service.as_str()],
        None => std::iter::once("").chain(SERVICES).collect(),
    };
    let mut answers = Vec::with_capacity(asked.len());
    for service in asked {
        let request = HealthCheckRequest { service: service.to_string() };
        let status = client
            .check(request)
            .await
            .map_err(status_error)
            .with_context(|| format!("checking the health of {}", shown(service)))?
            .into_inner()
            .status;
        let status = ServingStatus::try_from(status).unwrap_or(ServingStatus::Unknown);
        answers.push((service, status));
    }
    let not_serving: Vec<String> = answers
        .iter()
        .filter(|(_, status)| *status != ServingStatus::Serving)
        .map(|(service, status)| format!("{} is {}", shown(service), status.as_str_name()))
        .collect();
    let output = Output::from_flag(args.json);
    if output == Output::Json {
        let services: Vec<_> = answers
            .iter()
            .map(|(service, status)| json!({ "service": service, "status": status.as_str_name() }))
            .collect();
        output.print(&json!({ "serving": not_serving.is_empty(), "services": services }))?;
    } else {
        let mut table = Table::new(["service", "status"]);
        for (service, status) in &answers {
            table.row([shown(service), status.as_str_name().to_string()]);
        }
        emit(&table.to_string())?;
    }
    if !not_serving.is_empty() {
        bail!("not serving: {}", not_serving.join(", "));
    }
    Ok(())
}

/// A service as people read it: the overall entry has the empty name.
fn shown(service: &str) -> String {
    if service.is_empty() { "(overall)".to_string() } else { service.to_string() }
}
