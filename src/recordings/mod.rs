//! Labelled measured recordings: CSV files (one column per channel, a header row) and the manifest
//! that gives each file its label, sampling rate, channel mapping and group.
//!
//! Sits beside the simulator as the other source of training data: a recording becomes windows and
//! features exactly like a simulated run, and one recording never sits in both train and test.
//! Parsing takes readers, so it is tested without files; [`Manifest::load`] and
//! [`Recording::from_file`] are the only functions that touch the file system.

use std::collections::BTreeMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Why a recording or manifest was rejected; every variant names the file (and line, where
/// there is one).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be read.
    #[error("{file}: cannot read: {reason}")]
    Io {
        /// File name.
        file: String,
        /// The operating system's reason.
        reason: String,
    },
    /// The file has no header row.
    #[error("{file}: empty file (expected a header row naming the channels)")]
    Empty {
        /// File name.
        file: String,
    },
    /// The header has an empty or repeated column name.
    #[error("{file}:1: bad header: {reason}")]
    BadHeader {
        /// File name.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// A row has a different number of fields than the header.
    #[error("{file}:{line}: {found} fields, the header has {expected}")]
    Ragged {
        /// File name.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Fields in the header.
        expected: usize,
        /// Fields in this row.
        found: usize,
    },
    /// A field is not a finite number.
    #[error("{file}:{line}: column {column:?} holds {text:?}, not a finite number")]
    NotANumber {
        /// File name.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Column name.
        column: String,
        /// The offending text.
        text: String,
    },
    /// The file has a header but no data rows.
    #[error("{file}: no data rows after the header")]
    NoRows {
        /// File name.
        file: String,
    },
    /// The manifest is not valid TOML/JSON of the expected shape.
    #[error("{file}: bad manifest: {reason}")]
    BadManifest {
        /// Manifest file.
        file: String,
        /// Parser message.
        reason: String,
    },
    /// A manifest entry has no label.
    #[error("{file}:{}recording {entry} ({recording}) has no label", line.map(|l| format!("{l}: ")).unwrap_or_else(|| " ".into()))]
    MissingLabel {
        /// Manifest file.
        file: String,
        /// 1-based line where the entry starts (its `[[recordings]]` header in TOML, its
        /// `"file"` key in JSON), when it can be found.
        line: Option<usize>,
        /// 1-based entry number.
        entry: usize,
        /// The recording's file.
        recording: String,
    },
    /// A manifest entry maps a column the file does not have.
    #[error("{file}: no column {column:?} (columns: {available})")]
    MissingColumn {
        /// Recording file.
        file: String,
        /// The mapped column.
        column: String,
        /// The header's columns.
        available: String,
    },
    /// A manifest value is out of range.
    #[error("{file}: {reason}")]
    Invalid {
        /// Manifest or recording file.
        file: String,
        /// What is wrong.
        reason: String,
    },
}

/// One measured recording: named channels of equal length.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Where it came from (file name), for error messages and reports.
    pub source: String,
    /// Column names, in file order.
    pub channel_names: Vec<String>,
    /// One vector per channel.
    pub channels: Vec<Vec<f64>>,
}

impl Recording {
    /// Parses CSV text: a header row of channel names, then rows of finite numbers.
    pub fn from_csv<R: BufRead>(reader: R, source: &str) -> Result<Self, RecordingError> {
        let mut lines = reader.lines().enumerate();
        let header = loop {
            match lines.next() {
                None => {
                    return Err(RecordingError::Empty {
                        file: source.into(),
                    })
                }
                Some((_, Err(e))) => {
                    return Err(RecordingError::Io {
                        file: source.into(),
                        reason: e.to_string(),
                    })
                }
                Some((_, Ok(l))) if l.trim().is_empty() => continue,
                Some((_, Ok(l))) => break l,
            }
        };
        let names: Vec<String> = header
            .trim_start_matches('\u{feff}')
            .split(',')
            .map(|s| s.trim().trim_matches('"').to_string())
            .collect();
        for (i, n) in names.iter().enumerate() {
            if n.is_empty() {
                return Err(RecordingError::BadHeader {
                    file: source.into(),
                    reason: format!("column {} has no name", i + 1),
                });
            }
            if names[..i].contains(n) {
                return Err(RecordingError::BadHeader {
                    file: source.into(),
                    reason: format!("column {n:?} appears twice"),
                });
            }
            if n.parse::<f64>().is_ok() {
                return Err(RecordingError::BadHeader {
                    file: source.into(),
                    reason: format!("the first row holds numbers ({n:?}), not channel names"),
                });
            }
        }
        let mut channels = vec![Vec::new(); names.len()];
        for (index, line) in lines {
            let line = line.map_err(|e| RecordingError::Io {
                file: source.into(),
                reason: e.to_string(),
            })?;
            let line_no = index + 1;
            if line.trim().is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != names.len() {
                return Err(RecordingError::Ragged {
                    file: source.into(),
                    line: line_no,
                    expected: names.len(),
                    found: fields.len(),
                });
            }
            for ((field, name), column) in fields.iter().zip(&names).zip(channels.iter_mut()) {
                let text = field.trim();
                match text.parse::<f64>() {
                    Ok(v) if v.is_finite() => column.push(v),
                    _ => {
                        return Err(RecordingError::NotANumber {
                            file: source.into(),
                            line: line_no,
                            column: name.clone(),
                            text: text.into(),
                        })
                    }
                }
            }
        }
        if channels.first().is_none_or(|c| c.is_empty()) {
            return Err(RecordingError::NoRows {
                file: source.into(),
            });
        }
        Ok(Self {
            source: source.into(),
            channel_names: names,
            channels,
        })
    }

    /// Reads a CSV file.
    pub fn from_file(path: &Path) -> Result<Self, RecordingError> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| RecordingError::Io {
            file: name.clone(),
            reason: e.to_string(),
        })?;
        Self::from_csv(std::io::BufReader::new(file), &name)
    }

    /// Samples in each channel.
    pub fn len(&self) -> usize {
        self.channels.first().map_or(0, Vec::len)
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Samples of one column.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.channel_names
            .iter()
            .position(|n| n == name)
            .map(|i| self.channels[i].as_slice())
    }
}

/// One entry of a manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestEntry {
    /// CSV file, relative to the manifest's folder.
    pub file: PathBuf,
    /// Class label (for example `healthy`, `broken_tooth`, `crack_1.3mm`).
    #[serde(default)]
    pub label: Option<String>,
    /// Sampling rate; absent means unknown (the model then works in per-sample units).
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    /// Shaft speed, when known.
    #[serde(default)]
    pub shaft_speed_hz: Option<f64>,
    /// Operating-condition group (for example the load), for leave-one-group-out evaluation.
    #[serde(default)]
    pub group: Option<String>,
    /// CSV column -> channel name in the model's input contract (default: every column as is).
    #[serde(default)]
    pub channels: BTreeMap<String, String>,
}

/// A list of labelled recordings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Quantity every channel measures (default `acceleration`).
    #[serde(default = "default_quantity")]
    pub quantity: String,
    /// Unit of every channel (default `raw`: an uncalibrated sensor).
    #[serde(default = "default_unit")]
    pub unit: String,
    /// The recordings.
    pub recordings: Vec<ManifestEntry>,
    /// Folder the entries' paths are relative to (set by [`Manifest::load`]).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

fn default_quantity() -> String {
    "acceleration".into()
}

fn default_unit() -> String {
    "raw".into()
}

/// A manifest entry read and mapped: channels renamed per the manifest, label checked.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledRecording {
    /// The entry.
    pub entry: ManifestEntry,
    /// Its label.
    pub label: String,
    /// Channel names after mapping, in a stable (sorted) order.
    pub channel_names: Vec<String>,
    /// Samples, one vector per mapped channel.
    pub channels: Vec<Vec<f64>>,
}

impl Manifest {
    /// Parses a manifest (TOML, or JSON when the text starts with `{`) and checks every entry.
    pub fn parse(text: &str, source: &str) -> Result<Self, RecordingError> {
        let bad = |reason: String| RecordingError::BadManifest {
            file: source.into(),
            reason,
        };
        let manifest: Manifest = if text.trim_start().starts_with('{') {
            serde_json::from_str(text).map_err(|e| bad(e.to_string()))?
        } else {
            toml::from_str(text).map_err(|e| bad(e.to_string()))?
        };
        if manifest.recordings.is_empty() {
            return Err(bad("no recordings listed".into()));
        }
        for (i, entry) in manifest.recordings.iter().enumerate() {
            if entry.label.as_deref().is_none_or(|l| l.trim().is_empty()) {
                return Err(RecordingError::MissingLabel {
                    file: source.into(),
                    line: entry_line(text, i),
                    entry: i + 1,
                    recording: entry.file.display().to_string(),
                });
            }
            for (name, value) in [
                ("sample_rate_hz", entry.sample_rate_hz),
                ("shaft_speed_hz", entry.shaft_speed_hz),
            ] {
                if let Some(v) = value {
                    if !(v.is_finite() && v > 0.0 && v <= 1e7) {
                        return Err(RecordingError::Invalid {
                            file: source.into(),
                            reason: format!(
                                "recording {} ({}): {name} = {v} must be > 0 and at most 1e7",
                                i + 1,
                                entry.file.display()
                            ),
                        });
                    }
                }
            }
        }
        Ok(manifest)
    }

    /// Reads and parses a manifest file; entry paths become relative to its folder.
    pub fn load(path: &Path) -> Result<Self, RecordingError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| RecordingError::Io {
            file: name.clone(),
            reason: e.to_string(),
        })?;
        let mut manifest = Self::parse(&text, &name)?;
        manifest.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(manifest)
    }

    /// Reads every recording and applies the channel mapping.
    pub fn read_all(&self) -> Result<Vec<LabelledRecording>, RecordingError> {
        self.recordings
            .iter()
            .map(|entry| {
                let path = self.base_dir.join(&entry.file);
                let rec = Recording::from_file(&path)?;
                map_channels(entry, rec)
            })
            .collect()
    }
}

/// 1-based line of the `index`-th (0-based) recording entry of a manifest's text: the line of
/// its `[[recordings]]` header (TOML) or of its `"file"` key (JSON).
fn entry_line(text: &str, index: usize) -> Option<usize> {
    let json = text.trim_start().starts_with('{');
    text.lines()
        .enumerate()
        .flat_map(|(i, l)| {
            let hits = if json {
                l.matches("\"file\"").count()
            } else {
                usize::from(l.trim_start().starts_with("[[recordings]]"))
            };
            std::iter::repeat_n(i + 1, hits)
        })
        .nth(index)
}

/// Applies an entry's column mapping to a parsed recording.
pub fn map_channels(
    entry: &ManifestEntry,
    rec: Recording,
) -> Result<LabelledRecording, RecordingError> {
    let label = entry.label.clone().unwrap_or_default();
    let mapping: Vec<(String, String)> = if entry.channels.is_empty() {
        rec.channel_names
            .iter()
            .map(|n| (n.clone(), n.clone()))
            .collect()
    } else {
        entry
            .channels
            .iter()
            .map(|(c, n)| (c.clone(), n.clone()))
            .collect()
    };
    let mut pairs = Vec::with_capacity(mapping.len());
    for (column, name) in mapping {
        let samples = rec
            .column(&column)
            .ok_or_else(|| RecordingError::MissingColumn {
                file: rec.source.clone(),
                column: column.clone(),
                available: rec.channel_names.join(", "),
            })?;
        pairs.push((name, samples.to_vec()));
    }
    pairs.sort_by(|a, b| a.0.cmp(&b.0));
    let (channel_names, channels) = pairs.into_iter().unzip();
    Ok(LabelledRecording {
        entry: entry.clone(),
        label,
        channel_names,
        channels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Recording, RecordingError> {
        Recording::from_csv(text.as_bytes(), "x.csv")
    }

    #[test]
    fn reads_a_well_formed_csv() {
        let r = parse("a1,a2\n1.5,2\n-3,4e-1\n").unwrap();
        assert_eq!(r.channel_names, ["a1", "a2"]);
        assert_eq!(r.channels, vec![vec![1.5, -3.0], vec![2.0, 0.4]]);
    }

    #[test]
    fn malformed_csv_errors_name_file_and_line() {
        assert_eq!(
            parse("a1,a2\n1,2\n3\n").unwrap_err().to_string(),
            "x.csv:3: 1 fields, the header has 2"
        );
        assert_eq!(
            parse("a1,a2\n1,2\n3,abc\n").unwrap_err().to_string(),
            "x.csv:3: column \"a2\" holds \"abc\", not a finite number"
        );
        assert!(matches!(parse(""), Err(RecordingError::Empty { .. })));
        assert!(matches!(
            parse("a1,a2\n"),
            Err(RecordingError::NoRows { .. })
        ));
        assert!(matches!(
            parse("1,2\n3,4\n"),
            Err(RecordingError::BadHeader { .. })
        ));
        assert!(matches!(
            parse("a,a\n1,2\n"),
            Err(RecordingError::BadHeader { .. })
        ));
        assert!(matches!(
            parse("a,b\n1,NaN\n"),
            Err(RecordingError::NotANumber { line: 2, .. })
        ));
    }

    #[test]
    fn manifest_requires_labels_and_sane_rates() {
        let ok = Manifest::parse(
            "[[recordings]]\nfile = \"h.csv\"\nlabel = \"healthy\"\ngroup = \"0\"\n",
            "m.toml",
        )
        .unwrap();
        assert_eq!(ok.quantity, "acceleration");
        assert_eq!(ok.recordings[0].sample_rate_hz, None);
        let missing = Manifest::parse("[[recordings]]\nfile = \"h.csv\"\n", "m.toml").unwrap_err();
        assert_eq!(
            missing.to_string(),
            "m.toml:1: recording 1 (h.csv) has no label"
        );
        let rate = Manifest::parse(
            "[[recordings]]\nfile = \"h.csv\"\nlabel = \"x\"\nsample_rate_hz = -5\n",
            "m.toml",
        );
        assert!(matches!(rate, Err(RecordingError::Invalid { .. })));
        let json = Manifest::parse(
            r#"{"recordings": [{"file": "a.csv", "label": "b"}]}"#,
            "m.json",
        );
        assert!(json.is_ok());
        let json = Manifest::parse(
            "{\"recordings\": [\n {\"file\": \"a.csv\", \"label\": \"b\"},\n {\"file\": \"c.csv\"}]}",
            "m.json",
        );
        assert_eq!(
            json.unwrap_err().to_string(),
            "m.json:3: recording 2 (c.csv) has no label"
        );
        assert!(Manifest::parse("recordings = 3", "m.toml").is_err());
    }

    #[test]
    fn channel_mapping_renames_and_checks_columns() {
        let rec = parse("a1,a2,a3\n1,2,3\n").unwrap();
        let mut entry = ManifestEntry {
            file: "x.csv".into(),
            label: Some("healthy".into()),
            sample_rate_hz: None,
            shaft_speed_hz: None,
            group: None,
            channels: BTreeMap::from([("a3".to_string(), "gear_y".to_string())]),
        };
        let m = map_channels(&entry, rec.clone()).unwrap();
        assert_eq!(m.channel_names, ["gear_y"]);
        assert_eq!(m.channels, vec![vec![3.0]]);
        entry.channels.insert("a9".into(), "x".into());
        assert!(matches!(
            map_channels(&entry, rec),
            Err(RecordingError::MissingColumn { .. })
        ));
    }
}
