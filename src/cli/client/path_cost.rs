//! `client path-cost`: seconds from many start poses to targets, read from
//! a CSV file and sent in batches over one PathCost stream. A spawned task
//! sends every batch while this one reads answers, so requests and answers
//! overlap on the wire instead of taking turns.
//!
//! Input: a header line `id,x,y,heading_deg,tx,ty`, then one query a line
//! (meters, degrees counter-clockwise from +x). Output: `id,seconds`, the
//! seconds empty where the target is unreachable.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use super::Channel;
use anyhow::{Context, bail};
use clap::Args;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

use super::options::{ModelArgs, map_options};
use super::status::status_error;
use crate::cli::costmap::MapOptions;
use crate::cli::output::round;
use motioncost::service::pb;
use pb::query_service_client::QueryServiceClient;

/// Queries per batch.
const BATCH: usize = 1024;
/// The header line queries files start with.
const HEADER: &str = "id,x,y,heading_deg,tx,ty";

#[derive(Debug, Args)]
pub struct PathCostArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub map: MapOptions,
    /// Queries, CSV: id,x,y,heading_deg,tx,ty with that header line.
    #[arg(long)]
    pub queries: PathBuf,
    /// Where to write id,seconds (default stdout).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One query line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QueryLine {
    pub id: u64,
    pub start: (f64, f64, f64),
    pub target: (f64, f64),
}

pub async fn run(channel: Channel, args: &PathCostArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.queries)
        .with_context(|| format!("reading {}", args.queries.display()))?;
    let queries = parse_queries(&text).with_context(|| format!("in {}", args.queries.display()))?;
    let options = map_options(&args.map, None)?;
    let model = args.model.model();
    let mut out: Box<dyn Write> = match &args.out {
        Some(path) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    writeln!(out, "id,seconds")?;
    let expected = queries.len();
    let started = Instant::now();
    let (tx, rx) = mpsc::channel(8);
    // The only sender: the request stream ends when every batch is sent, or
    // stops early when the call has failed and `send` does.
    tokio::spawn(async move {
        for chunk in queries.chunks(BATCH) {
            let batch = pb::PathCostBatch {
                queries: chunk.iter().map(|q| q.message(&model)).collect(),
                options: Some(options.clone()),
                columns: None,
            };
            if tx.send(batch).await.is_err() {
                break;
            }
        }
    });
    let mut client = QueryServiceClient::new(channel);
    let mut answers =
        client.path_cost(ReceiverStream::new(rx)).await.map_err(status_error)?.into_inner();
    let mut received = 0usize;
    while let Some(batch) = answers.message().await.map_err(status_error)? {
        for a in &batch.answers {
            if a.reachable {
                writeln!(out, "{},{}", a.id, round(a.seconds, 4))?;
            } else {
                writeln!(out, "{},", a.id)?;
            }
        }
        received += batch.answers.len();
    }
    out.flush()?;
    if received != expected {
        bail!("the server answered {received} of {expected} queries");
    }
    let seconds = started.elapsed().as_secs_f64();
    eprintln!(
        "{received} answers in {seconds:.3} s ({:.0} answers/s)",
        received as f64 / seconds.max(1e-9)
    );
    Ok(())
}

impl QueryLine {
    fn message(&self, model: &pb::ModelRef) -> pb::PathCostQuery {
        let (x, y, heading_deg) = self.start;
        pb::PathCostQuery {
            id: self.id,
            model: Some(model.clone()),
            start: Some(pb::Pose { x_m: x, y_m: y, heading_rad: heading_deg.to_radians() }),
            target: Some(pb::Point { x_m: self.target.0, y_m: self.target.1 }),
            start_entity: String::new(),
        }
    }
}

/// Parses the queries CSV: the header, then `id,x,y,heading_deg,tx,ty`
/// lines (blank lines skipped); errors name the line.
pub fn parse_queries(text: &str) -> anyhow::Result<Vec<QueryLine>> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else { bail!("empty: expected the header {HEADER}") };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    if columns.join(",") != HEADER {
        bail!("line 1: header {header:?}, expected {HEADER}");
    }
    lines.map(|(i, line)| parse_line(line).with_context(|| format!("line {}", i + 1))).collect()
}

fn parse_line(line: &str) -> anyhow::Result<QueryLine> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    let [id, rest @ ..] = fields.as_slice() else { unreachable!("split yields a field") };
    if rest.len() != 5 {
        bail!("{line:?}: expected 6 fields ({HEADER}), got {}", fields.len());
    }
    let id: u64 = id.parse().with_context(|| format!("id {id:?} is not a whole number"))?;
    let mut v = [0.0; 5];
    for (slot, (field, name)) in v.iter_mut().zip(rest.iter().zip(HEADER.split(',').skip(1))) {
        let value: f64 =
            field.parse().with_context(|| format!("{name} {field:?} is not a number"))?;
        if !value.is_finite() {
            bail!("{name} {field:?} is not finite");
        }
        *slot = value;
    }
    Ok(QueryLine { id, start: (v[0], v[1], v[2]), target: (v[3], v[4]) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_queries() {
        let q =
            parse_queries("id,x,y,heading_deg,tx,ty\n7,1,2,90,3.5,-4\n\n8, 0,0,0 ,1,1\n").unwrap();
        assert_eq!(q.len(), 2);
        assert_eq!(q[0], QueryLine { id: 7, start: (1.0, 2.0, 90.0), target: (3.5, -4.0) });
        assert_eq!(q[1].id, 8);
        let m = q[0].message(&pb::ModelRef::default());
        assert!((m.start.unwrap().heading_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(parse_queries("id,x,y,heading_deg,tx,ty\n").unwrap().is_empty());
    }

    #[test]
    fn errors_name_the_line() {
        let err = |text: &str| format!("{:#}", parse_queries(text).unwrap_err());
        assert!(err("").contains("header"));
        assert!(err("id,x,y\n1,2,3\n").contains("line 1"));
        let e = err("id,x,y,heading_deg,tx,ty\n1,0,0,0,1,1\n2,0,0,0,1\n");
        assert!(e.contains("line 3") && e.contains("6 fields"), "{e}");
        assert!(err("id,x,y,heading_deg,tx,ty\n-1,0,0,0,1,1\n").contains("id"));
        assert!(err("id,x,y,heading_deg,tx,ty\n1,0,nan,0,1,1\n").contains("y"));
        assert!(err("id,x,y,heading_deg,tx,ty\n1,0,0,0,1,x\n").contains("ty"));
    }
}
