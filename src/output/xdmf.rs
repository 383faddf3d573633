//! The XDMF index: a light XML file listing every snapshot as one Uniform grid of a
//! Temporal collection, with Polyvertex topology (one vertex per particle), the position
//! dataset as Geometry and every other dataset as a node-centred Attribute. The heavy data
//! stays in the HDF5 files, referenced as `snapshots/PREFIX_000042.h5:/NAME`.
//!
//! Two choices follow what ParaView's readers do (checked with ParaView 5.11, "Xdmf
//! Reader" and "Xdmf3 Reader S/T"):
//! - the topology carries an explicit connectivity, the dataset `/xdmf/vertices` (0..N-1):
//!   without one the Xdmf3 readers make no cells, and the points do not show;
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

/// One snapshot file as listed in the index.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct SnapshotDesc {
    /// Path of the HDF5 file relative to the index.
    pub file: String,
    pub step: u64,
    pub time: f64,
    /// Number of particles.
    pub len: usize,
    pub datasets: Vec<DatasetDesc>,
}

/// The text of the index over `snapshots` of a `dim`-D run, taking the dataset named
/// `geometry` as the particle positions.
pub(crate) fn index(name: &str, dim: usize, geometry: &str, snapshots: &[SnapshotDesc]) -> String {
    let geometry_type = if dim == 2 { "XY" } else { "XYZ" };
    let vertices =
        DatasetDesc { name: format!("{}/{}", VERTICES.0, VERTICES.1), components: None, number: Number::U32 };
    let mut lines = vec![
        r#"<?xml version="1.0" ?>"#.to_owned(),
        r#"<Xdmf Version="3.0">"#.to_owned(),
        "  <Domain>".to_owned(),
        format!(r#"    <Grid Name="{name}" GridType="Collection" CollectionType="Temporal">"#),
    ];
    for s in snapshots {
        lines.push(format!(r#"      <Grid Name="step_{:06}" GridType="Uniform">"#, s.step));
        lines.push(format!(r#"        <Time Value="{:?}"/>"#, s.time));
        lines.push(format!(
            r#"        <Topology TopologyType="Polyvertex" NumberOfElements="{}" NodesPerElement="1">"#,
            s.len
        ));
        lines.push(data_item(s, &vertices));
        lines.push("        </Topology>".to_owned());
        if let Some(d) = s.datasets.iter().find(|d| d.name == geometry) {
            lines.push(format!(r#"        <Geometry GeometryType="{geometry_type}">"#));
            lines.push(data_item(s, d));
            lines.push("        </Geometry>".to_owned());
        }
        for d in s.datasets.iter().filter(|d| d.name != geometry) {
            let kind = match d.components {
                Some(_) => "Vector",
                None => "Scalar",
            };
            lines.push(format!(r#"        <Attribute Name="{}" AttributeType="{kind}" Center="Node">"#, d.name));
            lines.push(data_item(s, d));
            lines.push("        </Attribute>".to_owned());
        }
        lines.push("      </Grid>".to_owned());
    }
    lines.extend(["    </Grid>", "  </Domain>", "</Xdmf>", ""].map(String::from));
    lines.join("\n")
}

/// The `DataItem` line referencing dataset `d` of snapshot `s`.
fn data_item(s: &SnapshotDesc, d: &DatasetDesc) -> String {
    let dims = match d.components {
        Some(c) => format!("{} {c}", s.len),
        None => s.len.to_string(),
    };
    let (number, precision) = d.number.xdmf();
    format!(
        r#"          <DataItem Dimensions="{dims}" NumberType="{number}" Precision="{precision}" Format="HDF">{}:/{}</DataItem>"#,
        s.file, d.name
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snapshot(step: u64, time: f64, len: usize, dim: usize) -> SnapshotDesc {
        let d = |name: &str, components, number| DatasetDesc { name: name.into(), components, number };
        SnapshotDesc {
            file: format!("snapshots/run_{step:06}.h5"),
            step,
            time,
            len,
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
        let snapshots = [snapshot(0, 0.0, 5, 2), snapshot(42, 0.125, 7, 2)];
        let x = index("run", 2, "pos", &snapshots);
        let file = "snapshots/run_000042.h5";
        assert!(x.contains(r#"<Grid Name="run" GridType="Collection" CollectionType="Temporal">"#));
        assert_eq!(x.matches(r#"GridType="Uniform""#).count(), 2);
        assert!(x.contains(r#"<Time Value="0.125"/>"#));
        assert!(x.contains(r#"TopologyType="Polyvertex" NumberOfElements="7" NodesPerElement="1""#));
        assert!(x.contains(&item("7", "UInt", 4, &format!("{file}:/xdmf/vertices"))));
        assert!(x.contains(&format!(
            "<Geometry GeometryType=\"XY\">\n          {}",
            item("7 2", "Float", 8, &format!("{file}:/pos"))
        )));
        assert!(x.contains(&item("7 2", "Float", 8, &format!("{file}:/vel"))));
        assert!(x.contains(&item("7", "UChar", 1, &format!("{file}:/kind"))));
        assert!(x.contains(&item("7", "Int", 8, &format!("{file}:/id"))));
        assert!(x.contains(&item("5", "Float", 8, "snapshots/run_000000.h5:/p")));
        assert!(x.contains(r#"<Attribute Name="vel" AttributeType="Vector" Center="Node">"#));
        assert!(x.contains(r#"<Attribute Name="p" AttributeType="Scalar" Center="Node">"#));
        assert!(!x.contains(r#"Attribute Name="pos""#), "positions are the geometry only");
    }

    #[test]
    fn three_d_index_has_xyz_geometry_and_n_by_3_vectors() {
        let x = index("run", 3, "pos", &[snapshot(3, 1.5, 11, 3)]);
        let file = "snapshots/run_000003.h5";
        assert!(x.contains(&format!(
            "<Geometry GeometryType=\"XYZ\">\n          {}",
            item("11 3", "Float", 8, &format!("{file}:/pos"))
        )));
        assert!(x.contains(&item("11 3", "Float", 8, &format!("{file}:/vel"))));
        assert!(x.contains(&item("11", "UInt", 4, &format!("{file}:/xdmf/vertices"))));
        assert!(x.contains(r#"NumberOfElements="11""#));
        assert!(!x.contains(r#""XY""#));
    }

    #[test]
    fn time_is_written_so_that_it_parses_back_exactly() {
        for t in [0.1, 1.0 / 3.0, 1e-9, 12345.678901234567] {
            let x = index("run", 2, "pos", &[snapshot(1, t, 1, 2)]);
            let v = x.split(r#"<Time Value=""#).nth(1).unwrap().split('"').next().unwrap();
            assert_eq!(v.parse::<f64>().unwrap(), t);
        }
    }

    #[test]
    fn every_element_is_closed() {
        let x = index("run", 3, "pos", &[snapshot(0, 0.0, 2, 3), snapshot(1, 0.5, 2, 3)]);
        for tag in ["Xdmf", "Domain", "Grid", "Topology", "Geometry", "Attribute", "DataItem"] {
            let open = x.matches(&format!("<{tag} ")).count() + x.matches(&format!("<{tag}>")).count();
            assert_eq!(open, x.matches(&format!("</{tag}>")).count(), "{tag}");
        }
    }
}
