//! Where the recording goes: always the file, plus a viewer spawned (`--viewer`) or running
//! (`--connect`).

use crate::args::Args;
use crate::error::RecorderError;
use crate::rr;
use rr::external::re_uri;
use rr::RecordingStream;
use std::path::PathBuf;

/// The file `exe` in a folder of `PATH`, if any.
fn on_path(exe: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| std::env::split_paths(&paths).map(|d| d.join(exe)).find(|p| p.is_file()))
}

/// `url` as a rerun proxy URL (what `--connect` takes).
fn proxy_uri(url: &str) -> Result<re_uri::ProxyUri, RecorderError> {
    url.parse::<re_uri::ProxyUri>().map_err(|source| RecorderError::ConnectUrl { url: url.to_string(), source })
}

/// The URL of a viewer listening on `port` of this machine.
fn local_viewer_url(port: u16) -> String {
    format!("rerun+http://127.0.0.1:{port}/proxy")
}

/// Where to stream besides the file: `--connect`'s URL, or the viewer `--viewer` spawns from
/// the `rerun` on PATH (when there is none, `--connect`'s URL or none: the file only, and how
/// to open it is printed on stderr).
pub fn viewer_url(args: &Args) -> Result<Option<String>, RecorderError> {
    if !args.run.viewer {
        return Ok(args.run.connect.clone());
    }
    if on_path("rerun").is_none() {
        eprintln!(
            "swarm-recorder: no `rerun` binary on PATH, recording to the file only; open it with: rerun {}",
            args.out_path().display()
        );
        return Ok(args.run.connect.clone());
    }
    let info = rr::spawn(&rr::SpawnOptions::default()).map_err(RecorderError::SpawnViewer)?;
    Ok(Some(local_viewer_url(info.port)))
}

/// The recording stream of `args`: always the file, plus the viewer at `url`.
pub fn open_stream(args: &Args, recording_id: &str, url: Option<&str>) -> Result<RecordingStream, RecorderError> {
    let out = args.out_path();
    let builder = rr::RecordingStreamBuilder::new("swarm").recording_id(recording_id);
    let file = rr::sink::FileSink::new(&out).map_err(|source| RecorderError::CreateFile { path: out.clone(), source })?;
    let rec = match url {
        Some(url) => builder.set_sinks((file, rr::sink::GrpcSink::new(proxy_uri(url)?))),
        None => builder.set_sinks((file,)),
    };
    rec.map_err(RecorderError::StartRecording)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::args::DEFAULT_CONNECT_URL;

    #[test]
    fn proxy_urls() {
        assert!(proxy_uri(DEFAULT_CONNECT_URL).is_ok());
        assert!(proxy_uri(&local_viewer_url(9877)).is_ok());
        assert_eq!(local_viewer_url(9877), "rerun+http://127.0.0.1:9877/proxy");
        let e = proxy_uri("http://127.0.0.1:9876").expect_err("not a rerun URL").to_string();
        assert!(e.starts_with("--connect http://127.0.0.1:9876: not a rerun proxy URL ("), "{e}");
        assert!(e.ends_with(&format!("); expected e.g. {DEFAULT_CONNECT_URL}")), "{e}");
    }

    #[test]
    fn a_binary_is_found_on_path() {
        assert!(on_path("sh").is_some());
        assert!(on_path("no-such-binary-swarm-recorder-test").is_none());
    }
}
