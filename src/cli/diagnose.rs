//! `gearbox-diag diagnose`: the request JSON of `POST /diagnose` in, its response JSON out,
//! through the same code path as the service ([`DiagnosisModel::diagnose_body`]).

use std::io::{Read, Write};
use std::path::PathBuf;

use clap::Args;

use crate::learn::diagnosis::sample_arrays;
use crate::learn::{default_model, DiagnoseBody, DiagnosisModel};
use crate::model_io::ModelFileIo;

/// Arguments of `diagnose`.
#[derive(Debug, Args)]
pub struct DiagnoseArgs {
    /// Model file (default: the model compiled into the binary).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Request JSON file, or `-` for standard input.
    #[arg(long, default_value = "-")]
    pub input: PathBuf,
    /// Pretty-print the response.
    #[arg(long)]
    pub pretty: bool,
}

/// Runs `diagnose`.
pub fn run(args: &DiagnoseArgs) -> Result<(), String> {
    let model = match &args.model {
        Some(p) => DiagnosisModel::load(p).map_err(|e| e.to_string())?,
        None => default_model(),
    };
    let mut text = Vec::new();
    if args.input.as_os_str() == "-" {
        std::io::stdin()
            .read_to_end(&mut text)
            .map_err(|e| format!("cannot read standard input: {e}"))?;
    } else {
        text = std::fs::read(&args.input)
            .map_err(|e| format!("cannot read {}: {e}", args.input.display()))?;
    }
    let body: DiagnoseBody =
        sample_arrays::from_slice(&text).map_err(|e| format!("invalid request: {e}"))?;
    let reply = model.diagnose_body(&body).map_err(|e| e.to_string())?;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let written = if args.pretty {
        serde_json::to_writer_pretty(&mut out, &reply)
    } else {
        serde_json::to_writer(&mut out, &reply)
    };
    written.map_err(|e| format!("cannot write the response: {e}"))?;
    writeln!(out)
        .and_then(|_| out.flush())
        .map_err(|e| format!("cannot write the response: {e}"))
}
