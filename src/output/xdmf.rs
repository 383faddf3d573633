//! The XDMF index: a light XML file listing every snapshot as one time of a Temporal
//! collection. A snapshot is a Spatial collection of pieces, one Uniform grid per rank
//! that held particles, each with Polyvertex topology (one vertex per particle), the
//! position dataset as Geometry and every other dataset as a node-centred Attribute; the
//! readers show the pieces of a time as one dataset. The heavy data stays in the HDF5
//! files, referenced as `snapshots/PREFIX_000042/rank-00003.h5:/NAME`.
//!
//! Two choices follow what ParaView's readers do (checked with ParaView 5.11, "Xdmf
//! Reader" and "Xdmf3 Reader S/T"):
//! - the topology carries an explicit connectivity, the dataset `/xdmf/vertices` (0..N-1)
//!   of each piece: without one the Xdmf3 readers make no cells, and the points do not show;
//! - u64 datasets are declared `Int` of 8 bytes: both readers read `UInt` of 8 bytes as
//!   32-bit and saturate ids above 2³² − 1, while HDF5 converts u64 to i64 exactly below
//!   2⁶³ (and saturates above, it never wraps).

/// Group and name, in each snapshot file, of the Polyvertex connectivity `[N]` u32 =
/// 0..N-1, kept out of the root so that the root datasets are exactly the fields.
pub(crate) const VERTICES: (&str, &str) = ("xdmf", "vertices");

/// Element type of a dataset, mapped to the XDMF `NumberType` / `Precision` pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) enum Number {
    F64,
    U64,
    U32,
    U8,
}

impl Number {
    fn xdmf(self) -> (&'static str, u8) {
        match self {
            Number::F64 => ("Float", 8),
            Number::U64 => ("Int", 8),
            Number::U32 => ("UInt", 4),
            Number::U8 => ("UChar", 1),
        }
    }
}

/// One dataset of a snapshot file: `[len]` if `components` is `None`, else
/// `[len, components]`.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) struct DatasetDesc {
    pub name: String,
    pub components: Option<usize>,
    pub number: Number,
}

/// One rank's piece of a snapshot: a file holding `len` > 0 particles.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) struct PieceDesc {
    /// Path of the HDF5 file relative to the index.
    pub file: String,
    pub rank: usize,
    pub len: usize,
}

/// One snapshot as listed in the index: its pieces by rank, all with the same datasets.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct SnapshotDesc {
    pub step: u64,
    pub time: f64,
    pub pieces: Vec<PieceDesc>,
    pub datasets: Vec<DatasetDesc>,
}

/// The text of the index over `snapshots` of a `dim`-D run, taking the dataset named
/// `geometry` as the particle positions.
pub(crate) fn index(name: &str, dim: usize, geometry: &str, snapshots: &[SnapshotDesc]) -> String {
    let mut lines = vec![
        r#"<?xml version="1.0" ?>"#.to_owned(),
        r#"<Xdmf Version="3.0">"#.to_owned(),
        "  <Domain>".to_owned(),
        format!(r#"    <Grid Name="{name}" GridType="Collection" CollectionType="Temporal">"#),
    ];
    for s in snapshots {
        lines.push(format!(r#"      <Grid Name="step_{:06}" GridType="Collection" CollectionType="Spatial">"#, s.step));
        lines.push(format!(r#"        <Time Value="{:?}"/>"#, s.time));
        for piece in &s.pieces {
            piece_grid(&mut lines, s, piece, dim, geometry);
        }
        lines.push("      </Grid>".to_owned());
    }
    lines.extend(["    </Grid>", "  </Domain>", "</Xdmf>", ""].map(String::from));
    lines.join("\n")
}

/// The Uniform grid of one piece of snapshot `s`.
fn piece_grid(lines: &mut Vec<String>, s: &SnapshotDesc, piece: &PieceDesc, dim: usize, geometry: &str) {
    let geometry_type = if dim == 2 { "XY" } else { "XYZ" };
    let vertices =
        DatasetDesc { name: format!("{}/{}", VERTICES.0, VERTICES.1), components: None, number: Number::U32 };
    lines.push(format!(r#"        <Grid Name="step_{:06}_rank_{:05}" GridType="Uniform">"#, s.step, piece.rank));
    lines.push(format!(
        r#"          <Topology TopologyType="Polyvertex" NumberOfElements="{}" NodesPerElement="1">"#,
        piece.len
    ));
    lines.push(data_item(piece, &vertices));
    lines.push("          </Topology>".to_owned());
    if let Some(d) = s.datasets.iter().find(|d| d.name == geometry) {
        lines.push(format!(r#"          <Geometry GeometryType="{geometry_type}">"#));
        lines.push(data_item(piece, d));
        lines.push("          </Geometry>".to_owned());
    }
    for d in s.datasets.iter().filter(|d| d.name != geometry) {
        let kind = match d.components {
            Some(_) => "Vector",
            None => "Scalar",
        };
        lines.push(format!(r#"          <Attribute Name="{}" AttributeType="{kind}" Center="Node">"#, d.name));
        lines.push(data_item(piece, d));
        lines.push("          </Attribute>".to_owned());
    }
    lines.push("        </Grid>".to_owned());
}

/// The `DataItem` line referencing dataset `d` of `piece`.
fn data_item(piece: &PieceDesc, d: &DatasetDesc) -> String {
    let dims = match d.components {
        Some(c) => format!("{} {c}", piece.len),
        None => piece.len.to_string(),
    };
    let (number, precision) = d.number.xdmf();
    format!(
        r#"            <DataItem Dimensions="{dims}" NumberType="{number}" Precision="{precision}" Format="HDF">{}:/{}</DataItem>"#,
        piece.file, d.name
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A snapshot of `lens[r]` particles on rank `r` (ranks with none have no piece).
    fn snapshot(step: u64, time: f64, lens: &[usize], dim: usize) -> SnapshotDesc {
        let d = |name: &str, components, number| DatasetDesc { name: name.into(), components, number };
        let pieces = (lens.iter().enumerate())
            .filter(|(_, len)| **len > 0)
            .map(|(rank, &len)| PieceDesc { file: format!("snapshots/run_{step:06}/rank-{rank:05}.h5"), rank, len })
            .collect();
        SnapshotDesc {
            step,
            time,
            pieces,
            datasets: vec![
                d("id", None, Number::U64),
                d("kind", None, Number::U8),
                d("pos", Some(dim), Number::F64),
                d("vel", Some(dim), Number::F64),
                d("p", None, Number::F64),
            ],
        }
    }

    /// The DataItem text for `path` of the dimensions and XDMF type given.
    fn item(dims: &str, number: &str, precision: u8, path: &str) -> String {
        format!(
            r#"<DataItem Dimensions="{dims}" NumberType="{number}" Precision="{precision}" Format="HDF">{path}</DataItem>"#
        )
    }

    #[test]
    fn two_d_index_has_xy_geometry_and_n_by_2_vectors() {
        let snapshots = [snapshot(0, 0.0, &[5], 2), snapshot(42, 0.125, &[7], 2)];
        let x = index("run", 2, "pos", &snapshots);
        let file = "snapshots/run_000042/rank-00000.h5";
        assert!(x.contains(r#"<Grid Name="run" GridType="Collection" CollectionType="Temporal">"#));
        assert!(x.contains(r#"<Grid Name="step_000042" GridType="Collection" CollectionType="Spatial">"#));
        assert_eq!(x.matches(r#"GridType="Uniform""#).count(), 2);
        assert!(x.contains(r#"<Grid Name="step_000042_rank_00000" GridType="Uniform">"#));
        assert!(x.contains(r#"<Time Value="0.125"/>"#));
        assert!(x.contains(r#"TopologyType="Polyvertex" NumberOfElements="7" NodesPerElement="1""#));
        assert!(x.contains(&item("7", "UInt", 4, &format!("{file}:/xdmf/vertices"))));
        assert!(x.contains(&format!(
            "<Geometry GeometryType=\"XY\">\n            {}",
            item("7 2", "Float", 8, &format!("{file}:/pos"))
        )));
        assert!(x.contains(&item("7 2", "Float", 8, &format!("{file}:/vel"))));
        assert!(x.contains(&item("7", "UChar", 1, &format!("{file}:/kind"))));
        assert!(x.contains(&item("7", "Int", 8, &format!("{file}:/id"))));
        assert!(x.contains(&item("5", "Float", 8, "snapshots/run_000000/rank-00000.h5:/p")));
        assert!(x.contains(r#"<Attribute Name="vel" AttributeType="Vector" Center="Node">"#));
        assert!(x.contains(r#"<Attribute Name="p" AttributeType="Scalar" Center="Node">"#));
        assert!(!x.contains(r#"Attribute Name="pos""#), "positions are the geometry only");
    }

    #[test]
    fn three_d_index_has_xyz_geometry_and_n_by_3_vectors() {
        let x = index("run", 3, "pos", &[snapshot(3, 1.5, &[11], 3)]);
        let file = "snapshots/run_000003/rank-00000.h5";
        assert!(x.contains(&format!(
            "<Geometry GeometryType=\"XYZ\">\n            {}",
            item("11 3", "Float", 8, &format!("{file}:/pos"))
        )));
        assert!(x.contains(&item("11 3", "Float", 8, &format!("{file}:/vel"))));
        assert!(x.contains(&item("11", "UInt", 4, &format!("{file}:/xdmf/vertices"))));
        assert!(x.contains(r#"NumberOfElements="11""#));
        assert!(!x.contains(r#""XY""#));
    }

    #[test]
    fn each_piece_is_a_uniform_grid_of_its_own_length_inside_the_step() {
        let x = index("run", 3, "pos", &[snapshot(8, 0.5, &[4, 0, 9], 3)]);
        let step = x.split(r#"<Grid Name="step_000008" GridType="Collection" CollectionType="Spatial">"#).nth(1);
        let step = step.expect("the step's spatial collection");
        let grids: Vec<&str> =
            step.match_indices(r#"<Grid Name="step_000008_rank_"#).map(|(i, _)| &step[i..]).collect();
        assert_eq!(grids.len(), 2, "rank 1 holds nothing and has no piece");
        assert!(grids[0].starts_with(r#"<Grid Name="step_000008_rank_00000""#));
        assert!(grids[1].starts_with(r#"<Grid Name="step_000008_rank_00002""#));
        assert!(x.contains(&item("4 3", "Float", 8, "snapshots/run_000008/rank-00000.h5:/pos")));
        assert!(x.contains(&item("9 3", "Float", 8, "snapshots/run_000008/rank-00002.h5:/pos")));
        assert!(!x.contains("rank-00001"));
        let time = x.find(r#"<Time Value="0.5"/>"#).unwrap();
        assert!(time < x.find("step_000008_rank_00000").unwrap(), "the time belongs to the collection");
        assert_eq!(x.matches("<Time ").count(), 1);
    }

    #[test]
    fn time_is_written_so_that_it_parses_back_exactly() {
        for t in [0.1, 1.0 / 3.0, 1e-9, 12345.678901234567] {
            let x = index("run", 2, "pos", &[snapshot(1, t, &[1], 2)]);
            let v = x.split(r#"<Time Value=""#).nth(1).unwrap().split('"').next().unwrap();
            assert_eq!(v.parse::<f64>().unwrap(), t);
        }
    }

    #[test]
    fn every_element_is_closed() {
        let x = index("run", 3, "pos", &[snapshot(0, 0.0, &[2, 3], 3), snapshot(1, 0.5, &[0, 2], 3)]);
        for tag in ["Xdmf", "Domain", "Grid", "Topology", "Geometry", "Attribute", "DataItem"] {
            let open = x.matches(&format!("<{tag} ")).count() + x.matches(&format!("<{tag}>")).count();
            assert_eq!(open, x.matches(&format!("</{tag}>")).count(), "{tag}");
        }
    }
}
