//! `formlog plot`: a recording's figures as SVG.

use crate::cli::PlotArgs;
use crate::exit::Code;
use formlog_core::analysis::PlotData;
use formlog_core::recording::{parse_message, Item, RecordingReader, WorldKind};
use formlog_core::ros2::References;
use formlog_core::schemas::Message;
use formlog_core::schemas::MessageKind;
use std::path::Path;

/// Runs the verb.
pub(crate) fn run(a: PlotArgs) -> anyhow::Result<Code> {
    crate::plot::refuse_overwrite(&a.out, a.force)?;
    let data = read(&a.file)?;
    for path in crate::plot::write_run(&a.out, &data, a.force)? {
        crate::outln!("{}", path.display())?;
    }
    Ok(Code::Ok)
}

/// The series of a recording's figures.
///
/// An imported recording has no true poses: its measured poses, each with the scenario's
/// reference at its instant, draw its paths instead.
pub(crate) fn read(file: &Path) -> anyhow::Result<PlotData> {
    let src = formlog_core::recording::source(file)?;
    let mut data = PlotData::new(&src.run.strategy, src.config.controller.kv, src.config.robots.len());
    let measured = (src.run.world == WorldKind::Imported).then(|| References::new(&src.config));
    let mut reader = RecordingReader::open(file)?;
    while let Some(item) = reader.next() {
        if let Item::Message { channel, data: bytes, .. } = item? {
            match (channel.kind, &measured) {
                (
                    Some(MessageKind::TruePose | MessageKind::VelocityCommand | MessageKind::TriggerDecision),
                    _,
                ) => data.add(&parse_message(file, channel, bytes)?),
                (Some(MessageKind::CameraMeasurement), Some(references)) => {
                    if let Message::CameraMeasurement(m) = parse_message(file, channel, bytes)? {
                        data.add(&Message::TruePose(references.sample(&m)));
                    }
                }
                _ => {}
            }
        }
    }
    Ok(data)
}
