//! `client upload`: clips and skeletons to the server, each as a header
//! then 64 KiB chunks, so a large capture never sits in memory twice. The
//! file conventions are the local CLI's: format by extension, an AMC's
//! skeleton from `--skeleton` or `SUBJECT.asf` beside it (uploaded first,
//! once), and a `PATH.labels` sidecar sent as the clip's label ranges.

use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use super::Channel;
use anyhow::{Context, bail};
use clap::Args;
use serde_json::{Value, json};
use tokio::sync::{mpsc, oneshot};
use tokio_stream::wrappers::ReceiverStream;

use super::status::status_error;
use crate::cli::clips::ReadArgs;
use crate::cli::output::{Output, emit, round, warn};
use crate::cli::table::Table;
use motioncost::mocap::Limits;
use motioncost::mocap::files::{find_skeleton, sidecar_path};
use motioncost::mocap::labels::{self, is_label};
use motioncost::service::pb;
use pb::clip_service_client::ClipServiceClient;

/// Bytes per upload chunk.
const CHUNK: usize = 64 * 1024;

#[derive(Debug, Args)]
pub struct UploadArgs {
    /// Clips (.bvh, .amc) and skeletons (.asf).
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// ASF skeleton for the AMC clips (default: SUBJECT.asf beside each).
    #[arg(long)]
    pub skeleton: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Labels of every frame of every clip, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub label: Vec<String>,
    #[arg(long)]
    pub json: bool,
}

pub async fn run(channel: Channel, args: &UploadArgs) -> anyhow::Result<()> {
    if let Some(bad) = args.label.iter().find(|l| !is_label(l)) {
        bail!("--label {bad:?}: not a label (letters, digits, _ - /)");
    }
    let mut uploader = Uploader {
        client: ClipServiceClient::new(channel),
        read: args.read.clone(),
        skeletons: HashMap::new(),
    };
    let named_skeleton = match &args.skeleton {
        Some(path) => Some(uploader.skeleton(path).await?),
        None => None,
    };
    let mut clips = Vec::with_capacity(args.files.len());
    for path in &args.files {
        let clip = match format_of(path)? {
            pb::ClipFormat::Asf => uploader.skeleton(path).await?,
            format => {
                let skeleton_id = match (format, &named_skeleton) {
                    (pb::ClipFormat::Amc, Some(s)) => s.id.clone(),
                    (pb::ClipFormat::Amc, None) => {
                        let Some(asf) = find_skeleton(path) else {
                            bail!(
                                "{}: no --skeleton given and no SUBJECT.asf beside it",
                                path.display()
                            );
                        };
                        uploader.skeleton(&asf).await?.id
                    }
                    _ => String::new(),
                };
                let sidecar = sidecar_path(path);
                let label_ranges = if sidecar.exists() {
                    std::fs::read_to_string(&sidecar)
                        .with_context(|| format!("reading {}", sidecar.display()))?
                } else {
                    String::new()
                };
                let header = pb::UploadHeader {
                    format: format.into(),
                    skeleton_id,
                    labels: args.label.clone(),
                    label_ranges,
                    ..uploader.header(path)
                };
                uploader.upload(path, header).await?
            }
        };
        clips.push(clip);
    }
    print_clips(&clips, Output::from_flag(args.json))
}

/// The client and the skeletons uploaded so far (by path, so an ASF beside
/// many AMC files goes up once).
struct Uploader {
    client: ClipServiceClient<Channel>,
    read: ReadArgs,
    skeletons: HashMap<PathBuf, pb::Clip>,
}

impl Uploader {
    fn header(&self, path: &Path) -> pb::UploadHeader {
        let name = path
            .file_name()
            .map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
        pb::UploadHeader {
            name,
            unit: self.read.unit.clone(),
            accept_implausible: self.read.accept_implausible,
            ..pb::UploadHeader::default()
        }
    }

    async fn skeleton(&mut self, path: &Path) -> anyhow::Result<pb::Clip> {
        let key = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
        if let Some(clip) = self.skeletons.get(&key) {
            return Ok(clip.clone());
        }
        let header = pb::UploadHeader { format: pb::ClipFormat::Asf.into(), ..self.header(path) };
        let clip = self.upload(path, header).await?;
        self.skeletons.insert(key, clip.clone());
        Ok(clip)
    }

    /// Streams `path` as `header` then its chunks. A file that fails to
    /// read part way cancels the call instead of ending the stream, so the
    /// server never stores a truncated upload.
    async fn upload(&mut self, path: &Path, header: pb::UploadHeader) -> anyhow::Result<pb::Clip> {
        let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let (tx, rx) = mpsc::channel(4);
        let first = pb::UploadRequest { part: Some(pb::upload_request::Part::Header(header)) };
        tx.send(first).await.ok();
        let (failed_tx, mut failed) = oneshot::channel();
        // Reads block, so they run on the blocking pool beside the call.
        tokio::task::spawn_blocking(move || {
            if let Err(err) = send_chunks(file, &tx) {
                // Hand over the sender too: the stream stays open until the
                // call is dropped, which cancels it.
                failed_tx.send((err, tx)).ok();
            }
        });
        let call = self.client.upload(ReceiverStream::new(rx));
        let response = tokio::select! {
            biased;
            Ok((err, _open)) = &mut failed => {
                return Err(err).with_context(|| format!("reading {}", path.display()));
            }
            response = call => response,
        };
        let response = response
            .map_err(status_error)
            .with_context(|| format!("uploading {}", path.display()))?;
        let Some(clip) = response.into_inner().clip else {
            bail!("uploading {}: the server answered without a clip", path.display());
        };
        Ok(clip)
    }
}

/// Sends the file's bytes as chunks until the end or until the call stops
/// reading.
fn send_chunks(mut file: File, tx: &mpsc::Sender<pb::UploadRequest>) -> std::io::Result<()> {
    loop {
        let mut chunk = Vec::with_capacity(CHUNK);
        (&mut file).take(CHUNK as u64).read_to_end(&mut chunk)?;
        if chunk.is_empty() {
            return Ok(());
        }
        let part = pb::UploadRequest { part: Some(pb::upload_request::Part::Chunk(chunk)) };
        if tx.blocking_send(part).is_err() {
            return Ok(());
        }
    }
}

/// The upload format of a file, by extension.
fn format_of(path: &Path) -> anyhow::Result<pb::ClipFormat> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    Ok(match ext.as_deref() {
        Some("bvh") => pb::ClipFormat::Bvh,
        Some("asf") => pb::ClipFormat::Asf,
        Some("amc") => pb::ClipFormat::Amc,
        _ => bail!("{}: unknown format: expected a .bvh, .asf or .amc file", path.display()),
    })
}

/// A clip as `upload` and `clips` print it.
#[must_use]
pub fn clip_json(clip: &pb::Clip) -> Value {
    json!({
        "id": clip.id,
        "name": clip.name,
        "frames": clip.frames,
        "fps": round(clip.fps, 4),
        "duration_s": round(clip.duration_s, 4),
        "labels": labels_of(clip),
        "unit": clip.unit,
        "height_m": round(clip.height_m, 4),
        "mean_speed_mps": round(clip.mean_speed_mps, 4),
        "top_speed_mps": round(clip.top_speed_mps, 4),
        "facing": { "source": clip.facing_source, "confidence": round(clip.facing_confidence, 3) },
        "warnings": clip.warnings,
    })
}

/// The clip's labels: whole-clip ones and those its sidecar ranges name
/// (as the server echoes them), sorted.
fn labels_of(clip: &pb::Clip) -> Vec<String> {
    let mut labels = labels::parse(clip.label_ranges.as_bytes(), usize::MAX, &Limits::default())
        .unwrap_or_default();
    labels.add_clip_labels(clip.labels.iter().map(String::as_str));
    labels.names().into_iter().map(str::to_string).collect()
}

/// `{"clips": [...]}` as JSON, or a table of one line per clip.
pub fn print_clips(clips: &[pb::Clip], output: Output) -> anyhow::Result<()> {
    if output == Output::Json {
        let clips: Vec<Value> = clips.iter().map(clip_json).collect();
        return output.print(&json!({ "clips": clips }));
    }
    let mut table =
        Table::new(["id", "name", "frames", "fps", "s", "height m", "top m/s", "labels"]);
    for c in clips {
        table.row([
            c.id.clone(),
            c.name.clone(),
            c.frames.to_string(),
            format!("{:.1}", c.fps),
            format!("{:.2}", c.duration_s),
            format!("{:.2}", c.height_m),
            format!("{:.2}", c.top_speed_mps),
            labels_of(c).join(","),
        ]);
    }
    emit(&table.to_string())?;
    for c in clips {
        warn(&c.name, &c.warnings);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_by_extension() {
        assert_eq!(format_of(Path::new("a/16_35.AMC")).unwrap(), pb::ClipFormat::Amc);
        assert_eq!(format_of(Path::new("16.asf")).unwrap(), pb::ClipFormat::Asf);
        assert_eq!(format_of(Path::new("x.bvh")).unwrap(), pb::ClipFormat::Bvh);
        assert!(format_of(Path::new("x.txt")).is_err());
        assert!(format_of(Path::new("bvh")).is_err());
    }

    #[test]
    fn labels_from_clip_and_ranges() {
        let clip = pb::Clip {
            labels: vec!["walk".into()],
            label_ranges: "# comment\nsneak\n0 10 run\n11 20 walk\n".into(),
            ..pb::Clip::default()
        };
        assert_eq!(labels_of(&clip), ["run", "sneak", "walk"]);
    }
}
