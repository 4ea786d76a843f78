//! `evwm record`: write an evwm log (MCAP with zstd chunks, schemas, the spec attached and the
//! task in a metadata record; or JSON Lines) from another evwm log or from JSON Lines on
//! standard input, e.g. piped from a simulator.

use super::{EXIT_OK, EXIT_USAGE};
use clap::ValueEnum;
use evwm_logs::log::LogReader;
use evwm_logs::record::{JsonlLogWriter, LogInfo, McapLogWriter, WriteError};
use evwm_verify::state::Record;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Embed this task spec as an attachment (its file stem is the default task name).
    #[arg(long, value_name = "FILE")]
    spec: Option<PathBuf>,
    /// Task name for the metadata record (default: the spec's file stem, else the scene's task).
    #[arg(long)]
    task: Option<String>,
    /// Output format (default: from the output's extension, `.jsonl` or else MCAP).
    #[arg(long, value_enum)]
    format: Option<OutFormat>,
    /// Output file.
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
    /// Input log: MCAP or JSON Lines; `-` reads JSON Lines (or MCAP) from standard input.
    #[arg(value_name = "INPUT")]
    input: PathBuf,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum OutFormat {
    Mcap,
    Jsonl,
}

enum Sink {
    Mcap(Box<McapLogWriter<std::io::BufWriter<std::fs::File>>>),
    Jsonl(JsonlLogWriter<std::io::BufWriter<std::fs::File>>),
}

impl Sink {
    fn write(&mut self, r: &Record) -> Result<(), WriteError> {
        match (self, r) {
            (Sink::Mcap(w), Record::Scene(s)) => w.scene(s),
            (Sink::Mcap(w), Record::Frame(f)) => w.frame(f),
            (Sink::Jsonl(w), Record::Scene(s)) => w.scene(s),
            (Sink::Jsonl(w), Record::Frame(f)) => w.frame(f),
        }
    }
    fn finish(self) -> Result<(), WriteError> {
        match self {
            Sink::Mcap(w) => w.finish().map(drop),
            Sink::Jsonl(w) => w.finish().map(drop),
        }
    }
}

pub fn run(args: Args) -> u8 {
    let spec = match &args.spec {
        Some(p) => match std::fs::read_to_string(p) {
            Ok(t) => Some((
                p.file_name()
                    .map_or("spec.bddl".into(), |n| n.to_string_lossy().into_owned()),
                t,
                p.file_stem().map(|s| s.to_string_lossy().into_owned()),
            )),
            Err(e) => {
                eprintln!("error: cannot read `{}`: {e}", p.display());
                return EXIT_USAGE;
            }
        },
        None => None,
    };
    let reader = if args.input.as_os_str() == "-" {
        LogReader::new(std::io::stdin())
    } else {
        LogReader::open(&args.input)
    };
    let reader = match reader {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {}: {e}", args.input.display());
            return EXIT_USAGE;
        }
    };
    let format = args.format.unwrap_or_else(|| {
        if args.output.extension().is_some_and(|e| e == "jsonl") {
            OutFormat::Jsonl
        } else {
            OutFormat::Mcap
        }
    });
    let file = match std::fs::File::create(&args.output) {
        Ok(f) => std::io::BufWriter::new(f),
        Err(e) => {
            eprintln!("error: cannot create `{}`: {e}", args.output.display());
            return EXIT_USAGE;
        }
    };
    // The task name may come from the scene, which is the first record: read it first.
    let mut records = reader.peekable();
    let scene_task = match records.peek() {
        Some(Ok(Record::Scene(s))) => s.task.clone(),
        _ => None,
    };
    let info = LogInfo {
        task: args
            .task
            .clone()
            .or_else(|| spec.as_ref().and_then(|s| s.2.clone()))
            .or(scene_task),
        source: None,
        spec: spec.map(|(name, text, _)| (name, text)),
    };
    let mut sink = match format {
        OutFormat::Mcap => match McapLogWriter::new(file, &info) {
            Ok(w) => Sink::Mcap(Box::new(w)),
            Err(e) => {
                eprintln!("error: {}: {e}", args.output.display());
                return EXIT_USAGE;
            }
        },
        OutFormat::Jsonl => Sink::Jsonl(JsonlLogWriter::new(file)),
    };
    let (mut frames, mut status) = (0u64, EXIT_OK);
    for r in records {
        match r {
            Ok(rec) => {
                if matches!(rec, Record::Frame(_)) {
                    frames += 1;
                }
                if let Err(e) = sink.write(&rec) {
                    eprintln!("error: {}: {e}", args.output.display());
                    return EXIT_USAGE;
                }
            }
            Err(e) => {
                eprintln!("error: {}: {e}", args.input.display());
                status = EXIT_USAGE;
                break;
            }
        }
    }
    if let Err(e) = sink.finish() {
        eprintln!("error: {}: {e}", args.output.display());
        return EXIT_USAGE;
    }
    eprintln!(
        "recorded {frames} frame{} to {}",
        if frames == 1 { "" } else { "s" },
        args.output.display()
    );
    status
}
