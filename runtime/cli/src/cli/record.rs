//! `evwm record`: write an evwm log (MCAP with zstd chunks, schemas, the spec attached and the
//! task in a metadata record; or JSON Lines) from another evwm log or from JSON Lines on
//! standard input, e.g. piped from a simulator.

use super::{EXIT_OK, EXIT_USAGE};
use clap::ValueEnum;
use evwm_logs::log::{FrameEncoding, LogReader};
use evwm_logs::record::{JsonlLogWriter, LogInfo, McapLogWriter, WriteError};
use evwm_verify::state::Record;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// `[SPEC] INPUT`: the task spec to embed as an attachment (its file stem is the default task
    /// name), then the input log: MCAP or JSON Lines; `-` reads JSON Lines (or MCAP) from
    /// standard input. With one path, it is the input.
    #[arg(value_name = "PATH", num_args = 1..=2, required = true)]
    paths: Vec<PathBuf>,
    /// The spec, as a flag (the old spelling; the positional SPEC is the convention).
    #[arg(long, value_name = "FILE", hide = true)]
    spec: Option<PathBuf>,
    /// Task name for the metadata record (default: the spec's file stem, else the scene's task).
    #[arg(long)]
    task: Option<String>,
    /// The container written (default: from the output's extension, `.jsonl` or else MCAP;
    /// `--format` is the old spelling).
    #[arg(long, value_enum, alias = "format")]
    container: Option<Container>,
    /// How an MCAP log's frames are encoded: `json` (`evwm.frame/1`) or `binary`
    /// (`evwm.frame.bin/1`, runtime/logs/schema/evwm.frame.bin.md: the same content, faster to
    /// check). JSON Lines logs are JSON.
    #[arg(long, value_enum, default_value_t = Encoding::Json)]
    encoding: Encoding,
    /// Output file.
    #[arg(short, long = "out", alias = "output", value_name = "FILE")]
    output: PathBuf,
}

/// `--encoding` of `evwm record`, `evwm run` and `evwm dataset`.
#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub enum Encoding {
    Json,
    Binary,
}

impl Encoding {
    pub fn frames(self) -> FrameEncoding {
        match self {
            Encoding::Json => FrameEncoding::Json,
            Encoding::Binary => FrameEncoding::Binary,
        }
    }
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum Container {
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
    let (spec_path, input) = match (args.paths.as_slice(), &args.spec) {
        ([input], spec) => (spec.clone(), input.clone()),
        ([spec, input], None) => (Some(spec.clone()), input.clone()),
        (_, _) => {
            eprintln!("error: give the spec once: `evwm record SPEC INPUT -o OUT` (or `--spec SPEC INPUT`)");
            return EXIT_USAGE;
        }
    };
    let spec = match &spec_path {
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
    let reader = if input.as_os_str() == "-" {
        LogReader::new(std::io::stdin())
    } else {
        LogReader::open(&input)
    };
    let reader = match reader {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {}: {e}", input.display());
            return EXIT_USAGE;
        }
    };
    let format = args.container.unwrap_or_else(|| {
        if args.output.extension().is_some_and(|e| e == "jsonl") {
            Container::Jsonl
        } else {
            Container::Mcap
        }
    });
    if format == Container::Jsonl && args.encoding != Encoding::Json {
        eprintln!("error: JSON Lines logs are JSON: `--encoding binary` needs an MCAP output");
        return EXIT_USAGE;
    }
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
        Container::Mcap => {
            match McapLogWriter::with_encoding(file, &info, args.encoding.frames()) {
                Ok(w) => Sink::Mcap(Box::new(w)),
                Err(e) => {
                    eprintln!("error: {}: {e}", args.output.display());
                    return EXIT_USAGE;
                }
            }
        }
        Container::Jsonl => Sink::Jsonl(JsonlLogWriter::new(file)),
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
                eprintln!("error: {}: {e}", input.display());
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
