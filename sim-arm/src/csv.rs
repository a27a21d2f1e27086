//! Trajectories as CSV: `seq_id,i,j1,…,jn,x,y,z,roll,pitch,yaw` for an arm of n joints
//! (`seq_id,i,j1,j2,j3,j4,j5,j6,x,y,z,roll,pitch,yaw` for the PA10-6C).
//!
//! Joints in degrees (a prismatic joint in millimetres), position in metres, roll/pitch/yaw
//! in degrees (see [`Pose`]). Time is not a column — the memory never sees it — so samples
//! read back have `t_s = NaN`. The header must name exactly the arm's joints.
//!
//! On input the six pose columns may be left out (header `seq_id,i,j1,…,jn`); the pose is then
//! the forward kinematics of the joints on the given arm. Whitespace around fields and blank
//! lines are ignored. Rows of several `seq_id`s may be mixed; each becomes one [`Trajectory`]
//! (in order of first appearance), and `i` must increase strictly within each.
//!
//! Output writes floats with Rust's shortest round-trip formatting, so writing and reading
//! back reproduces every number bit for bit.

use std::collections::HashMap;
use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::arm::{ArmModel, MAX_JOINTS};
use crate::kinematics::DofMismatchError;
use crate::pose::Pose;
use crate::trajectory::{Sample, Trajectory};

/// The full header of a six-joint arm, as written.
pub const CSV_HEADER: &str = "seq_id,i,j1,j2,j3,j4,j5,j6,x,y,z,roll,pitch,yaw";

const JOINT_COLUMNS: [&str; MAX_JOINTS] = ["j1", "j2", "j3", "j4", "j5", "j6", "j7", "j8"];
const POSE_COLUMNS: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// The columns of an arm of `joints` joints (at most [`MAX_JOINTS`]), pose included.
fn columns(joints: usize) -> Vec<&'static str> {
    ["seq_id", "i"]
        .into_iter()
        .chain(JOINT_COLUMNS.into_iter().take(joints))
        .chain(POSE_COLUMNS)
        .collect()
}

/// The full header for an arm of `joints` joints, as written.
pub fn csv_header(joints: usize) -> String {
    columns(joints).join(",")
}

/// Why a trajectory CSV could not be read. Line numbers count from 1.
#[derive(Debug, thiserror::Error)]
pub enum ReadCsvError {
    /// The file could not be opened.
    #[error("cannot open {path}")]
    Open {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Reading failed part-way.
    #[error("line {line}: read error")]
    Io {
        /// The line being read.
        line: usize,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The input has no header line.
    #[error("no header line (expected `{expected}` or its columns up to the last joint)")]
    MissingHeader {
        /// The arm's full header.
        expected: String,
    },
    /// The header is neither the arm's full header nor its columns up to the last joint.
    #[error(
        "line {line}: bad header `{found}` (expected `{expected}` or its columns up to the \
         last joint)"
    )]
    BadHeader {
        /// The header's line.
        line: usize,
        /// The header as found.
        found: String,
        /// The arm's full header.
        expected: String,
    },
    /// A row has a different number of fields than the header.
    #[error("line {line}: {found} fields, the header has {expected}")]
    ColumnCount {
        /// The row's line.
        line: usize,
        /// Fields in the header.
        expected: usize,
        /// Fields in the row.
        found: usize,
    },
    /// A field does not parse as a number of the column's type (`u32` for `seq_id` and `i`).
    #[error("line {line}, column {column}: cannot parse `{text}`")]
    BadNumber {
        /// The row's line.
        line: usize,
        /// The column's name.
        column: &'static str,
        /// The field as found.
        text: String,
    },
    /// A field is NaN or infinite.
    #[error("line {line}, column {column}: not a finite number")]
    NonFinite {
        /// The row's line.
        line: usize,
        /// The column's name.
        column: &'static str,
    },
    /// `i` does not increase within a sequence.
    #[error("line {line}: seq_id {seq_id} has i = {found} after i = {previous}")]
    NonMonotonicIndex {
        /// The row's line.
        line: usize,
        /// The sequence.
        seq_id: u32,
        /// The previous index of this sequence.
        previous: u32,
        /// The index found.
        found: u32,
    },
    /// Pose columns are missing and the arm cannot compute them.
    #[error("line {line}: cannot compute the pose")]
    Kinematics {
        /// The row's line.
        line: usize,
        /// The arm's joint count does not match.
        source: DofMismatchError,
    },
}

/// Why trajectories could not be written as CSV.
#[derive(Debug, thiserror::Error)]
pub enum WriteCsvError {
    /// The file could not be created.
    #[error("cannot create {path}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Writing failed.
    #[error("write error")]
    Io(#[from] std::io::Error),
    /// A sample contains NaN or infinity, which the reader would refuse.
    #[error("seq_id {seq_id}, i = {index}: sample contains a non-finite number")]
    NonFinite {
        /// The sample's sequence.
        seq_id: u32,
        /// The sample's index.
        index: u32,
    },
    /// A sample has a value in a joint slot past the arm's joints.
    #[error("seq_id {seq_id}, i = {index}: j{joint} is set but the arm has {joints} joints")]
    ExtraJoint {
        /// The sample's sequence.
        seq_id: u32,
        /// The sample's index.
        index: u32,
        /// The joint (1-based).
        joint: usize,
        /// The arm's joint count.
        joints: usize,
    },
    /// A sample's `seq_id` differs from its trajectory's.
    #[error("trajectory {trajectory} holds a sample of seq_id {found}")]
    SeqIdMismatch {
        /// The trajectory's `seq_id`.
        trajectory: u32,
        /// The sample's `seq_id`.
        found: u32,
    },
    /// Indices do not increase strictly, which the reader would refuse.
    #[error("seq_id {seq_id}: i = {found} after i = {previous}")]
    NonMonotonicIndex {
        /// The sequence.
        seq_id: u32,
        /// The previous index.
        previous: u32,
        /// The index found.
        found: u32,
    },
}

/// Reads trajectories from CSV text; `arm` computes poses when the pose columns are absent.
pub fn read_csv(input: impl BufRead, arm: &ArmModel) -> Result<Vec<Trajectory>, ReadCsvError> {
    let mut trajectories: Vec<Trajectory> = Vec::new();
    let mut by_seq: HashMap<u32, usize> = HashMap::new();
    let names = columns(arm.dof());
    let joint_only = 2 + arm.dof();
    let mut columns = None;
    for (n, line) in input.lines().enumerate() {
        let line_no = n + 1;
        let line = line.map_err(|source| ReadCsvError::Io {
            line: line_no,
            source,
        })?;
        let text = line.trim();
        if text.is_empty() {
            continue;
        }
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        let Some(ncols) = columns else {
            let ok = (fields.len() == names.len() || fields.len() == joint_only)
                && fields.iter().zip(&names).all(|(f, c)| f == c);
            if !ok {
                return Err(ReadCsvError::BadHeader {
                    line: line_no,
                    found: text.to_owned(),
                    expected: names.join(","),
                });
            }
            columns = Some(fields.len());
            continue;
        };
        if fields.len() != ncols {
            return Err(ReadCsvError::ColumnCount {
                line: line_no,
                expected: ncols,
                found: fields.len(),
            });
        }
        let sample = parse_row(&fields, &names, line_no, arm)?;
        let slot = *by_seq.entry(sample.seq_id).or_insert_with(|| {
            trajectories.push(Trajectory {
                seq_id: sample.seq_id,
                samples: Vec::new(),
            });
            trajectories.len() - 1
        });
        let traj = &mut trajectories[slot];
        if let Some(prev) = traj.samples.last()
            && prev.index >= sample.index
        {
            return Err(ReadCsvError::NonMonotonicIndex {
                line: line_no,
                seq_id: sample.seq_id,
                previous: prev.index,
                found: sample.index,
            });
        }
        traj.samples.push(sample);
    }
    if columns.is_none() {
        return Err(ReadCsvError::MissingHeader {
            expected: names.join(","),
        });
    }
    Ok(trajectories)
}

fn parse_row(
    fields: &[&str],
    names: &[&'static str],
    line: usize,
    arm: &ArmModel,
) -> Result<Sample, ReadCsvError> {
    let int = |k: usize| {
        fields[k]
            .parse::<u32>()
            .map_err(|_| ReadCsvError::BadNumber {
                line,
                column: names[k],
                text: fields[k].to_owned(),
            })
    };
    let float = |k: usize| {
        let v = fields[k]
            .parse::<f64>()
            .map_err(|_| ReadCsvError::BadNumber {
                line,
                column: names[k],
                text: fields[k].to_owned(),
            })?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(ReadCsvError::NonFinite {
                line,
                column: names[k],
            })
        }
    };
    let seq_id = int(0)?;
    let index = int(1)?;
    let n = arm.dof();
    let mut joints_deg = [0.0; MAX_JOINTS];
    for (k, q) in joints_deg.iter_mut().take(n).enumerate() {
        *q = float(2 + k)?;
    }
    let p = 2 + n;
    let pose = if fields.len() == names.len() {
        Pose::new(
            [float(p)?, float(p + 1)?, float(p + 2)?],
            [float(p + 3)?, float(p + 4)?, float(p + 5)?],
        )
    } else {
        arm.fk(&joints_deg)
            .map_err(|source| ReadCsvError::Kinematics { line, source })?
    };
    Ok(Sample {
        seq_id,
        index,
        t_s: f64::NAN,
        joints_deg,
        pose,
    })
}

/// Reads a CSV file (see [`read_csv`]).
pub fn read_csv_file(
    path: impl AsRef<Path>,
    arm: &ArmModel,
) -> Result<Vec<Trajectory>, ReadCsvError> {
    let path = path.as_ref();
    let file = std::fs::File::open(path).map_err(|source| ReadCsvError::Open {
        path: path.to_owned(),
        source,
    })?;
    read_csv(std::io::BufReader::new(file), arm)
}

/// Writes trajectories of `arm` as CSV with the full header, one row per sample, all
/// trajectories in one table.
pub fn write_csv(
    mut output: impl Write,
    trajectories: &[Trajectory],
    arm: &ArmModel,
) -> Result<(), WriteCsvError> {
    let n = arm.dof().min(MAX_JOINTS);
    writeln!(output, "{}", csv_header(n))?;
    for traj in trajectories {
        let mut previous: Option<u32> = None;
        for s in &traj.samples {
            if s.seq_id != traj.seq_id {
                return Err(WriteCsvError::SeqIdMismatch {
                    trajectory: traj.seq_id,
                    found: s.seq_id,
                });
            }
            if let Some(p) = previous
                && p >= s.index
            {
                return Err(WriteCsvError::NonMonotonicIndex {
                    seq_id: s.seq_id,
                    previous: p,
                    found: s.index,
                });
            }
            previous = Some(s.index);
            if !(s.joints_deg.iter().all(|v| v.is_finite()) && s.pose.is_finite()) {
                return Err(WriteCsvError::NonFinite {
                    seq_id: s.seq_id,
                    index: s.index,
                });
            }
            if let Some(k) = s.joints_deg[n..].iter().position(|&v| v != 0.0) {
                return Err(WriteCsvError::ExtraJoint {
                    seq_id: s.seq_id,
                    index: s.index,
                    joint: n + k + 1,
                    joints: n,
                });
            }
            write!(output, "{},{}", s.seq_id, s.index)?;
            for v in s.joints_deg[..n]
                .iter()
                .chain(&s.pose.xyz_m)
                .chain(&s.pose.rpy_deg)
            {
                // `Display` for f64 is the shortest string that parses back to the same bits.
                write!(output, ",{v}")?;
            }
            writeln!(output)?;
        }
    }
    output.flush()?;
    Ok(())
}

/// Writes a CSV file (see [`write_csv`]), replacing any existing file.
pub fn write_csv_file(
    path: impl AsRef<Path>,
    trajectories: &[Trajectory],
    arm: &ArmModel,
) -> Result<(), WriteCsvError> {
    let path = path.as_ref();
    let file = std::fs::File::create(path).map_err(|source| WriteCsvError::Create {
        path: path.to_owned(),
        source,
    })?;
    write_csv(BufWriter::new(file), trajectories, arm)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> ArmModel {
        ArmModel::pa10_6c()
    }

    fn read(text: &str) -> Result<Vec<Trajectory>, ReadCsvError> {
        read_csv(text.as_bytes(), &arm())
    }

    fn sample(seq_id: u32, index: u32, q: [f64; 6]) -> Sample {
        Sample::from_joints(&arm(), seq_id, index, 0.0, q).unwrap()
    }

    fn same_but_time(a: &Sample, b: &Sample) -> bool {
        a.seq_id == b.seq_id
            && a.index == b.index
            && a.joints_deg.map(f64::to_bits) == b.joints_deg.map(f64::to_bits)
            && a.pose.xyz_m.map(f64::to_bits) == b.pose.xyz_m.map(f64::to_bits)
            && a.pose.rpy_deg.map(f64::to_bits) == b.pose.rpy_deg.map(f64::to_bits)
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let trajs = vec![
            Trajectory {
                seq_id: 3,
                samples: vec![
                    sample(3, 0, [0.1, 45.0, 90.0, -0.0, 45.000000000000014, 1e-300]),
                    sample(3, 1, [1.0 / 3.0, 44.9, 89.7, 2.5e-8, 45.2, 180.0]),
                ],
            },
            Trajectory {
                seq_id: 7,
                samples: vec![sample(7, 5, [-170.0, -90.0, 136.9, 254.9, -164.9, -254.9])],
            },
        ];
        let mut buf = Vec::new();
        write_csv(&mut buf, &trajs, &arm()).unwrap();
        let back = read_csv(buf.as_slice(), &arm()).unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in trajs.iter().zip(&back) {
            assert_eq!(a.seq_id, b.seq_id);
            assert_eq!(a.samples.len(), b.samples.len());
            for (x, y) in a.samples.iter().zip(&b.samples) {
                assert!(same_but_time(x, y), "{x:?} vs {y:?}");
                assert!(y.t_s.is_nan());
            }
        }
    }

    #[test]
    fn pose_columns_are_optional() {
        let text =
            " seq_id , i ,j1,j2,j3,j4,j5,j6\n\n 1, 0, 0, 45, 90, 0, 45, 0 \n1,1,0,0,0,0,0,0\n";
        let t = read(text).unwrap();
        assert_eq!(t.len(), 1);
        let s = &t[0].samples[1];
        assert_eq!(s.pose.xyz_m, arm().fk(&[0.0; 6]).unwrap().xyz_m);
        assert!((t[0].samples[0].pose.xyz_m[1] + 0.6576).abs() < 1e-4);
    }

    #[test]
    fn mixed_sequences_group_in_order_of_appearance() {
        let text =
            "seq_id,i,j1,j2,j3,j4,j5,j6\n9,0,1,2,3,4,5,6\n2,0,1,2,3,4,5,6\n9,1,1,2,3,4,5,6\n";
        let t = read(text).unwrap();
        assert_eq!(t.iter().map(|t| t.seq_id).collect::<Vec<_>>(), [9, 2]);
        assert_eq!(t[0].samples.len(), 2);
    }

    #[test]
    fn bad_rows_name_their_line() {
        let h = "seq_id,i,j1,j2,j3,j4,j5,j6\n";
        type Check = fn(&ReadCsvError) -> bool;
        let cases: [(&str, Check); 6] = [
            ("1,0,1,2,3,4,5,NaN\n", |e| {
                matches!(
                    e,
                    ReadCsvError::NonFinite {
                        line: 2,
                        column: "j6"
                    }
                )
            }),
            ("1,0,1,2,3,4,5\n", |e| {
                matches!(
                    e,
                    ReadCsvError::ColumnCount {
                        line: 2,
                        expected: 8,
                        found: 7
                    }
                )
            }),
            ("1,0,1,2,3,4,5,6\n1,0,1,2,3,4,5,6\n", |e| {
                matches!(
                    e,
                    ReadCsvError::NonMonotonicIndex {
                        line: 3,
                        previous: 0,
                        found: 0,
                        ..
                    }
                )
            }),
            ("1,0,1,2,x3,4,5,6\n", |e| {
                matches!(
                    e,
                    ReadCsvError::BadNumber {
                        line: 2,
                        column: "j3",
                        ..
                    }
                )
            }),
            ("-1,0,1,2,3,4,5,6\n", |e| {
                matches!(
                    e,
                    ReadCsvError::BadNumber {
                        line: 2,
                        column: "seq_id",
                        ..
                    }
                )
            }),
            ("1,0,1,2,3,4,5,inf\n", |e| {
                matches!(
                    e,
                    ReadCsvError::NonFinite {
                        line: 2,
                        column: "j6"
                    }
                )
            }),
        ];
        for (rows, check) in cases {
            let err = read(&format!("{h}{rows}")).unwrap_err();
            assert!(check(&err), "{rows}: {err:?}");
        }
    }

    #[test]
    fn header_is_checked() {
        assert!(matches!(read(""), Err(ReadCsvError::MissingHeader { .. })));
        assert!(matches!(
            read("seq,i,j1,j2,j3,j4,j5,j6\n"),
            Err(ReadCsvError::BadHeader { line: 1, .. })
        ));
        assert!(matches!(
            read("seq_id,i,j1,j2,j3,j4,j5,j6,x,y,z\n"),
            Err(ReadCsvError::BadHeader { .. })
        ));
        assert!(read(&format!("{CSV_HEADER}\n")).unwrap().is_empty());
    }

    #[test]
    fn the_header_names_the_arms_joints() {
        let joints = arm().joints()[..5].to_vec();
        let five = ArmModel::new("five", Pose::IDENTITY, Pose::IDENTITY, joints).unwrap();
        let err = read_csv(
            "seq_id,i,j1,j2,j3,j4,j5,j6\n1,0,1,2,3,4,5,6\n".as_bytes(),
            &five,
        )
        .unwrap_err();
        assert!(
            matches!(&err, ReadCsvError::BadHeader { line: 1, expected, .. }
                if expected == "seq_id,i,j1,j2,j3,j4,j5,x,y,z,roll,pitch,yaw"),
            "{err}"
        );
        // Five joints read as five, their pose by the arm's kinematics, and written back
        // with five joint columns.
        let t = read_csv("seq_id,i,j1,j2,j3,j4,j5\n1,0,1,2,3,4,5\n".as_bytes(), &five).unwrap();
        let s = &t[0].samples[0];
        assert_eq!(s.joints_deg, [1.0, 2.0, 3.0, 4.0, 5.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.pose, five.fk(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap());
        let mut out = Vec::new();
        write_csv(&mut out, &t, &five).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("seq_id,i,j1,j2,j3,j4,j5,x,y,z,roll,pitch,yaw\n1,0,1,2,3,4,5,"));
        let back = read_csv(text.as_bytes(), &five).unwrap();
        assert!(same_but_time(&back[0].samples[0], s));
    }

    #[test]
    fn writer_refuses_what_the_reader_would_refuse() {
        let mut s = sample(1, 0, [0.0; 6]);
        s.joints_deg[2] = f64::NAN;
        let t = Trajectory {
            seq_id: 1,
            samples: vec![s],
        };
        assert!(matches!(
            write_csv(Vec::new(), &[t], &arm()),
            Err(WriteCsvError::NonFinite {
                seq_id: 1,
                index: 0
            })
        ));
        let t = Trajectory {
            seq_id: 2,
            samples: vec![sample(1, 0, [0.0; 6])],
        };
        assert!(matches!(
            write_csv(Vec::new(), &[t], &arm()),
            Err(WriteCsvError::SeqIdMismatch { .. })
        ));
    }
}
